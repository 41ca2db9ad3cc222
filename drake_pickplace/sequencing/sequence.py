"""Sequencing a layout with a chosen edge cost (its timing benchmark, Table 4.3, is in
:mod:`~drake_pickplace.reports.sequencing_time`)."""

from __future__ import annotations

import time

from drake_pickplace.sequencing.routing import node_points, solve_sequence
from drake_pickplace.tasks import Layout


def sequence_layout(layout: Layout, cost, time_limit: float | None = None) -> dict:
    """Order of a layout under ``cost`` (an object from :func:`get_cost`), with timings and what
    ended the search (``termination``); ``time_limit`` (s) is only the OR-Tools backstop."""
    points = node_points(layout.depot, layout.picks, layout.places)
    start = time.perf_counter()
    matrix = cost.cost_matrix(points)
    cost_time = time.perf_counter() - start
    seq = solve_sequence(matrix, time_limit)
    return {"order": seq.order, "cost": seq.cost, "units": cost.units, "cost_name": cost.name,
            "solve_time_s": seq.solve_time_s, "cost_time_s": cost_time,
            "objective_scaled": seq.objective, "termination": seq.termination,
            "solutions": seq.solutions, "matrix": matrix}
