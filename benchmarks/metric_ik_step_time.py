"""Metric-IK step time on table-top legs: ``python benchmarks/metric_ik_step_time.py``.

Times each step (DeLaN H evaluation + the QP) along the legs of a 5-object layout per robot,
and the QP alone with H fixed.
"""

import time

import numpy as np
import torch

from drake_base.robots import get_robot
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep, run_leg
from drake_pickplace.learning.value_functions import get_cost
from drake_pickplace.tasks import TABLETOP_BOX, random_layout


def main() -> None:
    torch.set_num_threads(1)
    for name in ("panda", "ur5e"):
        robot, cost = get_robot(name), get_cost(name, "delan")
        layout = random_layout(robot, 5, TABLETOP_BOX, np.random.default_rng(0))
        step = MetricIkStep(robot, MetricIkOptions())
        q, times = robot.nominal_q, []
        for x in list(layout.picks) + list(layout.places):
            leg = run_leg(step, cost.metric, q, x)
            times += leg.step_times
            q = leg.q[-1]
        H = cost.metric(robot.fk(q), layout.picks[0])
        qp_times = []
        for _ in range(300):
            start = time.perf_counter()
            step.solve(q, np.zeros_like(q), layout.picks[0], H)
            qp_times.append(time.perf_counter() - start)
        print(f"{name}: metric-IK step (DeLaN H + QP) median {1e3 * np.median(times):.3f} ms "
              f"over {len(times)} steps, p90 {1e3 * np.percentile(times, 90):.3f} ms; "
              f"QP alone median {1e3 * np.median(qp_times):.3f} ms")


if __name__ == "__main__":
    main()
