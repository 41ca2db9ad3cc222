"""Several inverse-kinematics solutions per target: Drake ``InverseKinematics``, multi-start.

Starts come from the batched projection seeds of :mod:`drake_pickplace.ik.seeds`
(random
configurations moved onto the target); each is polished by one ``InverseKinematics`` program
(position constraint, joint limits), built once and re-targeted in place.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.inverse_kinematics import InverseKinematics
from pydrake.solvers import SnoptSolver

from drake_base.robots import Robot
from drake_pickplace.cache import CACHE
from drake_pickplace.ik.seeds import distinct_solutions, project_to_point

#: The executors' ``max_start_factor``: a target with no solution from ``starts`` starts gets
#: rounds of ``starts`` more until this many times ``starts`` have been tried (near the base
#: axis few random starts project onto it: 4-8% of them for Panda points 2-6 cm from the axis).
MAX_START_FACTOR = 16


class IkSolutions:
    def __init__(self, robot: Robot, starts: int = 24, seed: int = 0,
                 max_start_factor: int = 1):
        if starts < 1 or max_start_factor < 1:
            raise ValueError(f"starts and max_start_factor must be at least 1, got {starts} "
                             f"and {max_start_factor}")
        self.robot = robot
        self.starts = starts
        self.max_start_factor = max_start_factor
        self._rng = np.random.default_rng(seed)
        plant = robot.plant
        self._ik = InverseKinematics(plant, with_joint_limits=True)
        self._position = self._ik.AddPositionConstraint(
            robot.end_effector_frame(), np.zeros(3), plant.world_frame(), np.zeros(3),
            np.zeros(3))
        self._solver = SnoptSolver()

    def reseed(self, seed: int) -> None:
        """Restarts the random starts from ``seed`` (results independent of call order)."""
        self._rng = np.random.default_rng(seed)

    def solve(self, x: np.ndarray, tolerance: float = 1e-6) -> np.ndarray:
        """Distinct solutions (K, n) for target ``x``; empty if none was found from
        ``max_start_factor * starts`` starts (the first ``starts``, then rounds of as many more
        while none is found)."""
        robot = self.robot
        x = np.asarray(x, float)
        first = np.concatenate([robot.nominal_q[None],
                                robot.random_configurations(self.starts - 1, self._rng)])
        out = self._solve_from(first, x, tolerance)
        for _ in range(self.max_start_factor - 1):
            if len(out):
                break
            out = self._solve_from(robot.random_configurations(self.starts, self._rng), x,
                                   tolerance)
        return out

    def _solve_from(self, seeds: np.ndarray, x: np.ndarray, tolerance: float) -> np.ndarray:
        robot = self.robot
        seeds, error = project_to_point(robot, seeds, x)
        seeds = distinct_solutions(seeds[error < 1e-3], 1e-3)
        self._position.evaluator().set_bounds(x, x)
        out = []
        for q0 in seeds:
            result = self._solver.Solve(self._ik.prog(), q0, None)
            q = result.GetSolution(self._ik.q())
            if result.is_success() and np.linalg.norm(robot.fk(q) - x) <= tolerance:
                out.append(q)
        return distinct_solutions(np.array(out).reshape(-1, robot.num_positions))


def ik_solutions_for(robot: Robot, x, settings) -> np.ndarray:
    """IK solutions of one target, memoised (``ik_solutions`` in
    :data:`~drake_pickplace.cache.CACHE`): the random starts are seeded from the target and the
    settings' seed (an :class:`~drake_pickplace.execution.legs.ExecutorSettings`), so the result
    is the same whatever the call order (executors and sequencers that visit the same targets
    share the work); where the first ``ik_starts`` find none, rounds of more starts follow
    (``MAX_START_FACTOR``) before the target counts as unreachable."""
    x = np.asarray(x, float)
    key = (robot.name, settings.ik_starts, settings.seed, tuple(np.round(x, 12)))

    def solve() -> np.ndarray:
        digest = int(abs(hash(key[3])) % (2**31))
        solver = CACHE.get(  # one program per robot, re-targeted per point
            "ik_programs", (robot.name, settings.ik_starts),
            lambda: IkSolutions(robot, starts=settings.ik_starts,
                                max_start_factor=MAX_START_FACTOR))
        solver.reseed(settings.seed * 7919 + digest)
        return solver.solve(x)

    return CACHE.get("ik_solutions", key, solve)
