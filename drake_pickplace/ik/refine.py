"""The nearest configuration that reaches a point: min ||q' - q|| s.t. FK(q') = x and the
limits, one small Drake program re-targeted in place (value-ik's exact correction and the
cost-to-go ground truth, :mod:`~drake_pickplace.ground_truth.cost_to_go_dataset`)."""

from __future__ import annotations

import math

import numpy as np
from pydrake.multibody.inverse_kinematics import PositionConstraint
from pydrake.solvers import MathematicalProgram

from drake_base.robots import Robot
from drake_pickplace.ik.joint_space import periodic_equivalents, rank_candidates
from drake_pickplace.ik.seeds import project_to_point
from drake_pickplace.ik.solutions import IkSolutions
from drake_pickplace.ik.solvers import POSITION_TOLERANCE, make_solver


class CostToGoSolver:
    """The refine program min ||q' - q||^2 s.t. FK(q') = x and the bounds, built once."""

    def __init__(self, robot: Robot, ik_starts: int = 24, refine_starts: int = 2, seed: int = 0):
        if refine_starts < 1:
            raise ValueError(f"refine_starts must be at least 1, got {refine_starts}")
        self.robot = robot
        self.refine_starts = refine_starts
        self.ik = IkSolutions(robot, starts=ik_starts, seed=seed)
        self._solver, self._options = make_solver("snopt")
        plant = robot.plant
        n = robot.num_positions
        prog = MathematicalProgram()
        self._q = prog.NewContinuousVariables(n, "q")
        self._cost = prog.AddQuadraticCost(2 * np.eye(n), np.zeros(n), self._q, is_convex=True)
        self._context = plant.CreateDefaultContext()
        self._position = PositionConstraint(plant, plant.world_frame(), np.zeros(3), np.zeros(3),
                                            robot.end_effector_frame(), np.zeros(3),
                                            self._context)
        prog.AddConstraint(self._position, self._q)
        prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, self._q)
        self._prog = prog

    def candidates(self, x: np.ndarray) -> np.ndarray:
        """IK solutions of ``x`` and their 2 pi equivalents within the limits (K, n)."""
        robot = self.robot
        solutions = self.ik.solve(np.asarray(x, float))
        if len(solutions) == 0:
            return solutions
        return periodic_equivalents(solutions, robot.position_lower, robot.position_upper)

    def refine(self, q: np.ndarray, x: np.ndarray, q_init: np.ndarray
               ) -> tuple[np.ndarray, bool]:
        """The program from ``q_init``: (q', whether it is feasible to the position tolerance)."""
        q = np.asarray(q, float)
        self._cost.evaluator().UpdateCoefficients(2 * np.eye(len(q)), -2 * q, float(q @ q),
                                                  is_convex=True)
        self._position.set_bounds(np.asarray(x, float), np.asarray(x, float))
        result = self._solver.Solve(self._prog, np.asarray(q_init, float), self._options)
        q_opt = result.GetSolution(self._q)
        robot = self.robot
        ok = bool(np.all(np.isfinite(q_opt)) and robot.within_limits(q_opt)
                  and np.linalg.norm(robot.fk(q_opt) - x) <= POSITION_TOLERANCE)
        return q_opt, ok

    def solve(self, q: np.ndarray, x: np.ndarray, candidates: np.ndarray
              ) -> tuple[float, np.ndarray, bool]:
        """V(q, x), q*(q, x) and success, from the ``refine_starts`` nearest ``candidates``."""
        robot = self.robot
        q = np.asarray(q, float)
        if len(candidates) == 0:
            return math.nan, np.full(len(q), np.nan), False
        ranked, distance = rank_candidates(candidates, q, robot.position_lower,
                                           robot.position_upper)
        best_q, best = ranked[0], float(distance[0])
        # q itself moved onto x (damped least squares) often lies in the best basin too.
        projected, _ = project_to_point(robot, q[None], x)
        for start in np.concatenate([projected, ranked[: self.refine_starts]]):
            q_opt, ok = self.refine(q, x, start)
            value = float(np.linalg.norm(q_opt - q)) if ok else math.inf
            if value < best:
                best_q, best = q_opt, value
        return best, best_q, True
