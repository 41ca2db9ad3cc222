"""Eye-in-hand RTVS: the camera on the arm's flange, moved by differential IK."""

import subprocess
import sys

import numpy as np
import pytest
import torch

from drake_base.config import ConfigError
from drake_rtvs.eye_in_hand import ARM_EVENTS, camera_kinematics
from drake_rtvs.scenes.scene import EYE_IN_HAND_DIR, load_scene, shipped_scenes
from drake_rtvs.se3 import pose_error, pose_from_xyz_rpy
from drake_rtvs.servo import ServoOptions, render_at, run_servo

torch.set_num_threads(1)
X_FC = pose_from_xyz_rpy([0.05, 0.0, 0.04], [0.0, 0.0, 0.0])


def _scene_text(name="desk_panda_close", **replace) -> str:
    text = (EYE_IN_HAND_DIR / f"{name}.yaml").read_text()
    text = text.replace("../textures/", f"{EYE_IN_HAND_DIR.parent / 'textures'}/")
    for old, new in replace.items():
        assert old in text
        text = text.replace(old, new)
    return text


def test_shipped_eye_in_hand_scenes(panda, ur5e):
    names = shipped_scenes("eye-in-hand")
    by_robot = {"panda": [], "ur5e": []}
    for name in names:
        scene = load_scene(name)
        assert scene.kind == "eye-in-hand"
        by_robot[scene.arm.robot].append(scene)
        t, r = pose_error(scene.X_WC_initial, scene.X_WC_goal)
        assert 0.03 <= t <= 0.3 and 10 <= r <= 30, name
    for robot, scenes in by_robot.items():
        assert len(scenes) >= 4, robot
        arm = panda if robot == "panda" else ur5e
        margin = [min(np.min(s.arm.q_initial - arm.position_lower),
                      np.min(arm.position_upper - s.arm.q_initial)) for s in scenes]
        assert min(margin) < 0.1, f"{robot}: no scene starts near a joint limit"
    assert not set(names) & set(shipped_scenes("free"))


def test_camera_pose_is_the_plants_forward_kinematics(panda, ur5e):
    """The scene's camera poses: the flange's pose from the plant, times X_FC."""
    for name in ("desk_panda_front", "desk_ur5e_side"):
        scene = load_scene(name)
        robot = panda if scene.arm.robot == "panda" else ur5e
        context = robot.plant.CreateDefaultContext()
        for q, X in ((scene.arm.q_initial, scene.X_WC_initial),
                     (scene.arm.q_goal, scene.X_WC_goal)):
            robot.plant.SetPositions(context, q)
            X_WF = robot.end_effector_frame().CalcPoseInWorld(context).GetAsMatrix4()
            np.testing.assert_allclose(X, X_WF @ scene.arm.X_FC, atol=1e-12)


@pytest.mark.parametrize("replace,message", [
    ({"\nobjects:": "\ninitial_pose: {xyz: [0, 0, 1], rpy_deg: [0, 0, 0]}\nobjects:"},
     "not both"),
    ({"q_initial: [": "q_initial: [0.1, "}, r"robot.q_initial .*must be 7"),
    ({"name: panda": "name: kuka"}, "robot.name 'kuka' is not a known robot"),
    ({"q_goal: [-0.2, -0.2, 0, -2.4": "q_goal: [-0.2, -0.2, 0, -0.01"},
     "robot.q_goal is outside panda's joint limits"),
])
def test_scene_file_errors(tmp_path, replace, message):
    bad = tmp_path / "bad.yaml"
    bad.write_text(_scene_text(**replace))
    with pytest.raises(ConfigError, match=message) as error:
        load_scene(str(bad))
    assert str(bad) in str(error.value)


def test_neither_poses_nor_robot_is_an_error(tmp_path):
    text = _scene_text()
    start = text.index("\nrobot:")
    end = text.index("\nobjects:")
    bad = tmp_path / "neither.yaml"
    bad.write_text(text[:start] + text[end:])
    with pytest.raises(ConfigError, match="needs initial_pose and goal_pose .* or a robot block"):
        load_scene(str(bad))


@pytest.mark.parametrize("robot", ["panda", "ur5e"])
def test_differential_ik_delivers_the_twist(robot):
    from drake_base.robots import get_robot

    arm = get_robot(robot)
    camera = camera_kinematics(robot, X_FC)
    q = arm.nominal_q + 0.1
    twist = np.array([0.05, -0.02, 0.03, 0.1, 0.0, -0.05])  # camera frame, linear first
    step = camera.step(q, np.zeros_like(q), twist, 0.1)
    assert step.delivered == pytest.approx(1.0, abs=1e-4) and not step.refused
    X0, X1 = camera.pose(q), camera.pose(step.q_next)
    moved = np.linalg.inv(X0) @ X1  # the camera's motion in its own frame
    np.testing.assert_allclose(moved[:3, 3] / 0.1, twist[:3], atol=2e-3)
    assert np.all(np.abs(step.v) <= arm.velocity_limit + 1e-9)


