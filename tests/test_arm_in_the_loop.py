"""The arm's limits in the eye-in-hand loop: null-space centring, limit dampers, steering, the
stop at a limit, and the protocol's arm starts."""

import numpy as np
import pytest

from drake_rtvs.eye_in_hand import (
    DAMPER_STOP,
    ArmOptions,
    camera_kinematics,
    joint_speed_box,
    limit_margin,
)
from drake_rtvs.perception.photometric import (
    DIVERGE_REASONS,
    ServoStatus,
    grew_at_limit,
    limit_update,
)
from drake_rtvs.se3 import pose_error, pose_from_xyz_rpy

X_FC = pose_from_xyz_rpy([0.05, 0.0, 0.04], [0.0, 0.0, 0.0])


def _camera_twist(camera, q, joint: int, speed: float = 1.0) -> np.ndarray:
    """The camera-frame twist (v, w) that joint ``joint`` alone makes at ``speed`` rad/s."""
    X, J = camera.pose_and_jacobian(q)
    V = J[:, joint] * speed
    R = X[:3, :3]
    return np.r_[R.T @ V[3:], R.T @ V[:3]]


def test_options_are_checked():
    with pytest.raises(ValueError, match="damper_distance"):
        ArmOptions(damper_distance=DAMPER_STOP / 2)
    with pytest.raises(ValueError, match="centring_gain"):
        ArmOptions(centring_gain=-1.0)
    from drake_rtvs.servo import ServoOptions

    with pytest.raises(ValueError, match="limit_stop_seconds"):
        ServoOptions(limit_stop_seconds=-1.0)


def test_the_dampers_bring_a_joint_to_rest_before_its_limit(panda):
    """A twist driving joint 7 into its upper limit: undamped it arrives at speed and sits at
    the limit; damped its speed falls as it nears the limit and it stops short of it."""
    camera = camera_kinematics("panda", X_FC)
    dt = 0.02
    arrivals = {}
    for name, options in (("plain", ArmOptions()), ("damped", ArmOptions(damper_distance=0.2))):
        q = panda.nominal_q.copy()
        q[6] = panda.position_upper[6] - 0.3
        v = np.zeros(7)
        speeds = []
        for _ in range(150):
            step = camera.step(q, v, _camera_twist(camera, q, 6), dt, options)
            q, v = step.q_next, step.v
            speeds.append(v[6])
            assert panda.within_limits(q)
        arrivals[name] = (panda.position_upper[6] - q[6], max(speeds[-20:]))
    plain_gap, _ = arrivals["plain"]
    damped_gap, damped_speed = arrivals["damped"]
    assert plain_gap < 1e-6
    assert DAMPER_STOP - 1e-6 <= damped_gap < 0.05 and abs(damped_speed) < 0.05
    lo, hi = joint_speed_box(q, panda, 0.2)
    assert hi[6] == pytest.approx(0.0, abs=1e-3) and lo[6] == -panda.velocity_limit[6]


def test_steering_turns_a_twist_the_joints_cannot_follow(panda):
    """With joint 1 at its limit, a twist that needs it: Drake's differential IK scales the
    whole twist down; the steered step comes nearer the twist (the other joints take over what
    they can) and never works against it."""
    camera = camera_kinematics("panda", X_FC)
    dt = 0.02
    q = panda.nominal_q.copy()
    q[0] = panda.position_upper[0]
    twist = _camera_twist(camera, q, 0, 0.5) + _camera_twist(camera, q, 3, 0.3)
    X, J = camera.pose_and_jacobian(q)
    R = X[:3, :3]
    V = np.r_[R @ twist[3:], R @ twist[:3]]
    v0 = np.zeros(7)
    scaled = camera.step(q, v0, twist, dt)
    steered = camera.step(q, v0, twist, dt, ArmOptions(steering=True))
    assert scaled.delivered < 0.99
    assert np.linalg.norm(J @ steered.v - V) < np.linalg.norm(J @ scaled.v - V) - 1e-4
    assert V @ (J @ steered.v) >= 0.5 * np.linalg.norm(J @ steered.v) ** 2 - 1e-9
    assert steered.v[0] <= 1e-9  # joint 1 does not move past its limit


@pytest.mark.parametrize("steering", [False, True])
def test_null_space_centring_moves_the_joints_not_the_camera(panda, steering):
    """The Panda at rest, the camera asked to hold still: with centring the redundant joint
    drifts toward the middle of its range, the camera stays where it is."""
    camera = camera_kinematics("panda", X_FC)
    dt = 0.02
    q = np.array([0.6, 0.3, 1.2, -1.6, 0.4, 1.8, 0.7])  # joint 3 far from its centre
    X0 = camera.pose(q)
    centre = (panda.position_lower + panda.position_upper) / 2
    options = ArmOptions(centring_gain=1.0, steering=steering)
    v = np.zeros(7)
    distance0 = np.linalg.norm(q - centre)
    for _ in range(100):
        step = camera.step(q, v, np.zeros(6), dt, options)
        q, v = step.q_next, step.v
    t, r = pose_error(camera.pose(q), X0)
    assert np.linalg.norm(q - centre) < distance0 - 0.05
    assert t < 2e-3 and r < 0.2
    rest = camera.step(q, np.zeros(7), np.zeros(6), dt)  # without centring: it stays still
    np.testing.assert_allclose(rest.v, 0.0, atol=1e-6)


def test_limit_margin_is_the_nearest_joints_distance(panda):
    q = panda.nominal_q.copy()
    q[2] = panda.position_lower[2] + 0.03
    assert limit_margin(q, panda) == pytest.approx(0.03)


