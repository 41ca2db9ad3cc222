"""Eye-in-hand kinematics: a camera on an arm's flange.

:class:`CameraOnArm` gives the camera's pose and 6-D Jacobian at a configuration and turns a
camera twist into joint velocities with Drake's ``DoDifferentialInverseKinematics`` under the arm's
position, velocity and acceleration limits: the joint velocity whose camera velocity has the
twist's direction and comes as close to its size as the limits allow. Each step also reports what
shaped it (a joint at its limit, a near-singular Jacobian, a scaled-down or refused twist).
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
    refused: bool  # the solver found no solution (the arm holds still)

    @property
    def events(self) -> np.ndarray:
        return np.array([self.at_limit, self.sigma_min < SINGULAR_TOLERANCE,
                         self.delivered < 0.99, self.refused], float)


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
        v = np.zeros_like(q) if refused else np.asarray(result.joint_velocities, float).ravel()
        r = self.robot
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