@pytest.mark.parametrize("robot", ["panda", "ur5e"])
def test_a_twist_too_sharp_to_follow_gets_the_nearest_velocity_not_a_dead_stop(robot):
    """The twist reverses while the arm moves fast: no joint velocity within the acceleration
    limits keeps its direction, so the solver refuses it; the arm then brakes within its limits
    and comes nearer the twist than braking alone, instead of jumping to rest."""
    from drake_base.robots import get_robot
    from drake_rtvs.eye_in_hand import velocity_bounds

    arm = get_robot(robot)
    camera = camera_kinematics(robot, X_FC)
    q = arm.nominal_q + 0.1
    twist = np.array([0.05, -0.02, 0.03, 0.1, 0.0, -0.05])
    dt = 0.02
    v_fast = camera.step(q, np.zeros_like(q), 10 * twist, 1.0).v  # moving along the twist
    step = camera.step(q, v_fast, -twist, dt)
    assert step.refused
    lower, upper = velocity_bounds(q, v_fast, dt, arm)
    assert np.all(step.v >= lower - 1e-9) and np.all(step.v <= upper + 1e-9)
    assert np.all(np.abs(step.v - v_fast) <= arm.acceleration_limit * dt + 1e-9)
    _, J = camera.pose_and_jacobian(q)
    R = camera.pose(q)[:3, :3]
    V = -np.r_[R @ twist[3:], R @ twist[:3]]
    brake = v_fast - np.clip(v_fast, -arm.acceleration_limit * dt, arm.acceleration_limit * dt)
    assert np.linalg.norm(J @ step.v - V) < np.linalg.norm(J @ brake - V)


def test_velocity_bounds_brake_hardest_where_a_joint_cannot_stop_in_time(panda):
    """The box of one step's joint velocities: the velocity, acceleration and position limits
    intersected; a joint too fast to stay inside its position limit gets the hardest braking its
    acceleration limit allows, both bounds equal."""
    from drake_rtvs.eye_in_hand import velocity_bounds

    dt = 0.02
    q = panda.nominal_q.copy()
    v = np.zeros(7)
    q[6] = panda.position_upper[6] - 0.001  # 1 mm of travel left
    v[6] = 2.0  # rad/s toward it: stopping takes 2 / 20 = 0.1 s, far more than 1 mm allows
    lower, upper = velocity_bounds(q, v, dt, panda)
    brake = v[6] - panda.acceleration_limit[6] * dt
    assert lower[6] == upper[6] == pytest.approx(brake)
    free = np.arange(6)  # the joints at rest: +-a dt around 0, inside the other limits
    np.testing.assert_allclose(upper[free], panda.acceleration_limit[free] * dt)
    np.testing.assert_allclose(lower[free], -panda.acceleration_limit[free] * dt)


def test_differential_ik_stops_at_the_joint_limit(panda):
    """A twist that drives joint 7 past its limit: the arm stops at it, reports it, and
    delivers less than asked; q never leaves the limits."""
    camera = camera_kinematics("panda", X_FC)
    q = panda.nominal_q.copy()
    q[6] = panda.position_upper[6] - 0.01
    _, J = camera.pose_and_jacobian(q)
    v7 = np.zeros(7)
    v7[6] = 1.0  # the twist joint 7 alone would make, at 1 rad/s
    X = camera.pose(q)
    V = J @ v7
    twist = np.r_[X[:3, :3].T @ V[3:], X[:3, :3].T @ V[:3]]
    v, events = np.zeros(7), np.zeros(len(ARM_EVENTS))
    for _ in range(5):
        step = camera.step(q, v, twist, 0.1)
        q, v = step.q_next, step.v
        events += step.events
        assert panda.within_limits(q)
    assert events[ARM_EVENTS.index("joint_limit_steps")] >= 1
    assert events[ARM_EVENTS.index("scaled_steps")] >= 1


