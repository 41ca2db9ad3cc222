"""The method's Table 4.3: cost-matrix and sequencing time per layout size, and the OR-Tools
search's gap to the exact solver."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_base.robots import get_robot
from drake_base.tables import to_markdown, write_table
from drake_pickplace.learning.value_functions import get_cost
from drake_pickplace.sequencing.routing import EXACT_MAX_OBJECTS, solve_exact, solve_routing
from drake_pickplace.sequencing.sequence import sequence_layout
from drake_pickplace.tasks import get_box, random_layout


def table_4_3(robot_name: str, sizes, out_dir, cost_name: str = "delan", seed: int = 0,
              box: str = "seed", repeats: int = 3, gap_instances: int = 20) -> list[list]:
    """Cost-matrix and sequencing time per size (median of ``repeats`` layouts, the solver the
    pipeline uses) and, on ``gap_instances`` layouts of each size up to
    :data:`EXACT_MAX_OBJECTS`, the OR-Tools search's gap to the exact solver."""
    robot = get_robot(robot_name)
    cost = get_cost(robot_name, cost_name)
    rng = np.random.default_rng(seed)
    rows = []
    for size in sizes:
        cost_times, solve_times, gaps, endings = [], [], [], set()
        instances = max(repeats, gap_instances if size <= EXACT_MAX_OBJECTS else 0)
        for k in range(instances):
            layout = random_layout(robot, size, get_box(box, robot), rng)
            result = sequence_layout(layout, cost)
            if k < repeats:
                cost_times.append(result["cost_time_s"])
                solve_times.append(result["solve_time_s"])
                endings.add(result["termination"])
            if size <= EXACT_MAX_OBJECTS:
                exact = solve_exact(result["matrix"]).cost
                gaps.append(100 * (solve_routing(result["matrix"]).cost / exact - 1))
        rows.append([size, "/".join(sorted(endings)), 1e3 * float(np.median(cost_times)),
                     1e3 * float(np.median(solve_times)),
                     1e3 * float(np.median(cost_times) + np.median(solve_times)),
                     f"{max(gaps):.3f}" if gaps else "n/a", len(gaps)])
    header = ["objects", "termination", "cost_matrix_ms", "sequencing_ms", "total_ms",
              "ortools_max_gap_to_exact_%", "gap_instances"]
    write_table(Path(out_dir) / f"table_4_3_{robot_name}_{cost_name}", header, rows,
                f"Table 4.3: sequence planning time, {robot_name}, {cost_name} cost")
    print(to_markdown(header, rows))
    return rows
