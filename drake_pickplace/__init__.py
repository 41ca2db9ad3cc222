"""Learned arc-length value functions for pick-and-place (the thesis's chapter 4).

Public API (stable; each name loads its module on first use)::

    from drake_pickplace import (
        get_cost,            # edge cost by kind: .arc_length, .cost_matrix, .metric
        get_cell_cost,       # a work cell's own learned cost (its collision-free arc lengths)
        load_layout, random_layout, make_layout, Layout, get_box,
        sequence_layout,     # the pick-and-place order (capacity-1 routing)
        plan_layout, Plan, EXECUTORS, ExecutorSettings, ExecutionError,
        ValueFunction, MetricIKController, build_metric_ik_diagram,   # Drake systems
        get_cost_to_go, CostToGoSolver, ValueIkController,   # V(q, x): beyond the thesis
        build_value_ik_diagram,
        write_plan_html,     # Meshcat replay of a plan
        load_cell, CellPlanner, CellLayouts,  # work cells: plans audited for collisions
        build_cell_metric_ik_diagram, write_cell_plan_html,
    )
"""

from drake_base._lazy import lazy_api

_API = {
    "get_cost": "drake_pickplace.learning.value_functions",
    "get_cell_cost": "drake_pickplace.learning.value_functions",
    "load_layout": "drake_pickplace.tasks",
    "random_layout": "drake_pickplace.tasks",
    "make_layout": "drake_pickplace.tasks",
    "Layout": "drake_pickplace.tasks",
    "get_box": "drake_pickplace.tasks",
    "sequence_layout": "drake_pickplace.sequencing.sequence",
    "plan_layout": "drake_pickplace.execution.planning",
    "Plan": "drake_pickplace.execution.planning",
    "EXECUTORS": "drake_pickplace.execution.executors",
    "ExecutorSettings": "drake_pickplace.execution.legs",
    "ExecutionError": "drake_pickplace.execution.legs",
    "ValueFunction": "drake_pickplace.execution.systems",
    "MetricIKController": "drake_pickplace.execution.systems",
    "build_metric_ik_diagram": "drake_pickplace.execution.systems",
    "build_value_ik_diagram": "drake_pickplace.execution.systems",
    "write_plan_html": "drake_pickplace.reports.replay",
    "get_cost_to_go": "drake_pickplace.learning.cost_to_go",
    "CostToGoSolver": "drake_pickplace.ik.refine",
    "ValueIkController": "drake_pickplace.execution.systems",
    "load_cell": "drake_pickplace.cells",
    "CellPlanner": "drake_pickplace.execution.cell_planning",
    "CellLayouts": "drake_pickplace.cell_layouts",
    "build_cell_metric_ik_diagram": "drake_pickplace.execution.systems",
    "write_cell_plan_html": "drake_pickplace.reports.cell_replay",
}
__all__ = sorted(_API)
__getattr__, __dir__ = lazy_api(__name__, _API)
