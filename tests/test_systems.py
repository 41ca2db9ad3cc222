"""Each LeafSystem on its own: FixValue the inputs, Eval the outputs and the periodic update."""

import numpy as np
import pytest
from pydrake.systems.sensors import ImageRgba8U

from drake_pickplace.execution.systems import MetricIKController, ValueFunction
from drake_pickplace.learning.value_functions import get_cost
from drake_rtvs.se3 import apply_twist


def test_value_function_outputs(panda):
    cost = get_cost("panda", "delan")
    system = ValueFunction(cost)
    context = system.CreateDefaultContext()
    x, goal = np.array([0.4, -0.2, 0.4]), np.array([0.3, 0.3, 0.5])
    system.GetInputPort("position").FixValue(context, x)
    system.GetInputPort("goal").FixValue(context, goal)
    value = system.GetOutputPort("value").Eval(context)
    np.testing.assert_allclose(value, cost.arc_length(x[None], goal[None]), rtol=1e-6)
    H = system.GetOutputPort("metric").Eval(context).reshape(3, 3)
    np.testing.assert_allclose(H, cost.metric(x, goal), rtol=1e-6)
    assert np.all(np.linalg.eigvalsh(H) > 0)
    e = system.GetOutputPort("error").Eval(context)
    np.testing.assert_allclose(e, cost.error(x, goal), rtol=1e-6)
    np.testing.assert_allclose(np.sqrt(e @ H @ e), value[0], rtol=1e-4)


def test_metric_ik_controller_step(panda):
    system = MetricIKController(panda)
    q = panda.nominal_q
    goal = panda.fk(q) + np.array([0.05, -0.03, 0.02])

    def first_tick(error=None, at=goal):
        context = system.CreateDefaultContext()  # each context holds its own leg
        system.GetInputPort("measured_position").FixValue(context, q)
        system.GetInputPort("goal").FixValue(context, at)
        system.GetInputPort("metric").FixValue(context, np.eye(3).ravel())
        if error is not None:
            system.GetInputPort("error").FixValue(context, error)
        np.testing.assert_allclose(system.GetOutputPort("flange_position").Eval(context),
                                   panda.fk(q))
        np.testing.assert_array_equal(system.GetOutputPort("commanded_velocity").Eval(context),
                                      0.0)
        qd = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
        return qd, system.leg(context)

    qd, leg = first_tick()
    dt = system._step.options.dt
    assert leg.k == 1 and not leg.done and np.array_equal(leg.x_goal, goal)
    assert np.linalg.norm(panda.fk(q + qd * dt) - goal) < np.linalg.norm(panda.fk(q) - goal)
    assert np.all(np.abs(qd) <= panda.velocity_limit + 1e-9)
    # The error input, when connected, is what H weighs instead of flange - goal.
    same, _ = first_tick(panda.fk(q) - goal)
    np.testing.assert_allclose(same, qd, atol=1e-9)
    away, _ = first_tick(-(panda.fk(q) - goal))
    assert np.linalg.norm(panda.fk(q + away * dt) - goal) > np.linalg.norm(panda.fk(q) - goal)
    qd, leg = first_tick(at=panda.fk(q))  # at the goal: hold still, the leg is over
    np.testing.assert_array_equal(qd, 0.0)
    assert leg.done and leg.result.reached and leg.result.steps == 0


def test_camera_kinematics_applies_the_twist():
    from drake_rtvs.scenes.scene_builder import free_body_positions
    from drake_rtvs.systems import CameraKinematics

    X0 = np.eye(4)
    X0[:3, 3] = [1.0, 2.0, 0.5]
    system = CameraKinematics(X_WC0=X0, dt=0.1, noise_sigma=0.3)
    context = system.CreateDefaultContext()
    twist = np.array([0.1, 0.0, -0.2, 0.0, 0.3, 0.1])
    system.GetInputPort("twist").FixValue(context, twist)
    np.testing.assert_allclose(system.GetOutputPort("positions").Eval(context),
                               free_body_positions(X0))
    # Noise unconnected: exactly the commanded twist.
    X1 = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_allclose(X1.reshape(4, 4), apply_twist(X0, twist, 0.1), atol=1e-12)
    noise = np.array([1.0, 0, 0, 0, 0, 0])
    system.GetInputPort("noise").FixValue(context, noise)
    X1 = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    np.testing.assert_allclose(X1.reshape(4, 4), apply_twist(X0, twist + 0.3 * noise, 0.1),
                               atol=1e-12)


