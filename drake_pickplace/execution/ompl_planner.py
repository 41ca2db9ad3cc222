"""OMPL's planners and its path simplification on a cell's collision model: the planning
baselines of the work-cell benchmark (OMPL 2, the ``ompl`` wheel), ``ompl-rrtconnect``
(RRT-Connect, ended at its first solution) and ``ompl-aorrtc`` (AORRTC, the asymptotically optimal
RRT-Connect of Wilson et al. 2025, minimising path length until its check budget
:data:`ANYTIME_CHECKS`, or the iterations it allows (:data:`EVALUATIONS_PER_CHECK`), is spent).

The joint space is a ``RealVectorStateSpace`` within the joint limits; a state is valid when the
cell's ``SceneGraphCollisionChecker`` finds it collision-free, motions are checked every
:data:`~drake_pickplace.cell_collisions.AUDIT_STEP` rad. A query ends at its first exact solution
(RRT-Connect) or after its validity-check budget (a budget in work, not in time: checks, and
iterations in proportion), and the path is
simplified by ``PathSimplifier.simplifyMax`` (shortcuts until no more help, also untimed). OMPL
draws from one process-wide generator, seeded at first use (:data:`SEED`): a fresh process
repeats its queries exactly; within one, each query continues the sequence.
"""

from __future__ import annotations

import warnings
from collections.abc import Callable, Sequence

import numpy as np

#: The seed of OMPL's generator (set before OMPL draws its first number; OMPL refuses 0).
SEED = 1
#: Validity checks after which a query counts as failed.
MAX_CHECKS = 200_000
#: Validity checks AORRTC spends improving its path (its first solution comes within them; a
#: check of the cell's checker takes 0.1-1 ms here, so a query a few seconds).
ANYTIME_CHECKS = 10_000
#: Planner iterations (evaluations of the termination condition) allowed per validity check of
#: the budget: once its informed set is small, AORRTC can loop for minutes drawing samples that
#: it rejects before any check, so the budget bounds that loop too, in work, not in time.
EVALUATIONS_PER_CHECK = 50
#: The OMPL planners by baseline name, and whether each refines its path until its budget ends.
PLANNERS = {"rrtconnect": ("RRTConnect", False), "aorrtc": ("AORRTC", True)}
#: Wall-clock backstop of one query (s), against a hang only: the check budget ends a query
#: long before (at 1 ms a check, 200 s for the largest budget).
BACKSTOP_S = 600.0

_seeded = False


def _ompl():
    global _seeded
    from ompl import base as ob
    from ompl import geometric as og
    from ompl import util as ou

    if not _seeded:
        ou.setLogLevel(ou.LOG_WARN)
        ou.RNG.setSeed(SEED)
        _seeded = True
    return ob, og


def ompl_plan(planner: str, q_start: np.ndarray, goals: Sequence[np.ndarray],
              lower: np.ndarray, upper: np.ndarray,
              collision_free: Callable[[np.ndarray], bool], resolution: float = 0.01,
              max_checks: int | None = None) -> np.ndarray | None:
    """A collision-free path (K, n) from ``q_start`` to one of ``goals`` by the OMPL planner
    ``planner`` (a key of :data:`PLANNERS`), minimising path length, simplified; None where
    its budget (:data:`MAX_CHECKS`, or :data:`ANYTIME_CHECKS` for a refining planner) ends
    without a solution."""
    if planner not in PLANNERS:
        raise ValueError(f"unknown OMPL planner {planner!r}; choose one of "
                         f"{', '.join(PLANNERS)}")
    name, anytime = PLANNERS[planner]
    if max_checks is None:
        max_checks = ANYTIME_CHECKS if anytime else MAX_CHECKS
    ob, og = _ompl()
    n = len(q_start)
    space = ob.RealVectorStateSpace(n)
    bounds = ob.RealVectorBounds(n)
    for i in range(n):
        bounds.setLow(i, float(lower[i]))
        bounds.setHigh(i, float(upper[i]))
    space.setBounds(bounds)
    setup = og.SimpleSetup(space)
    checks = [0]

    def valid(state) -> bool:
        checks[0] += 1
        return collision_free(np.array([state[i] for i in range(n)]))

    setup.setStateValidityChecker(valid)
    info = setup.getSpaceInformation()
    info.setStateValidityCheckingResolution(resolution / space.getMaximumExtent())

    def state(q):
        s = space.allocState()
        for i in range(n):
            s[i] = float(q[i])
        return s

    setup.setStartState(state(q_start))
    goal_states = ob.GoalStates(info)
    for goal in goals:
        goal_states.addState(state(goal))
    setup.setGoal(goal_states)
    setup.setOptimizationObjective(ob.PathLengthOptimizationObjective(info))
    setup.setPlanner(getattr(og, name)(info))
    setup.setup()
    q_start = np.asarray(q_start, float)
    for goal in goals:
        # the straight motion, where free, is the shortest (and AORRTC fails on it: its
        # simplified first path has zero length, OMPL 2.0)
        if info.checkMotion(state(q_start), state(goal)):
            return np.array([q_start, np.asarray(goal, float)])
    evaluations = [0]

    def exhausted() -> bool:
        return checks[0] >= max_checks or evaluations[0] >= EVALUATIONS_PER_CHECK * max_checks

    def spent() -> bool:  # (one evaluation: one planner iteration)
        evaluations[0] += 1
        return exhausted()

    budget = ob.PlannerTerminationCondition(spent)
    if not anytime:
        budget = ob.plannerOrTerminationCondition(
            ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()), budget)
    stop = ob.plannerOrTerminationCondition(budget,
                                            ob.timedPlannerTerminationCondition(BACKSTOP_S))
    setup.solve(stop)
    if not exhausted() and (anytime or not setup.haveExactSolutionPath()):
        warnings.warn(f"OMPL's {name} ran to its wall-clock backstop ({BACKSTOP_S:g} s) before "
                      f"its budget ({checks[0]} of {max_checks} checks): its result depends on "
                      "the machine's speed", RuntimeWarning, stacklevel=2)
    if not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    og.PathSimplifier(info).simplifyMax(path)
    out = np.array([[path.getState(k)[i] for i in range(n)]
                    for k in range(path.getStateCount())])
    ends = (np.allclose(out[0], q_start, atol=1e-9)
            and any(np.allclose(out[-1], goal, atol=1e-9) for goal in goals))
    return out if ends else None  # (a path that does not join the query is no path)
