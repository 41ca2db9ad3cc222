"""OMPL's RRT-Connect and its path simplification on a cell's collision model: the planning
baseline ``ompl-rrtconnect`` of the work-cell benchmark (OMPL 2, the ``ompl`` wheel).

The joint space is a ``RealVectorStateSpace`` within the joint limits; a state is valid when the
cell's ``SceneGraphCollisionChecker`` finds it collision-free, motions are checked every
:data:`~drake_pickplace.cell_collisions.AUDIT_STEP` rad. A query ends at its first exact solution
or after :data:`MAX_CHECKS` validity checks (a budget in work, not in time), and the path is
simplified by ``PathSimplifier.simplifyMax`` (shortcuts until no more help, also untimed). OMPL
draws from one process-wide generator, seeded at first use (:data:`SEED`): a fresh process
repeats its queries exactly; within one, each query continues the sequence.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence

import numpy as np

#: The seed of OMPL's generator (set before OMPL draws its first number; OMPL refuses 0).
SEED = 1
#: Validity checks after which a query counts as failed.
MAX_CHECKS = 200_000
#: Wall-clock backstop of one query (s): the check budget ends a query long before.
BACKSTOP_S = 120.0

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


def ompl_rrt_connect(q_start: np.ndarray, goals: Sequence[np.ndarray], lower: np.ndarray,
                     upper: np.ndarray, collision_free: Callable[[np.ndarray], bool],
                     resolution: float = 0.01, max_checks: int = MAX_CHECKS
                     ) -> np.ndarray | None:
    """A collision-free path (K, n) from ``q_start`` to one of ``goals`` by OMPL's
    RRT-Connect, simplified; None where the budget ends first."""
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
    setup.setPlanner(og.RRTConnect(info))
    setup.setup()
    budget = ob.PlannerTerminationCondition(lambda: checks[0] >= max_checks)
    stop = ob.plannerOrTerminationCondition(
        ob.plannerOrTerminationCondition(
            ob.exactSolnPlannerTerminationCondition(setup.getProblemDefinition()), budget),
        ob.timedPlannerTerminationCondition(BACKSTOP_S))
    setup.solve(stop)
    if not setup.haveExactSolutionPath():
        return None
    path = setup.getSolutionPath()
    og.PathSimplifier(info).simplifyMax(path)
    return np.array([[path.getState(k)[i] for i in range(n)]
                     for k in range(path.getStateCount())])
