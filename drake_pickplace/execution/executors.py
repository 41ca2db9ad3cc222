"""The executor registry: every executor by name, as ``executor(q0, targets) -> legs``.

The names are the rows of the method's tables (Tables 4.1, 4.2); reactive executors live in
:mod:`~drake_pickplace.execution.reactive`, those built on IK solutions in
:mod:`~drake_pickplace.execution.ik_based`.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from drake_base.robots import Robot
from drake_pickplace.execution import ik_based, reactive
from drake_pickplace.execution.clearance import ClearanceRows
from drake_pickplace.execution.legs import ExecutorSettings

#: Every executor, in the order of the method's tables; ``metric-ik`` is the method;
#: ``metric-ik-sweep`` (the method's metric at a few gains, the best leg kept) and
#: ``value-ik`` (the configuration-aware cost-to-go) go beyond the thesis.
EXECUTORS = ("metric-ik", "metric-ik-sweep", "value-ik", "jac-ik", "pybullet-ik", "multi-ik",
             "robotsp", "oracle")
#: The executors that follow the learned metric (the method and its sweep).
METRIC_EXECUTORS = ("metric-ik", "metric-ik-sweep")
#: The planning baselines of a work cell, every transit planned: the project's joint planner
#: (RRT-Connect and shortcutting, :mod:`~drake_pickplace.execution.joint_planner`, also the
#: collision-aware executors' fallback), OMPL's RRT-Connect and AORRTC with its simplification
#: (:mod:`~drake_pickplace.execution.ompl_planner`).
JOINT_PLANNER = "rrt-connect"
OMPL_PLANNER = "ompl-rrtconnect"
#: OMPL's AORRTC (asymptotically optimal RRT-Connect) with the same simplification.
OMPL_OPTIMAL_PLANNER = "ompl-aorrtc"
OMPL_PLANNERS = {OMPL_PLANNER: "rrtconnect", OMPL_OPTIMAL_PLANNER: "aorrtc"}
PLANNERS = (JOINT_PLANNER, *OMPL_PLANNERS)
#: The reference the executors' arc lengths are measured against: the whole-sequence program
#: in free space; in a cell, the shortest collision-free transits it finds, one at a time
#: (:mod:`~drake_pickplace.execution.cell_planning`).
ORACLE = "oracle"
#: What a cell plan can run: every executor and the planning baselines.
CELL_EXECUTORS = (*EXECUTORS, *PLANNERS)
#: The executors that keep their distance to a cell's obstacles when given its clearance.
COLLISION_AWARE = (*METRIC_EXECUTORS, "value-ik")

Executor = Callable[[np.ndarray, np.ndarray], list[np.ndarray]]


def make_executor(robot: Robot, name: str, settings: ExecutorSettings | None = None,
                  metric_cost=None, clearance: ClearanceRows | None = None) -> Executor:
    """``executor(q0, targets) -> legs`` for ``name``; ``metric_cost`` (a cost with
    ``.metric`` and optionally ``.error``) feeds metric IK, the shipped DeLaN of ``robot`` by
    default. ``clearance`` (a cell's signed distances) makes the executors of
    :data:`COLLISION_AWARE` avoid collisions, and multi-ik, robotsp and the oracle take only
    collision-free IK samples; their lines, jac-ik's and pybullet-ik's paths are audited."""
    settings = settings or ExecutorSettings()
    if name not in EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; choose one of {', '.join(EXECUTORS)}")
    if name in ("metric-ik", "metric-ik-sweep"):
        if metric_cost is None:
            from drake_pickplace.learning.value_functions import get_cost

            metric_cost = get_cost(robot.name, "delan")
        function = reactive.metric_ik if name == "metric-ik" else reactive.metric_ik_sweep
        return lambda q0, targets: function(robot, q0, targets, settings, metric_cost.metric,
                                            getattr(metric_cost, "error", None),
                                            clearance=clearance)
    if name == "value-ik":
        from drake_pickplace.execution.value_ik import value_ik
        from drake_pickplace.learning.cost_to_go import get_cost_to_go

        # value-ik's own network (its q* picks each target's IK branch and warm-starts the exact
        # correction), loaded now so that a missing one fails before any work
        cost_to_go = get_cost_to_go(robot.name)
        return lambda q0, targets: value_ik(robot, q0, targets, settings, cost_to_go,
                                            clearance=clearance)
    if name in ("multi-ik", "robotsp", "oracle"):  # (a cell's IK samples collision-free)
        function = {"multi-ik": ik_based.multi_ik, "robotsp": ik_based.robotsp,
                    "oracle": ik_based.oracle}[name]
        accept = None if clearance is None else clearance.collision_free
        return lambda q0, targets: function(robot, q0, targets, settings, accept)
    function = {"jac-ik": reactive.jac_ik, "pybullet-ik": reactive.pybullet_ik}[name]
    return lambda q0, targets: function(robot, q0, targets, settings)