def test_held_at_a_limit_while_the_error_grows_diverges():
    steps, error, motion = limit_update(True, 100.0, 5.0, 0, np.nan, np.nan)
    assert (steps, error, motion) == (1, 100.0, 5.0)
    steps, error, motion = limit_update(True, 200.0, 9.0, steps, error, motion)
    assert (steps, error, motion) == (2, 100.0, 5.0)  # the reference is the arrival's
    assert limit_update(False, 200.0, 9.0, steps, error, motion)[0] == 0
    assert grew_at_limit(25, 25, 120.0, 6.0, 100.0, 5.0)
    assert not grew_at_limit(24, 25, 120.0, 6.0, 100.0, 5.0)  # not long enough
    assert not grew_at_limit(25, 25, 105.0, 6.0, 100.0, 5.0)  # the error within 10%
    assert not grew_at_limit(25, 25, 120.0, 5.2, 100.0, 5.0)  # the motion within 10%
    assert grew_at_limit(25, 25, 120.0, np.nan, 100.0, 5.0)  # unmeasured: grown
    assert not grew_at_limit(99, 0, 120.0, 6.0, 100.0, 5.0)  # off


def test_the_controller_stops_a_run_held_at_a_limit(panda):
    """The controller with its arm margins fixed at a joint limit and an image that drifts
    away from the goal: diverged after the limit-stop time, for the arm's reason."""
    import torch

    from drake_rtvs import load_scene
    from drake_rtvs.servo import ServoOptions, build_servo_diagram, render_at
    from drake_rtvs.systems import RECORD_FIELDS

    torch.set_num_threads(1)
    scene = load_scene("desk_panda_close")
    goal = render_at(scene, q=scene.arm.q_goal)
    options = ServoOptions(limit_stop_seconds=0.1, stall_seconds=0.0, front_end="flow")
    diagram = build_servo_diagram(scene, options, *goal)
    controller = diagram.GetSubsystemByName("controller")
    from drake_rtvs.systems import VisualServoController

    law = controller.law(controller.CreateDefaultContext())
    c = scene.config.camera
    system = VisualServoController(law=law, goal_image=goal[0], dt=options.dt,
                                   velocity_scale=options.step_scale / options.dt,
                                   max_steps=100, width=c.width, height=c.height,
                                   limit_stop_steps=5)
    from pydrake.systems.sensors import ImageRgba8U

    q = scene.arm.q_goal.copy()
    q[0] += 0.03  # off the goal, drifting further away
    images = []
    for _ in range(15):
        q[0] += 0.0015
        image = ImageRgba8U(c.width, c.height)
        image.mutable_data[..., :3] = render_at(scene, q=q)[0]
        image.mutable_data[..., 3] = 255
        images.append(image)
    reason = DIVERGE_REASONS.index("arm held at a limit while the error grew")
    records = {}
    for margin in (0.0, 0.5):  # at a joint limit; well inside
        context = system.CreateDefaultContext()
        system.GetInputPort("arm_margins").FixValue(context, np.array([margin, 0.2]))
        for image in images:
            system.GetInputPort("color_image").FixValue(context, image)
            context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))
            if system.status(context) != ServoStatus.RUNNING:
                break
        records[margin] = dict(zip(RECORD_FIELDS,
                                   system.GetOutputPort("step_record").Eval(context)))
    assert records[0.0]["status"] == ServoStatus.DIVERGED
    assert int(records[0.0]["stop_reason"]) == reason and records[0.0]["limit_steps"] >= 5
    assert records[0.5]["status"] == ServoStatus.RUNNING and records[0.5]["limit_steps"] == 0


def test_arm_starts_meet_the_protocol_rules(panda):
    """Eye-in-hand starts: inside the limits by the margin, away from singularities,
    collision-free, the camera pose in the ranges and where forward kinematics puts it."""
    from drake_rtvs import load_scene
    from drake_rtvs.reports.protocol import (
        ARM_START_LIMIT_MARGIN,
        ARM_START_SINGULAR_MARGIN,
        sample_starts,
    )
    from drake_rtvs.scenes.arm_collisions import ArmSceneCollisions

    scene = load_scene("desk_panda_side")
    camera = camera_kinematics("panda", scene.arm.X_FC)
    collisions = ArmSceneCollisions(scene)
    starts = sample_starts(scene, 4, seed=3)
    again = sample_starts(scene, 4, seed=3)
    for s, s2 in zip(starts, again):
        np.testing.assert_array_equal(s.q, s2.q)
        assert limit_margin(s.q, panda) >= ARM_START_LIMIT_MARGIN - 1e-9
        J = camera.pose_and_jacobian(s.q)[1]
        assert np.linalg.svd(J, compute_uv=False)[-1] >= ARM_START_SINGULAR_MARGIN
        assert collisions.collision_free(s.q)
        np.testing.assert_allclose(camera.pose(s.q), s.X_WC, atol=1e-9)
        t, r = pose_error(s.X_WC, scene.X_WC_goal)
        assert 0.05 - 1e-4 <= t <= 0.25 + 1e-4 and 10 - 0.1 <= r <= 35 + 0.1
        assert s.overlap >= 0.4
    assert not collisions.collision_free(np.r_[0.0, 1.5, 0.0, -0.3, 0.0, 1.0, 0.0])  # in the desk


def test_configuration_at_solves_the_camera_pose(panda):
    camera = camera_kinematics("panda", X_FC)
    q = panda.nominal_q + 0.1
    X = camera.pose(q)
    solved = camera.configuration_at(X, panda.nominal_q, margin=0.01)
    t, r = pose_error(camera.pose(solved), X)
    assert t < 1e-4 and r < 0.01
    far = X.copy()
    far[:3, 3] += [5.0, 0.0, 0.0]  # out of reach
    assert camera.configuration_at(far, panda.nominal_q) is None