def test_arm_kinematics_system_steps_like_the_math():
    from drake_rtvs.systems import ArmKinematics

    camera = camera_kinematics("ur5e", X_FC)
    q0 = camera.robot.nominal_q
    system = ArmKinematics(camera=camera, q0=q0, dt=0.1)
    context = system.CreateDefaultContext()
    twist = np.array([0.0, 0.05, 0.0, 0.0, 0.0, 0.2])
    system.GetInputPort("twist").FixValue(context, twist)
    np.testing.assert_allclose(system.GetOutputPort("X_WC").Eval(context).reshape(4, 4),
                               camera.pose(q0))
    np.testing.assert_array_equal(system.GetOutputPort("positions").Eval(context), q0)
    state = system.EvalUniquePeriodicDiscreteUpdate(context)
    expected = camera.step(q0, np.zeros(6), twist, 0.1)
    np.testing.assert_allclose(state.get_vector(0).CopyToVector(), expected.q_next)
    with pytest.raises(ValueError, match="6 joints"):
        ArmKinematics(camera=camera, q0=np.zeros(7), dt=0.1)


def test_camera_rides_the_flange():
    """The goal image is what the flange camera sees at q_goal; another q sees another image;
    rendering an eye-in-hand scene takes q, not a pose."""
    scene = load_scene("desk_ur5e_close")
    goal, depth = render_at(scene, q=scene.arm.q_goal)
    again, _ = render_at(scene, q=scene.arm.q_goal)
    start, _ = render_at(scene, q=scene.arm.q_initial)
    np.testing.assert_array_equal(goal, again)
    assert np.abs(goal.astype(float) - start).mean() > 10
    assert 0.1 < np.median(depth) < 1.0  # the desk, below the camera
    with pytest.raises(ValueError, match="joint angles q"):
        render_at(scene, scene.X_WC_goal)


@pytest.mark.parametrize("controller", ["dfvs", "deepmpcvs", "mpcnn", "photovs", "rtvs"])
def test_every_controller_runs_eye_in_hand(controller):
    scene = load_scene("desk_panda_close")
    run = run_servo(scene, ServoOptions(controller=controller, max_steps=3))
    assert run.steps == 3 and run.q.shape == (4, 7)
    np.testing.assert_allclose(run.q[0], scene.arm.q_initial)
    camera = camera_kinematics("panda", scene.arm.X_FC)
    np.testing.assert_allclose(run.X_WC[-1], camera.pose(run.q[-1]), atol=1e-12)
    assert run.meta["within_joint_limits"] and set(run.meta["arm_events"]) == set(ARM_EVENTS)


@pytest.mark.slow
def test_servo_cli_eye_in_hand(tmp_path):
    out = tmp_path / "run.npz"
    proc = subprocess.run([sys.executable, "-m", "drake_rtvs", "servo", "--scene",
                           "desk_ur5e_close", "--controller", "dfvs", "--out", str(out),
                           "--max-steps", "4"], capture_output=True, text=True)
    assert proc.returncode == 3, proc.stderr  # the budget ran out
    assert "arm ur5e: within joint limits True" in proc.stdout
    with np.load(out) as f:
        K = len(f["velocity"])
        assert K == 4 and f["q"].shape == (K + 1, 6) and f["X_WC"].shape == (K + 1, 4, 4)


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rtvs_converges_eye_in_hand(seed):
    """The default loop with the camera on the Panda, starting 0.05 rad from joint 7's limit,
    three seeds, a budget over twice the slowest run measured (306, 314 and 270 steps for seeds
    0, 1, 2 in results/rtvs_eye_in_hand, with the in-loop SIFT front end; 259 at seed 0 with
    the asynchronous default): within 1 cm and 0.5 degree by forward kinematics of
    the final q, the joint limits never exceeded, the acceleration limits kept at every step
    (a refused twist, turning faster than the joints can follow, gets the nearest feasible
    velocity: at most 3% of the steps, twice the 1.3% measured)."""
    scene = load_scene("desk_panda_limit")
    run = run_servo(scene, ServoOptions(controller="rtvs", seed=seed, max_steps=700))
    assert run.status == "converged"
    camera = camera_kinematics("panda", scene.arm.X_FC)
    t, r = pose_error(camera.pose(run.q[-1]), scene.X_WC_goal)
    assert t <= 0.01 and r <= 0.5
    from drake_base.robots import get_robot

    panda = get_robot("panda")
    assert panda.within_limits(run.q)
    dt = ServoOptions().dt
    v = np.vstack([np.zeros(7), np.diff(run.q, axis=0) / dt])
    assert np.all(np.abs(np.diff(v, axis=0)) <= panda.acceleration_limit * dt * (1 + 1e-6) + 1e-9)
    assert run.meta["arm_events"]["refused_steps"] <= 0.03 * run.steps
