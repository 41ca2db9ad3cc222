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

:class:`ArmOptions` brings the arm's limits into the step (each off in the shipped
configuration): joint centring in the differential IK's null space (a redundant arm such as the
7-joint Panda moves its joints toward the middle of their ranges where the camera's motion
leaves them free), velocity dampers that slow a joint as it nears a position limit (it arrives
at rest instead of at speed), and steering: every step takes the joint velocity within the
limits whose camera velocity is nearest the twist, so a twist one joint cannot follow is turned
by the others rather than scaled down as a whole (an arm of fewer than six joints is always
steered: it can follow almost no twist in direction). The nearest velocity v* never works against
the twist: v = 0 is feasible, so |J v* - V|^2 <= |V|^2, hence V . J v* >= |J v*|^2 / 2 >= 0.
"""

from __future__ import annotations

import dataclasses
from functools import cache

import numpy as np

from drake_base.kinematics import SerialChainKinematics
from drake_base.robots import Robot, get_robot
from drake_rtvs.se3 import pose_error

#: A joint closer than this to a position limit counts as at the limit (rad).
LIMIT_MARGIN = 5e-3
#: The Jacobian counts as near-singular when its smallest singular value is below this.
SINGULAR_TOLERANCE = 1e-2
#: A damped joint's allowed approach speed reaches zero this far (rad) from its limit.
DAMPER_STOP = 2 * LIMIT_MARGIN
#: Per-step events, in the order of :attr:`ArmStep.events` (counts over a run).
ARM_EVENTS = ("joint_limit_steps", "singular_steps", "scaled_steps", "refused_steps")


@dataclasses.dataclass(frozen=True)
class ArmOptions:
    """How a camera twist becomes joint velocities (see the module's docstring)."""

    #: Joint centring in the null space: the joints drift toward the middle of their limits at
    #: this rate (1/s) where the camera's motion leaves them free; 0: none (the shipped loop).
    centring_gain: float = 0.0
    #: Velocity dampers: within this distance (rad) of a position limit a joint's speed toward
    #: it falls linearly from its velocity limit to zero at ``DAMPER_STOP``; 0: none.
    damper_distance: float = 0.0
    #: Every step the nearest feasible camera velocity to the twist (steered), instead of
    #: Drake's direction-keeping differential IK (scaled, the shipped loop).
    steering: bool = False

    def __post_init__(self):
        for name in ("centring_gain", "damper_distance"):
            if not getattr(self, name) >= 0:
                raise ValueError(f"ArmOptions.{name} must be >= 0, got {getattr(self, name)}")
        if 0 < self.damper_distance <= DAMPER_STOP:
            raise ValueError(f"ArmOptions.damper_distance must exceed {DAMPER_STOP} rad (where "
                             f"the damped speed reaches zero), got {self.damper_distance}")


@dataclasses.dataclass
class ArmStep:
    """One differential-IK step: the joint velocity and what limited it."""

    v: np.ndarray  # joint velocity (rad/s)
    q_next: np.ndarray  # q + v dt, inside the position limits
    delivered: float  # |J v| / |V|: the fraction of the twist the arm delivers (1 when V = 0)
    sigma_min: float  # the smallest singular value of the camera Jacobian at q
    at_limit: bool  # some joint of q_next within LIMIT_MARGIN of its position limit
    refused: bool  # no velocity within the limits keeps the twist's direction (v is the nearest)
    limit_margin: float = np.inf  # q_next's nearest joint's distance to its limit (rad)

    @property
    def events(self) -> np.ndarray:
        return np.array([self.at_limit, self.sigma_min < SINGULAR_TOLERANCE,
                         self.delivered < 0.99, self.refused], float)


def joint_speed_box(q, robot: Robot, damper_distance: float = 0.0
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The joint velocity limits at ``q``: the model's, and with ``damper_distance`` > 0 the
    velocity dampers (a joint's speed toward a limit at most its velocity limit times
    (d - DAMPER_STOP) / (damper_distance - DAMPER_STOP), d its distance to the limit; never
    below zero, so moving away is always allowed)."""
    q = np.asarray(q, float)
    speed = robot.velocity_limit
    if damper_distance <= 0:
        return -speed, speed.copy()

    def allowed(distance):
        return speed * np.clip((distance - DAMPER_STOP) / (damper_distance - DAMPER_STOP), 0, 1)

    return -allowed(q - robot.position_lower), allowed(robot.position_upper - q)


def velocity_bounds(q, v_previous, dt: float, robot: Robot, speed_box=None
                    ) -> tuple[np.ndarray, np.ndarray]:
    """The box of joint velocities the limits allow for one step of ``dt`` from ``q`` at
    ``v_previous``: velocity limits (``speed_box``, default the model's), acceleration limits
    and staying inside the position limits (the constraints of
    ``DoDifferentialInverseKinematics``). A joint moving too fast to stop inside its position
    limit (or its damper's bound) gets the hardest braking its acceleration limit allows."""
    q, v_previous = np.asarray(q, float), np.asarray(v_previous, float)
    speed_lo, speed_hi = (-robot.velocity_limit, robot.velocity_limit) if speed_box is None \
        else speed_box
    accel_lo = v_previous - robot.acceleration_limit * dt
    accel_hi = v_previous + robot.acceleration_limit * dt
    other_lo = np.maximum(speed_lo, (robot.position_lower - q) / dt)
    other_hi = np.minimum(speed_hi, (robot.position_upper - q) / dt)
    lo, hi = np.maximum(accel_lo, other_lo), np.minimum(accel_hi, other_hi)
    empty = lo > hi
    brake = np.where(accel_lo > other_hi, accel_lo, accel_hi)  # the accel bound nearest the rest
    return np.where(empty, brake, lo), np.where(empty, brake, hi)


def nearest_feasible_velocity(J: np.ndarray, V: np.ndarray, lower: np.ndarray,
                              upper: np.ndarray, v_previous: np.ndarray,
                              v_secondary: np.ndarray | None = None) -> np.ndarray:
    """argmin |J v - V|^2 (+ 1e-6 |v - v_previous|^2, which picks the smoothest of equally near
    ones) over lower <= v <= upper: a box-constrained least-squares program. With
    ``v_secondary``, + |N (v - v_secondary)|^2, N = I - pinv(J) J the projector onto J's null
    space: a secondary task where the camera's motion leaves the joints free."""
    from pydrake.solvers import MathematicalProgram, Solve

    n = J.shape[1]
    H, g = J.T @ J + 1e-6 * np.eye(n), J.T @ V + 1e-6 * v_previous
    if v_secondary is not None:
        N = np.eye(n) - np.linalg.pinv(J) @ J
        H, g = H + N.T @ N, g + N.T @ N @ v_secondary
    prog = MathematicalProgram()
    v = prog.NewContinuousVariables(n, "v")
    prog.AddQuadraticCost(2 * H, -2 * g, v, is_convex=True)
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

    def configuration_at(self, X_WC: np.ndarray, q_seed, margin: float = 0.0,
                         tolerance: float = 1e-5) -> np.ndarray | None:
        """A configuration whose camera is at ``X_WC`` (to ``tolerance`` m and rad), at least
        ``margin`` rad inside every position limit, the nearest to ``q_seed`` that Drake's
        ``InverseKinematics`` (SNOPT, started at ``q_seed``) finds; None when it finds none."""
        from pydrake.math import RigidTransform, RotationMatrix
        from pydrake.multibody.inverse_kinematics import InverseKinematics
        from pydrake.solvers import Solve

        plant, frame = self.robot.plant, self.robot.end_effector_frame()
        X_WC = np.asarray(X_WC, float)
        q_seed = np.asarray(q_seed, float)
        ik = InverseKinematics(plant, with_joint_limits=False)
        q = ik.q()
        ik.AddPositionConstraint(frame, self.X_FC[:3, 3], plant.world_frame(),
                                 X_WC[:3, 3] - tolerance, X_WC[:3, 3] + tolerance)
        ik.AddOrientationConstraint(plant.world_frame(), RotationMatrix(X_WC[:3, :3]), frame,
                                    RigidTransform(self.X_FC).rotation(), tolerance)
        lower, upper = self.robot.position_lower + margin, self.robot.position_upper - margin
        ik.prog().AddBoundingBoxConstraint(lower, upper, q)
        ik.prog().AddQuadraticErrorCost(np.eye(len(q_seed)), q_seed, q)
        result = Solve(ik.prog(), np.clip(q_seed, lower, upper))
        if not result.is_success():
            return None
        solution = np.clip(result.GetSolution(q), lower, upper)
        t, r = pose_error(self.pose(solution), X_WC)
        return solution if t < 10 * tolerance and np.deg2rad(r) < 10 * tolerance else None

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

    def step(self, q, v_previous, twist_C, dt: float,
             options: ArmOptions | None = None) -> ArmStep:
        """The joint velocity that moves the camera with the camera-frame twist (v, w)
        (linear first, as the servo laws give it) for ``dt`` seconds, within the limits,
        shaped by ``options`` (default: the shipped loop's)."""
        from pydrake.multibody.inverse_kinematics import DoDifferentialInverseKinematics

        options = options or ArmOptions()
        q = np.asarray(q, float)
        v_previous = np.asarray(v_previous, float)
        twist_C = np.asarray(twist_C, float)
        X, J = self.pose_and_jacobian(q)
        R = X[:3, :3]
        V = np.r_[R @ twist_C[3:], R @ twist_C[:3]]
        r = self.robot
        speed_box = joint_speed_box(q, r, options.damper_distance)
        bounds = velocity_bounds(q, v_previous, dt, r, speed_box)
        centre = (r.position_lower + r.position_upper) / 2
        secondary = options.centring_gain * (centre - q) if options.centring_gain > 0 else None
        refused = False
        # (an arm of fewer than six joints can follow almost no camera twist in direction:
        # Drake's direction-keeping step would leave it still, so it is always steered)
        if options.steering or J.shape[1] < 6:
            v = nearest_feasible_velocity(J, V, *bounds, v_previous, secondary)
        else:
            params = self._parameters(dt)
            params.set_joint_velocity_limits(speed_box)
            if secondary is not None:
                params.set_nominal_joint_position(centre)
                params.set_joint_centering_gain(options.centring_gain * np.eye(len(q)))
            else:
                params.set_joint_centering_gain(np.zeros((len(q), len(q))))
            result = DoDifferentialInverseKinematics(q, v_previous, V, J, params)
            refused = result.joint_velocities is None
            if refused:
                v = nearest_feasible_velocity(J, V, *bounds, v_previous, secondary)
            else:  # (the solver's tolerance can leave it a fraction of a percent outside)
                v = np.clip(np.asarray(result.joint_velocities, float).ravel(), *bounds)
        q_next = np.clip(q + v * dt, r.position_lower, r.position_upper)
        size = float(np.linalg.norm(V))
        delivered = 1.0 if size < 1e-12 else float(np.linalg.norm(J @ v) / size)
        margin = limit_margin(q_next, r)
        sigma_min = float(np.linalg.svd(J, compute_uv=False)[-1])
        return ArmStep(v=v, q_next=q_next, delivered=delivered, sigma_min=sigma_min,
                       at_limit=bool(margin < LIMIT_MARGIN), refused=refused,
                       limit_margin=margin)


def limit_margin(q, robot: Robot) -> float:
    """The distance (rad) of ``q``'s nearest joint to its position limit."""
    q = np.asarray(q, float)
    return float(min(np.min(q - robot.position_lower), np.min(robot.position_upper - q)))


def camera_kinematics(robot_name: str, X_FC: np.ndarray) -> CameraOnArm:
    """A :class:`CameraOnArm` for the named robot (its plant is built once per process)."""
    return _camera_on_arm(robot_name, tuple(np.asarray(X_FC, float).ravel()))


@cache
def _camera_on_arm(robot_name: str, X_FC: tuple) -> CameraOnArm:
    return CameraOnArm(get_robot(robot_name), np.reshape(X_FC, (4, 4)))
