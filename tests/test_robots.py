import subprocess
import sys

import numpy as np
import pytest
from pydrake.multibody.tree import JacobianWrtVariable

from drake_base.dh_urdf import UR5E_DH, dh_forward_kinematics, dh_to_urdf
from drake_base.packages import MODELS_DIR
from drake_base.robots import get_robot, known_robots


def test_known_robots():
    assert {"panda", "ur5e"} <= set(known_robots())


def test_unknown_robot_lists_known_ones():
    with pytest.raises(ValueError, match="unknown robot 'kuka'.*panda.*ur5e"):
        get_robot("kuka")


def test_shipped_ur5e_urdf_is_generated_from_dh_table():
    assert (MODELS_DIR / "ur5e.urdf").read_text() == dh_to_urdf("ur5e", UR5E_DH)


def test_ur5e_flange_matches_dh_formula(ur5e):
    rng = np.random.default_rng(0)
    q = ur5e.random_configurations(50, rng)
    context = ur5e.plant.CreateDefaultContext()
    frame = ur5e.end_effector_frame()
    assert frame.name() == "tool0"
    for qi in q:
        ur5e.plant.SetPositions(context, qi)
        X_WE = frame.CalcPoseInWorld(context).GetAsMatrix4()
        np.testing.assert_allclose(X_WE, dh_forward_kinematics(qi, UR5E_DH), atol=1e-9)


def test_ur5e_limits(ur5e):
    two_pi = 2 * np.pi
    np.testing.assert_allclose(ur5e.position_upper, [two_pi, two_pi, np.pi, two_pi, two_pi, two_pi])
    np.testing.assert_allclose(ur5e.position_lower, -ur5e.position_upper)
    np.testing.assert_allclose(ur5e.velocity_limit, np.pi)


@pytest.mark.parametrize("name", ["panda", "ur5e"])
def test_batched_kinematics_match_plant(name):
    robot = get_robot(name)
    plant = robot.plant
    context = plant.CreateDefaultContext()
    frame = robot.end_effector_frame()
    q = robot.random_configurations(20, np.random.default_rng(1))
    p, J = robot.fk_jacobian(q)
    for qi, pi, Ji in zip(q, p, J):
        plant.SetPositions(context, qi)
        p_ref = plant.CalcPointsPositions(context, frame, np.zeros(3), plant.world_frame())
        J_ref = plant.CalcJacobianTranslationalVelocity(
            context, JacobianWrtVariable.kQDot, frame, np.zeros(3), plant.world_frame(),
            plant.world_frame())
        np.testing.assert_allclose(pi, p_ref.ravel(), atol=1e-12)
        np.testing.assert_allclose(Ji, J_ref, atol=1e-12)
        # one configuration takes its own path (3x3 products): the batch's row, frame and all
        for single, batched in zip(robot.kinematics.pose_and_jacobians(qi),
                                   robot.kinematics.pose_and_jacobians(np.stack([qi, qi]))):
            np.testing.assert_allclose(single, batched[0], atol=1e-12)
    np.testing.assert_allclose(robot.fk(q[0]), p[0])


def test_panda_model_and_limits(panda):
    assert panda.num_positions == 7
    assert panda.end_effector_frame().name() == "panda_link8"
    assert np.all(panda.position_lower < panda.nominal_q)
    assert np.all(panda.nominal_q < panda.position_upper)
    np.testing.assert_allclose(panda.acceleration_limit, [15, 7.5, 10, 12.5, 15, 20, 20])


@pytest.mark.parametrize("package", ["drake_pickplace", "drake_rtvs"])
def test_cli_help(package):
    out = subprocess.run([sys.executable, "-m", package, "--help"], capture_output=True,
                         text=True, check=True).stdout
    assert "subcommands" in out


def test_robots_subcommand():
    out = subprocess.run([sys.executable, "-m", "drake_pickplace", "robots"], capture_output=True,
                         text=True, check=True).stdout
    assert "panda_joint7" in out and "joint6" in out
    bad = subprocess.run([sys.executable, "-m", "drake_pickplace", "robots", "--robot", "x"],
                         capture_output=True, text=True)
    assert bad.returncode == 2 and "'x'" in bad.stderr and "panda" in bad.stderr