@pytest.fixture(scope="module")
def servo_images():
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.servo import render_at

    scene = load_scene("gallery_easy")
    goal, _ = render_at(scene, scene.X_WC_goal)
    start, _ = render_at(scene, scene.X_WC_initial)
    return scene, goal, start


def _rgba(rgb: np.ndarray) -> ImageRgba8U:
    image = ImageRgba8U(rgb.shape[1], rgb.shape[0])
    image.mutable_data[..., :3] = rgb
    image.mutable_data[..., 3] = 255
    return image


_SCALE = np.r_[np.full(3, 0.05), np.full(3, 0.05)]


def _dense_flow_controller(servo_images, **kwargs):
    """A DFVS controller of the scene's goal image, 0.1 s a step, at most 10 steps. (The dense
    flow alone: the coarse front end's first ticks hold still, matching the entry image in
    its worker.)"""
    from drake_rtvs.control.laws import LawOptions
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.scenes.scene_builder import intrinsics
    from drake_rtvs.systems import VisualServoController

    scene, goal, _ = servo_images
    law = make_law("dfvs", intrinsics(scene), goal, _SCALE, LawOptions(front_end="flow"))
    h, w = goal.shape[:2]
    return VisualServoController(law=law, goal_image=goal, dt=0.1, velocity_scale=_SCALE / 0.1,
                                 max_steps=10, width=w, height=h, **kwargs)


def test_visual_servo_controller_tick_and_status(servo_images):
    from drake_rtvs.perception.photometric import ServoStatus
    from drake_rtvs.systems import RECORD_FIELDS

    _, goal, start = servo_images
    scale = _SCALE
    system = _dense_flow_controller(servo_images)
    context, other = system.CreateDefaultContext(), system.CreateDefaultContext()
    system.GetInputPort("color_image").FixValue(context, _rgba(start))
    assert system.status(context) == ServoStatus.RUNNING
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    twist = update.get_vector(0).CopyToVector()
    record = dict(zip(RECORD_FIELDS, update.get_vector(1).CopyToVector()))
    assert np.any(twist != 0) and np.all(np.abs(twist) <= scale / 0.1 + 1e-12)
    assert record["step"] == 1 and record["status"] == ServoStatus.RUNNING
    assert record["photometric_error"] > 500
    # The tick advanced this context's law only: two contexts share nothing.
    assert system.law(context).previous is not None and system.law(other).previous is None
    # At the goal image the run converges and the twist is zero.
    system.GetInputPort("color_image").FixValue(other, _rgba(goal))
    update = system.EvalUniquePeriodicDiscreteUpdate(other)
    np.testing.assert_array_equal(update.get_vector(0).CopyToVector(), 0.0)
    assert update.get_vector(1)[RECORD_FIELDS.index("status")] == ServoStatus.CONVERGED


def test_the_first_tick_does_not_converge_on_an_unmeasured_image_motion(servo_images):
    """Stopping at the first crossing (settle_steps 0) with the image-motion stop on: before
    the law has measured any motion, the run cannot count as converged by it."""
    from drake_rtvs.perception.photometric import ServoStatus
    from drake_rtvs.systems import RECORD_FIELDS

    _, _, start = servo_images
    system = _dense_flow_controller(servo_images, settle_steps=0, flow_converged_px=0.5)
    context = system.CreateDefaultContext()
    system.GetInputPort("color_image").FixValue(context, _rgba(start))
    update = system.EvalUniquePeriodicDiscreteUpdate(context)
    assert update.get_vector(1)[RECORD_FIELDS.index("status")] == ServoStatus.RUNNING
