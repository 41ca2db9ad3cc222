"""Ground truth: the shortest joint-space arc length between two end-effector positions.

Two Drake programs give the same optimum when there are no obstacles and the joint limits are a
box (the optimum is a straight joint-space line between the best pair of end configurations):

* :meth:`ArcLengthSolver.solve_trajectory`, the method's trajectory optimisation (thesis eq. 4.1):
  knots q_0..q_T, cost sum ||q_{k+1} - q_k||^2, FK position constraints at both ends, joint
  position bounds and per-step velocity bounds |q_{k+1} - q_k| <= qdot_max dt;
* :meth:`ArcLengthSolver.solve_pair`, the small program min ||q_a - q_b||^2 s.t. FK(q_a) = x_i,
  FK(q_b) = x_j and the limits (2n variables), used for bulk data.

Both are non-convex; several starts are taken and the best kept. The reported arc length is
sum_k ||q_{k+1} - q_k||_2 in radians (= ||q_a - q_b|| for the straight line).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.inverse_kinematics import PositionConstraint
from pydrake.solvers import MathematicalProgram

from drake_base.paths import path_length
from drake_base.robots import Robot
from drake_pickplace.ik.joint_space import nearest_equivalent
from drake_pickplace.ik.seeds import distinct_solutions, project_to_point
from drake_pickplace.ik.solvers import POSITION_TOLERANCE, make_solver


@dataclass
class PairResult:
    q_start: np.ndarray
    q_goal: np.ndarray
    arc_length: float
    success: bool
    status: str  # the solver's result name, or UnreachableStart/Goal (saved in datasets)
    unreachable: tuple[bool, bool] = (False, False)  # (start, goal) have no IK solution

    @property
    def reachable(self) -> bool:
        return not any(self.unreachable)


class ArcLengthSolver:
    """Reusable programs for the arc length of one robot (build once, solve many times)."""

    def __init__(self, robot: Robot, solver: str = "snopt", starts: int = 4, ik_seeds: int = 128,
                 seed: int = 0):
        """``starts`` solver starts per pair, each from a pair of IK solutions of the two ends
        found from ``ik_seeds`` random configurations (plus the nominal one) per end."""
        if starts < 1:
            raise ValueError(f"starts must be at least 1, got {starts}")
        self.robot = robot
        self.starts = starts
        self.ik_seeds = max(ik_seeds, int(np.ceil(np.sqrt(starts))))
        self.solver_name = solver
        self._solver, self._options = make_solver(solver)
        self._rng = np.random.default_rng(seed)
        plant = robot.plant
        n = robot.num_positions
        self._contexts = [plant.CreateDefaultContext() for _ in range(2)]
        prog = MathematicalProgram()
        qa = prog.NewContinuousVariables(n, "qa")
        qb = prog.NewContinuousVariables(n, "qb")
        eye = np.eye(n)
        prog.AddQuadraticCost(2 * np.block([[eye, -eye], [-eye, eye]]), np.zeros(2 * n),
                              np.concatenate([qa, qb]), is_convex=True)
        self._ends = []
        for q, context in zip((qa, qb), self._contexts):
            constraint = PositionConstraint(
                plant, plant.world_frame(), np.zeros(3), np.zeros(3),
                robot.end_effector_frame(), np.zeros(3), context)
            prog.AddConstraint(constraint, q)
            prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, q)
            self._ends.append(constraint)
        self._prog, self._qa, self._qb = prog, qa, qb

    def reseed(self, seed) -> None:
        """Restarts the random IK seeds (e.g. per dataset chunk, for order-free results)."""
        self._rng = np.random.default_rng(seed)

    # --- inverse kinematics seeds -------------------------------------------------------------
    def ik_solutions(self, targets: np.ndarray, extra: list[np.ndarray | None] | None = None,
                     tolerance: float = 1e-5) -> list[np.ndarray]:
        """Distinct IK solutions for each row of ``targets`` (P, 3), from the nominal pose,
        ``ik_seeds`` random configurations and the optional ``extra[p]`` seeds, all P points in one
        batch. An empty array marks an unreachable point."""
        robot = self.robot
        targets = np.atleast_2d(np.asarray(targets, float))
        seeds, rows = [], []
        for p, _ in enumerate(targets):
            block = [robot.nominal_q[None], robot.random_configurations(self.ik_seeds, self._rng)]
            if extra is not None and extra[p] is not None:
                block.append(np.atleast_2d(extra[p]))
            block = np.concatenate(block)
            seeds.append(block)
            rows.append(np.full(len(block), p))
        rows = np.concatenate(rows)
        q, error = project_to_point(robot, np.concatenate(seeds), targets[rows])
        ok = error < tolerance
        return [distinct_solutions(q[ok & (rows == p)]) for p in range(len(targets))]

    # --- the pair program -------------------------------------------------------------------
    def _solve_from(self, x_i, x_j, qa0, qb0) -> tuple[np.ndarray, np.ndarray, bool, str]:
        for constraint, x in zip(self._ends, (x_i, x_j)):
            constraint.set_bounds(x, x)
        result = self._solver.Solve(self._prog, np.concatenate([qa0, qb0]), self._options)
        qa = result.GetSolution(self._qa)
        qb = result.GetSolution(self._qb)
        ok = result.is_success() and self._reaches(qa, x_i) and self._reaches(qb, x_j)
        return qa, qb, ok, result.get_solution_result().name

    def _reaches(self, q: np.ndarray, x: np.ndarray) -> bool:
        robot = self.robot
        inside = robot.within_limits(q)
        return bool(inside and np.linalg.norm(robot.fk(q) - x) <= POSITION_TOLERANCE)

    def seed_pairs(self, x_i, x_j, neighbour: tuple[np.ndarray, np.ndarray] | None = None):
        """The ``starts`` closest pairs of IK solutions of both ends (None if one is unreachable).

        The IK solutions come from the nominal pose, random configurations and, when given, a
        neighbouring solved pair's end configurations; each start is one pair of them, closest
        in joint space first."""
        extra = [None, None] if neighbour is None else list(neighbour)
        sa, sb = self.ik_solutions(np.stack([x_i, x_j]), extra)
        if len(sa) == 0 or len(sb) == 0:
            return None, (len(sa) == 0, len(sb) == 0)
        # Revolute joints are 2 pi periodic: move each goal solution to the equivalent closest to
        # each start solution (within the limits) before ranking the combinations.
        sb_near = nearest_equivalent(sb[None, :, :], sa[:, None, :], self.robot.position_lower,
                                     self.robot.position_upper)
        distance = np.linalg.norm(sa[:, None, :] - sb_near, axis=2)
        order = np.argsort(distance, axis=None)
        pairs = [np.unravel_index(k, distance.shape) for k in order[: self.starts]]
        return [(sa[a], sb_near[a, b]) for a, b in pairs], (False, False)

    def solve_pair(self, x_i, x_j, neighbour=None) -> PairResult:
        """min ||q_a - q_b|| with FK(q_a) = x_i, FK(q_b) = x_j, best over ``starts`` starts."""
        x_i = np.asarray(x_i, float)
        x_j = np.asarray(x_j, float)
        seeds, unreachable = self.seed_pairs(x_i, x_j, neighbour)
        if seeds is None:
            n = self.robot.num_positions
            which = "".join(name for name, bad in zip(("Start", "Goal"), unreachable) if bad)
            return PairResult(np.full(n, np.nan), np.full(n, np.nan), np.nan, False,
                              f"Unreachable{which}", tuple(bool(u) for u in unreachable))
        return self.solve_pair_from(x_i, x_j, seeds)

    def solve_pair_from(self, x_i, x_j, seeds) -> PairResult:
        """The pair program from each (q_a, q_b) in ``seeds``; the best feasible result."""
        best = None
        status = "NoStartSucceeded"
        for qa0, qb0 in seeds:
            qa, qb, ok, status_k = self._solve_from(x_i, x_j, qa0, qb0)
            if not ok:
                status = status_k
                continue
            value = float(np.linalg.norm(qa - qb))
            if best is None or value < best.arc_length:
                best = PairResult(qa, qb, value, True, status_k)
        if best is None:
            n = self.robot.num_positions
            return PairResult(np.full(n, np.nan), np.full(n, np.nan), np.nan, False, status)
        return best

    # --- the method's full trajectory optimisation (eq. 4.1) ---------------------------------
    def solve_trajectory(self, x_i, x_j, q_init: np.ndarray, dt: float | None = None
                         ) -> tuple[np.ndarray, float, bool]:
        """Eq. 4.1 from the initial knots ``q_init`` (T+1, n): returns knots, arc length, success.

        ``dt`` defaults to a step that lets every joint cross its whole range in T steps, so the
        velocity bounds do not cut the straight line off (pass a smaller one to make them bind).
        """
        robot = self.robot
        plant = robot.plant
        knots, n = q_init.shape
        T = knots - 1
        if dt is None:
            dt = float(np.max((robot.position_upper - robot.position_lower)
                              / robot.velocity_limit)) / T
        prog = MathematicalProgram()
        q = prog.NewContinuousVariables(knots, n, "q")
        for k in range(T):
            prog.AddQuadraticCost(2 * np.block([[np.eye(n), -np.eye(n)], [-np.eye(n), np.eye(n)]]),
                                  np.zeros(2 * n), np.concatenate([q[k], q[k + 1]]),
                                  is_convex=True)
            step = robot.velocity_limit * dt
            A = np.hstack([-np.eye(n), np.eye(n)])
            prog.AddLinearConstraint(A, -step, step, np.concatenate([q[k], q[k + 1]]))
        for k in range(knots):
            prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, q[k])
        contexts = [plant.CreateDefaultContext() for _ in range(2)]
        for row, x, context in zip((0, T), (x_i, x_j), contexts):
            x = np.asarray(x, float)
            prog.AddConstraint(PositionConstraint(plant, plant.world_frame(), x, x,
                                                  robot.end_effector_frame(), np.zeros(3),
                                                  context), q[row])
        prog.SetInitialGuess(q, q_init)  # (the program orders a matrix's entries column-major)
        result = self._solver.Solve(prog, None, self._options)
        q_opt = result.GetSolution(q)
        arc = path_length(q_opt)
        # Feasibility decides, not SNOPT's optimality certificate: on these 11-knot programs it
        # often stops at its iteration limit on the optimum it has already reached (to 1e-8).
        within_steps = np.all(np.abs(np.diff(q_opt, axis=0)) <= robot.velocity_limit * dt + 1e-9)
        ok = bool(np.all(np.isfinite(q_opt)) and within_steps and robot.within_limits(q_opt)
                  and self._reaches(q_opt[0], np.asarray(x_i, float))
                  and self._reaches(q_opt[-1], np.asarray(x_j, float)))
        return q_opt, arc, ok
