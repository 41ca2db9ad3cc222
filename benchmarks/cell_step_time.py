"""Collision-aware metric-IK step time in the shipped cells (`python benchmarks/cell_step_time.py`).

Plans every shipped cell with ``metric-ik`` (the collision-aware step: the free QP, the clearance
query, and the damped QP where the free step breaks a damper) and reports the in-plan step times
(DeLaN H + the step), and, in the same process, the step without the cell (the free QP alone) on
the same configurations; median, 99th percentile and maximum, per robot.
"""

import time

import numpy as np
import torch

from drake_base.robots import get_robot
from drake_pickplace.cells import load_cell, shipped_cells
from drake_pickplace.execution.cell_planning import CellPlanner
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep
from drake_pickplace.learning.value_functions import get_cost


def _stats(ms) -> str:
    ms = np.asarray(ms)
    return (f"median {np.median(ms):.2f} ms, p99 {np.percentile(ms, 99):.2f} ms, "
            f"max {ms.max():.2f} ms over {len(ms)} steps")


def main() -> None:
    torch.set_num_threads(1)
    aware: dict[str, list[float]] = {}
    free: dict[str, list[float]] = {}
    for name in shipped_cells():
        cell = load_cell(name)
        robot, cost = get_robot(cell.robot), get_cost(cell.robot, "delan")
        planner = CellPlanner(cell, "metric-ik")
        plan = planner.plan()
        steps = plan.meta.get("step_ms", {})
        print(f"{name}: {plan.status}, {steps.get('steps', 0)} steps, "
              f"p99 {steps.get('p99', float('nan')):.2f} ms")
        aware.setdefault(robot.name, []).extend(1e3 * np.asarray(planner.step_times))
        step = MetricIkStep(robot, MetricIkOptions(keep_pointing_down=True))
        goal = robot.fk(cell.start_q)
        for q in plan.q[::10]:
            H = cost.metric(robot.fk(q), goal)
            start = time.perf_counter()
            step.solve(q, np.zeros_like(q), goal, H)
            free.setdefault(robot.name, []).append(1e3 * (time.perf_counter() - start))
    for robot in aware:
        print(f"{robot}: collision-aware step (DeLaN H + step) {_stats(aware[robot])}")
        print(f"{robot}: the free QP alone, same plans {_stats(free[robot])}")


if __name__ == "__main__":
    main()
