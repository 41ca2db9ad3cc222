"""value-ik step time: ``python benchmarks/value_ik_step_time.py``.

Times the step (the cost-to-go network in numpy + the joint step under the limits,
``value_ik_velocity``) at every waypoint of the legs of a 10-object seed-box layout per robot,
single-threaded; the exact correction (the refine programs, once per leg) and the lookahead
(the greedy chain's correction of the next target and the two-configuration program, once per
leg) are timed apart.
"""

import time

import numpy as np

from drake_base.robots import get_robot
from drake_pickplace.execution.legs import ExecutorSettings
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep
from drake_pickplace.execution.value_ik import (
    exact_solution,
    lookahead_solution,
    run_value_leg,
    value_ik_velocity,
)
from drake_pickplace.learning.cost_to_go import get_cost_to_go
from drake_pickplace.tasks import SEED_BOX, random_layout


def main() -> None:
    settings = ExecutorSettings()
    for name in ("panda", "ur5e"):
        robot, cost = get_robot(name), get_cost_to_go(name)
        layout = random_layout(robot, 10, SEED_BOX, np.random.default_rng(0))
        step = MetricIkStep(robot, MetricIkOptions(dt=settings.dt))
        q, times, corrections, lookaheads = layout.start_q, [], [], []
        points = np.concatenate([layout.picks, layout.places])
        for k, x in enumerate(points):
            path, _ = run_value_leg(step, cost, q, x, settings)
            qd = np.zeros_like(q)
            for waypoint in path:
                start = time.perf_counter()
                qd, _ = value_ik_velocity(step, cost, waypoint, qd, x)
                times.append(time.perf_counter() - start)
            start = time.perf_counter()
            first, _ = exact_solution(robot, q, x, path[-1], settings)
            corrections.append(time.perf_counter() - start)
            if k + 1 < len(points):
                start = time.perf_counter()
                lookahead_solution(robot, cost, q, points[k:k + 2], first, settings)
                lookaheads.append(time.perf_counter() - start)
            q = path[-1]
        print(f"{name}: value-ik step (network + joint step) median {1e3 * np.median(times):.3f}"
              f" ms, p90 {1e3 * np.percentile(times, 90):.3f} ms over {len(times)} steps; exact "
              f"correction (once per leg) median {1e3 * np.median(corrections):.2f} ms; "
              f"lookahead (once per leg) median {1e3 * np.median(lookaheads):.2f} ms")


if __name__ == "__main__":
    main()
