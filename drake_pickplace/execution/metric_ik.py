"""The method's executor: DeLaN metric IK (thesis eq. 4.8), one small reusable Drake QP a step.

Each step solves, for the joint velocity qdot over one period dt,

    min 0.5 (x_next - x_f)^T H (x_next - x_f) + w ||qdot||^2
    s.t. x_next = FK(q + qdot dt), joint position, velocity and acceleration limits,

with H = H(x, x_f) from the DeLaN model evaluated at the current position (the method's
simplification that makes the cost convex). For a DeLaN on the cylindrical displacement
(``displacement="cylindrical"``, the shipped default) x_next - x_f stands for e + J qdot dt, e its
xyz equivalent of the displacement (``NetworkCost.error``): the step then lowers the network's
own v to first order, turning around the base instead of cutting across it. The FK equality is
linearised at the current q (x_next = x + J qdot dt, one SQP step, re-linearised every step), so
each step is a box-constrained QP in n variables solved by OSQP in a program built once and
updated in place.

w is relative: w = w_rel * lambda_max(dt^2 J^T H J), so the step blends the H-weighted
Gauss-Newton step (w_rel -> 0, an end-effector straight line like differential IK) with the
joint-space gradient of the learned value, -J^T H (x - x_f) (w_rel large), which is what moves the
arm along the learned metric.

Recovery. A leg stalls when it gains no 1% in distance over ``STALL_STEPS`` steps, or does not
halve it over ``CREEP_STEPS``: the metric has led into a joint limit, a singular configuration or
past the base, where the steps of the linearised program make no (or hardly any) progress.
Given the target's IK solutions (``ik_solutions``), the stalled leg then
finishes on the straight joint-space line to the solution nearest the stalled configuration
(2 pi equivalents included), or, when that is shorter, the stalled part is dropped and the whole
leg is the line from its start to the solution nearest there (legs are planned before they are
executed; the plan is retimed afterwards). The line runs as fast as the velocity limits allow,
braking within the acceleration limits, clipped to the position limits, and ends on that exact
solution, so the target is reached to the IK tolerance. Without IK solutions a stall lowers w_rel
instead (by 0.3x, leaning towards the Gauss-Newton step). A leg that never stalls is the method
unchanged.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
from pydrake.solvers import MathematicalProgram, OsqpSolver, SolverOptions

from drake_base.robots import Robot
from drake_pickplace.ground_truth.arc_length import nearest_solution

#: Steps without a 1% gain in distance after which a leg counts as stalled.
STALL_STEPS = 40
#: A leg whose distance does not halve in this many steps counts as stalled too (creeping along a
#: joint limit or near a singular configuration; legs that converge halve it within ~75).
CREEP_STEPS = 200


@dataclass
class MetricIkOptions:
    dt: float = 0.02
    w_rel: float = 3.0
    tolerance: float = 1e-3  # m
    max_steps: int = 3000
    keep_pointing_down: bool = False
    orientation_weight: float = 1.0


@dataclass
class LegResult:
    q: np.ndarray  # (L, n) waypoints, first = start
    reached: bool
    steps: int
    step_times: list[float] = field(default_factory=list)
    recovery_steps: int = 0  # steps on the joint-space line after a stall (0: the method alone)
    #: stopped early: certain to be longer than ``run_leg``'s ``give_up_above`` (not reached)
    abandoned: bool = False


class MetricIkStep:
    """One metric-IK step as a reusable Drake program (no allocation per step)."""

    def __init__(self, robot: Robot, options: MetricIkOptions | None = None):
        self.robot = robot
        self.options = options or MetricIkOptions()
        n = robot.num_positions
        prog = MathematicalProgram()
        self._qd = prog.NewContinuousVariables(n, "qdot")
        self._cost = prog.AddQuadraticCost(np.eye(n), np.zeros(n), self._qd, is_convex=True)
        self._bounds = prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), self._qd)
        self._prog = prog
        self._solver = OsqpSolver()
        self._solver_options = SolverOptions()
        sid = self._solver.solver_id()
        for name, value in (("eps_abs", 1e-7), ("eps_rel", 1e-7), ("polishing", 0),
                            ("verbose", 0), ("max_iter", 4000)):
            self._solver_options.SetOption(sid, name, value)

    def bounds(self, q: np.ndarray, qd_prev: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        r, dt = self.robot, self.options.dt
        lower = np.maximum.reduce([-r.velocity_limit, (r.position_lower - q) / dt,
                                   qd_prev - r.acceleration_limit * dt])
        upper = np.minimum.reduce([r.velocity_limit, (r.position_upper - q) / dt,
                                   qd_prev + r.acceleration_limit * dt])
        return lower, np.maximum(upper, lower)

    def solve(self, q: np.ndarray, qd_prev: np.ndarray, x_goal: np.ndarray, H: np.ndarray,
              w_rel: float | None = None, error: np.ndarray | None = None,
              kinematics: tuple | None = None) -> np.ndarray:
        """The joint velocity for this period (the program's qdot). ``error``: the xyz error H
        weighs, x - x_goal by default (the method); a metric on another displacement passes
        its xyz equivalent (e.g. the cylindrical DeLaN's, ``NetworkCost.error``).
        ``kinematics``: ``robot.kinematics.pose_and_jacobians(q)`` where the caller has it."""
        o = self.options
        w_rel = o.w_rel if w_rel is None else w_rel
        dt = o.dt
        R, x, Jv, Jw = (self.robot.kinematics.pose_and_jacobians(q) if kinematics is None
                        else kinematics)
        A = dt * Jv
        e = x - x_goal if error is None else np.asarray(error, float)
        Q = A.T @ H @ A
        g = A.T @ H @ e
        if o.keep_pointing_down:
            # Soft: the tool z axis a = R e_z should stay -z_W; da = (w x a) dt = -[a]x Jw qdot dt
            a = R[:, 2]
            skew = np.array([[0, -a[2], a[1]], [a[2], 0, -a[0]], [-a[1], a[0], 0]])
            B = -skew @ Jw * dt
            r = a - np.array([0.0, 0.0, -1.0])
            Q = Q + o.orientation_weight * B.T @ B
            g = g + o.orientation_weight * B.T @ r
        w = w_rel * max(np.linalg.eigvalsh(Q)[-1], 1e-12)
        hessian = Q + (2 * w + 1e-9) * np.eye(len(q))
        self._cost.evaluator().UpdateCoefficients(hessian, g, 0.0, is_convex=True)
        lower, upper = self.bounds(q, qd_prev)
        self._bounds.evaluator().set_bounds(lower, upper)
        result = self._solver.Solve(self._prog, None, self._solver_options)
        if not result.is_success():
            return np.zeros_like(q)
        return np.clip(result.GetSolution(self._qd), lower, upper)

    def joint_step(self, q: np.ndarray, qd_prev: np.ndarray, q_target: np.ndarray) -> np.ndarray:
        """The joint velocity along the straight line to ``q_target``: the fastest speed the
        velocity limits allow that can still brake at half the acceleration limits, clipped to
        this period's position, velocity and acceleration bounds; lands on the target."""
        r, dt = self.robot, self.options.dt
        error = np.asarray(q_target, float) - q
        distance = float(np.linalg.norm(error))
        if distance == 0.0:
            return np.zeros_like(q)
        direction = np.maximum(np.abs(error) / distance, 1e-12)
        speed = min(distance / dt, float(np.min(r.velocity_limit / direction)),
                    float(np.min(np.sqrt(r.acceleration_limit * distance / direction))))
        lower, upper = self.bounds(q, qd_prev)
        return line_velocity(error / distance, speed, lower, upper)


def line_velocity(direction: np.ndarray, speed: float, lower: np.ndarray,
                  upper: np.ndarray) -> np.ndarray:
    """s * direction with the largest s in [0, speed] inside the box [lower, upper], so the arm
    stays on its line; where no such s exists (the previous velocity points elsewhere and the
    acceleration bounds exclude the line), the box's clip of speed * direction."""
    moving = np.abs(direction) > 1e-12
    ends = np.stack([lower[moving], upper[moving]]) / direction[moving]
    low = max(0.0, float(np.max(ends.min(axis=0), initial=0.0)))
    high = min(speed, float(np.min(ends.max(axis=0), initial=speed)))
    still_ok = bool(np.all((lower[~moving] <= 0.0) & (upper[~moving] >= 0.0)))
    if still_ok and low <= high:
        return high * direction
    return np.clip(speed * direction, lower, upper)


def run_leg(step: MetricIkStep, metric, q_start: np.ndarray, x_goal: np.ndarray,
            qd_start: np.ndarray | None = None,
            ik_solutions: Callable[[np.ndarray], np.ndarray] | None = None,
            error: Callable[[np.ndarray, np.ndarray], np.ndarray] | None = None,
            give_up_above: float = np.inf) -> LegResult:
    """Steps from ``q_start`` until FK is within tolerance of ``x_goal`` or the budget ends.

    ``metric(x, x_goal) -> H`` (3x3) is evaluated at the current position every step, and
    ``error(x, x_goal)`` (optional; x - x_goal without it) the error it weighs;
    ``ik_solutions(x_goal) -> (K, n)`` (optional) enables the recovery from a stall.
    ``give_up_above``: the leg stops, unreached and ``abandoned``, as soon as its joint arc
    length is certain to exceed this (a bound for a caller that only wants a shorter leg; a leg
    that is not abandoned is the same as without it)."""
    o = step.options
    robot = step.robot
    q = np.array(q_start, float)
    qd = np.zeros_like(q) if qd_start is None else np.array(qd_start, float)
    path = [q.copy()]
    times = []
    w_rel, best, since_best, last_stall, distances = o.w_rel, np.inf, 0, 0, []
    q_target, recovery = None, 0  # the IK solution a stalled leg heads for
    travelled, from_start_distance = 0.0, None  # for give_up_above
    limit = give_up_above * (1 + 1e-9) + 1e-9  # a margin over the running sum's rounding
    for k in range(o.max_steps):
        kinematics = robot.kinematics.pose_and_jacobians(q) if q_target is None else None
        x = robot.fk(q) if kinematics is None else kinematics[1]
        distance = float(np.linalg.norm(x - x_goal))
        distances.append(distance)
        if distance <= o.tolerance:
            return LegResult(np.array(path), True, k, times, recovery)
        if distance < 0.99 * best:
            best, since_best = distance, 0
        else:
            since_best += 1
        creeping = (k - last_stall >= CREEP_STEPS
                    and distance > 0.5 * distances[k - CREEP_STEPS])
        if q_target is None and (since_best >= STALL_STEPS or creeping):
            since_best, last_stall = 0, k
            solutions = np.empty((0, len(q))) if ik_solutions is None else ik_solutions(x_goal)
            if len(solutions):
                lower, upper = robot.position_lower, robot.position_upper
                q_target = nearest_solution(solutions, q, lower, upper)
                from_start = nearest_solution(solutions, path[0], lower, upper)
                # the exact sum (the running one may differ in the last bits), as before
                travelled = float(np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)))
                if (np.linalg.norm(from_start - path[0])
                        < travelled + np.linalg.norm(q_target - q)):
                    # the line from the leg's start is shorter: the stalled part is dropped
                    q_target, q, path = from_start, path[0].copy(), path[:1]
                    travelled = 0.0
                    qd = np.zeros_like(q) if qd_start is None else np.array(qd_start, float)
            else:  # no recovery available: lean towards the Gauss-Newton step
                w_rel = max(w_rel * 0.3, 1e-3)
        start = time.perf_counter()
        if q_target is None:
            qd = step.solve(q, qd, x_goal, metric(x, x_goal), w_rel,
                            None if error is None else error(x, x_goal), kinematics)
        else:
            qd = step.joint_step(q, qd, q_target)
            recovery += 1
        times.append(time.perf_counter() - start)
        q_next = np.clip(q + qd * o.dt, robot.position_lower, robot.position_upper)
        travelled += float(np.linalg.norm(q_next - q))
        q = q_next
        path.append(q.copy())
        if travelled > limit:
            # Longer for certain unless a stall can still drop the path for the line from the
            # start to its nearest IK solution (only before the recovery has begun).
            if q_target is None and from_start_distance is None:
                solutions = (np.empty((0, len(q))) if ik_solutions is None
                             else ik_solutions(x_goal))
                from_start_distance = np.inf if not len(solutions) else float(np.linalg.norm(
                    nearest_solution(solutions, path[0], robot.position_lower,
                                     robot.position_upper) - path[0]))
            if q_target is not None or from_start_distance > limit:
                return LegResult(np.array(path), False, k + 1, times, recovery, abandoned=True)
    reached = np.linalg.norm(robot.fk(q) - x_goal) <= o.tolerance
    return LegResult(np.array(path), bool(reached), o.max_steps, times, recovery)
