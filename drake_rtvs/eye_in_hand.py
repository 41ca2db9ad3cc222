"""Eye-in-hand kinematics: a camera on an arm's flange.

:class:`CameraOnArm` gives the camera's pose and 6-D Jacobian at a configuration and turns a
camera twist into joint velocities with Drake's ``DoDifferentialInverseKinematics`` under the arm's
position, velocity and acceleration limits: the joint velocity whose camera velocity has the
twist's direction and comes as close to its size as the limits allow. Where no joint velocity within
the limits keeps the twist's direction (the twist turned faster than the joints can accelerate),
the solver refuses it and the arm takes the joint velocity within the limits whose camera velocity
is nearest the twist (:func:`nearest_feasible_velocity`) instead of stopping dead, which no arm
can do in one step either. Each step also reports what shaped it (a joint at its limit, a
near-singular Jacobian, a scaled-down or refused twist).
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np

from drake_base.kinematics import SerialChainKinematics
from drake_base.robots import Robot, get_robot

#: A joint closer than this to a position limit counts as at the limit (rad).
LIMIT_MARGIN = 5e-3
#: The Jacobian counts as near-singular when its smallest singular value is below this.
SINGULAR_TOLERANCE = 1e-2
#: Per-step events, in the order of :attr:`ArmStep.events` (counts over a run).
ARM_EVENTS = ("joint_limit_steps", "singular_steps", "scaled_steps", "refused_steps")


@dataclasses.dataclass
class ArmStep:
    """One differential-IK step: the joint velocity and what limited it."""

    v: np.ndarray  # joint velocity (rad/s)
    q_next: np.ndarray  # q + v dt, inside the position limits
    delivered: float  # |J v| / |V|: the fraction of the twist the arm delivers (1 when V = 0)
    sigma_min: float  # the smallest singular value of the camera Jacobian at q
    at_limit: bool  # some joint of q_next within LIMIT_MARGIN of its position limit
    refused: bool  # no velocity within the limits keeps the twist's direction (v is the nearest)

    @property
    def events(self) -> np.ndarray:
        return np.array([self.at_limit, self.sigma_min < SINGULAR_TOLERANCE,
                         self.delivered < 0.99, self.refused], float)


def velocity_bounds(q, v_previous, dt: float, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """The box of joint velocities the limits allow for one step of ``dt`` from ``q`` at
    ``v_previous``: velocity limits, acceleration limits and staying inside the position limits
    (the constraints of ``DoDifferentialInverseKinematics``). A joint moving too fast to stop
    inside its position limit gets the hardest braking its acceleration limit allows."""
    q, v_previous = np.asarray(q, float), np.asarray(v_previous, float)
    accel_lo = v_previous - robot.acceleration_limit * dt
    accel_hi = v_previous + robot.acceleration_limit * dt
    other_lo = np.maximum(-robot.velocity_limit, (robot.position_lower - q) / dt)
    other_hi = np.minimum(robot.velocity_limit, (robot.position_upper - q) / dt)
    lo, hi = np.maximum(accel_lo, other_lo), np.minimum(accel_hi, other_hi)
    empty = lo > hi
    brake = np.where(accel_lo > other_hi, accel_lo, accel_hi)  # the accel bound nearest the rest
    return np.where(empty, brake, lo), np.where(empty, brake, hi)


def nearest_feasible_velocity(J: np.ndarray, V: np.ndarray, lower: np.ndarray,
                              upper: np.ndarray, v_previous: np.ndarray) -> np.ndarray:
    """argmin |J v - V|^2 (+ 1e-6 |v - v_previous|^2, which picks the smoothest of equally near
    ones) over lower <= v <= upper: a box-constrained least-squares program."""
    from pydrake.solvers import MathematicalProgram, Solve

    n = J.shape[1]
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(n, "v")
    prog.AddQuadraticCost(2 * (J.T @ J + 1e-6 * np.eye(n)),
                          -2 * (J.T @ V + 1e-6 * v_previous), v, is_convex=True)
    prog.AddBoundingBoxConstraint(lower, upper, v)
    result = Solve(prog)
    if not result.is_success():
        raise RuntimeError(f"the nearest-velocity program failed: {result.get_solution_result()}")
    return np.clip(result.GetSolution(v), lower, upper)


class CameraOnArm:
    """A camera rigidly mounted at X_FC on ``robot``'s end-effector (flange) frame."""

    def __init__(self, robot: Robot, X_FC: np.ndarray):
        self.robot = robot
        self.X_FC = np.asarray(X_FC, float)
        self._chain = SerialChainKinematics(robot.plant, robot.end_effector_frame(),
                                            p_EP=self.X_FC[:3, 3])
        self._R_FC = self.X_FC[:3, :3]
        self._params: dict[float, object] = {}

    def pose(self, q) -> np.ndarray:
        """X_WC (4, 4) at configuration ``q`` (n,)."""
        R_WF, p_WC = self._chain.rotation_and_position(np.asarray(q, float))
        return self._camera_pose(R_WF, p_WC)

    def pose_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """X_WC and the camera frame's spatial-velocity Jacobian J (6, n), rows [w_WC; v_WC]
        expressed in world (Drake's SpatialVelocity order)."""
        R_WF, p_WC, Jv, Jw = self._chain.pose_and_jacobians(np.asarray(q, float))
        return self._camera_pose(R_WF, p_WC), np.vstack([Jw, Jv])

    def _camera_pose(self, R_WF: np.ndarray, p_WC: np.ndarray) -> np.ndarray:
        X = np.eye(4)
        X[:3, :3] = R_WF @ self._R_FC
        X[:3, 3] = p_WC
        return X

    def _parameters(self, dt: float):
        from pydrake.multibody.inverse_kinematics import DifferentialInverseKinematicsParameters

        if dt not in self._params:
            r, n = self.robot, self.robot.num_positions
            params = DifferentialInverseKinematicsParameters(n, n)
            params.set_time_step(dt)
            params.set_joint_position_limits((r.position_lower, r.position_upper))
            params.set_joint_velocity_limits((-r.velocity_limit, r.velocity_limit))
            params.set_joint_acceleration_limits((-r.acceleration_limit, r.acceleration_limit))
            self._params[dt] = params
        return self._params[dt]

    def step(self, q, v_previous, twist_C, dt: float) -> ArmStep:
        """The joint velocity that moves the camera with the camera-frame twist (v, w)
        (linear first, as the servo laws give it) for ``dt`` seconds, within the limits."""
        from pydrake.multibody.inverse_kinematics import DoDifferentialInverseKinematics

        q = np.asarray(q, float)
        twist_C = np.asarray(twist_C, float)
        X, J = self.pose_and_jacobian(q)
        R = X[:3, :3]
        V = np.r_[R @ twist_C[3:], R @ twist_C[:3]]
        result = DoDifferentialInverseKinematics(q, np.asarray(v_previous, float), V, J,
                                                 self._parameters(dt))
        refused = result.joint_velocities is None
        r = self.robot
        bounds = velocity_bounds(q, v_previous, dt, r)
        if refused:
            v = nearest_feasible_velocity(J, V, *bounds, np.asarray(v_previous, float))
        else:  # (the solver's tolerance can leave it a fraction of a percent outside the box)
            v = np.clip(np.asarray(result.joint_velocities, float).ravel(), *bounds)
        q_next = np.clip(q + v * dt, r.position_lower, r.position_upper)
        size = float(np.linalg.norm(V))
        delivered = 1.0 if size < 1e-12 else float(np.linalg.norm(J @ v) / size)
        at_limit = bool(np.any(q_next - r.position_lower < LIMIT_MARGIN)
                        or np.any(r.position_upper - q_next < LIMIT_MARGIN))
        sigma_min = float(np.linalg.svd(J, compute_uv=False)[-1])
        return ArmStep(v=v, q_next=q_next, delivered=delivered, sigma_min=sigma_min,
                       at_limit=at_limit, refused=refused)


def camera_kinematics(robot_name: str, X_FC: np.ndarray) -> CameraOnArm:
    """A :class:`CameraOnArm` for the named robot (its plant is built once per process)."""
    return _camera_on_arm(robot_name, tuple(np.asarray(X_FC, float).ravel()))


@cache
def _camera_on_arm(robot_name: str, X_FC: tuple) -> CameraOnArm:
    return CameraOnArm(get_robot(robot_name), np.reshape(X_FC, (4, 4)))
