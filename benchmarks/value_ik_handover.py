"""value-ik leg length vs the oracle leg per handover distance:
``python benchmarks/value_ik_handover.py``.

From the nominal configuration to 12 reachable seed-box points per robot (seed 0): the mean and
maximum of value-ik's joint arc length over the oracle's (one-target oracle: the nearest point of
the target's IK manifold), for the exact correction starting at 0.05 rad, 0.5 rad or at once.
"""

import numpy as np

from drake_base.robots import get_robot
from drake_pickplace.execution.ik_based import oracle
from drake_pickplace.execution.legs import ExecutorSettings, path_arc_length
from drake_pickplace.execution.value_ik import value_ik
from drake_pickplace.ik.seeds import reachable
from drake_pickplace.tasks import SEED_BOX

HANDOVERS = (0.05, 0.5, np.inf)


def main() -> None:
    settings = ExecutorSettings()
    for name in ("panda", "ur5e"):
        robot = get_robot(name)
        rng = np.random.default_rng(0)
        ratios: dict[float, list[float]] = {h: [] for h in HANDOVERS}
        for _ in range(12):
            while True:
                point = SEED_BOX.sample(1, rng)
                if reachable(robot, point, rng=rng).all():
                    break
            best = path_arc_length(oracle(robot, robot.nominal_q, point, settings))
            for h in HANDOVERS:
                legs = value_ik(robot, robot.nominal_q, point, settings, handover=h)
                ratios[h].append(path_arc_length(legs) / best)
        for h, r in ratios.items():
            print(f"{name}: handover {h} rad: value-ik / oracle leg mean {np.mean(r):.3f}, "
                  f"max {np.max(r):.3f}")


if __name__ == "__main__":
    main()
