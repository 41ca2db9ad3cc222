"""Top-down grasps: the tool centre point at an object's centre, the hand pointing down (-z),
the fingers closing across the object's yaw; the arm configurations that reach them."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drake_base.robots import Robot

#: The hand approaches and leaves every grasp from this far above it, along its axis (m).
APPROACH_HEIGHT = 0.10
#: Tolerances of a grasp configuration: TCP position (m) and orientation (rad).
GRASP_TOLERANCE = (1e-4, 1e-3)


def grasp_pose(X_WO: np.ndarray) -> np.ndarray:
    """X_WT, the tool centre point's pose grasping an object at X_WO (its centre, yaw about z):
    at the centre, its z axis pointing down, its y axis (the fingers' closing direction) along
    the object's y axis."""
    flip = np.diag([1.0, -1.0, -1.0])  # a half turn about x
    X = np.eye(4)
    X[:3, :3] = X_WO[:3, :3] @ flip
    X[:3, 3] = X_WO[:3, 3]
    return X


def above(X_WT: np.ndarray, height: float) -> np.ndarray:
    """``X_WT`` moved ``height`` metres up (along -z of a downward-pointing hand)."""
    X = X_WT.copy()
    X[2, 3] += height
    return X


def tcp_pose(robot: Robot, q) -> np.ndarray:
    """X_WT, the tool centre point's pose at configuration ``q`` (forward kinematics)."""
    from drake_base.kinematics import SerialChainKinematics

    X_ET = robot.X_ET
    R_WE, p_WT = SerialChainKinematics(robot.plant, robot.end_effector_frame(),
                                       p_EP=X_ET[:3, 3]).rotation_and_position(
        np.asarray(q, float))
    X = np.eye(4)
    X[:3, :3] = R_WE @ X_ET[:3, :3]
    X[:3, 3] = p_WT
    return X


def tool_roll_joints(robot: Robot, samples: int = 8, seed: int = 0) -> np.ndarray:
    """Mask (n,) of the joints that only roll the hand about its own axis: turning one leaves
    the tool centre point and the hand's axis where they were, at every one of ``samples``
    random configurations (a wrist's last joint, its axis through the tool centre point). With
    the hand down, such a joint sets the grasp's yaw and nothing else."""
    X_ET = robot.X_ET

    def tcp_and_axis(q: np.ndarray) -> np.ndarray:
        R_WE, p_WE = robot.kinematics.rotation_and_position(q)
        return np.hstack([p_WE + R_WE @ X_ET[:3, 3], R_WE @ X_ET[:3, 2]])

    q = robot.random_configurations(samples, np.random.default_rng(seed))
    reference = tcp_and_axis(q)
    mask = np.zeros(robot.num_positions, bool)
    for j in range(robot.num_positions):
        turned = q.copy()
        turned[:, j] += 1.0
        mask[j] = np.allclose(tcp_and_axis(turned), reference, atol=1e-9)
    return mask


def hand_down_error(robot: Robot, q, x) -> tuple[float, float]:
    """How far configuration ``q`` is from a hand-down grasp at ``x``: the tool centre point's
    distance from ``x`` (m) and the angle of the hand's axis from straight down (rad)."""
    X = tcp_pose(robot, q)
    return (float(np.linalg.norm(X[:3, 3] - np.asarray(x, float))),
            float(np.arccos(np.clip(-X[2, 2], -1.0, 1.0))))


def tcp_configuration(robot: Robot, X_WT: np.ndarray, seeds: np.ndarray,
                      accept: Callable[[np.ndarray], bool] | None = None) -> np.ndarray | None:
    """A configuration putting the robot's tool centre point (``robot.X_ET``) at X_WT, from
    Drake's ``InverseKinematics`` started at each of ``seeds`` (nearest the seed, inside the
    joint limits) in turn: the first that ``accept`` (e.g. collision-free) takes; None if
    none."""
    from pydrake.math import RotationMatrix
    from pydrake.multibody.inverse_kinematics import InverseKinematics
    from pydrake.solvers import Solve

    plant, frame = robot.plant, robot.end_effector_frame()
    X_ET = robot.X_ET
    tol_p, tol_r = GRASP_TOLERANCE
    for seed in np.atleast_2d(seeds):
        ik = InverseKinematics(plant)
        q = ik.q()
        ik.AddPositionConstraint(frame, X_ET[:3, 3], plant.world_frame(), X_WT[:3, 3] - tol_p,
                                 X_WT[:3, 3] + tol_p)
        ik.AddOrientationConstraint(plant.world_frame(), RotationMatrix(X_WT[:3, :3]), frame,
                                    RotationMatrix(X_ET[:3, :3]), tol_r)
        ik.prog().AddQuadraticErrorCost(np.eye(len(seed)), seed, q)
        result = Solve(ik.prog(), seed)
        if not result.is_success():
            continue
        solution = np.clip(result.GetSolution(q), robot.position_lower, robot.position_upper)
        if accept is None or accept(solution):
            return solution
    return None
