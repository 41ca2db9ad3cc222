"""value-ik's lookahead against the whole-sequence oracle, on whole tasks:
``python benchmarks/value_ik_lookahead.py [--robots ..] [--sizes ..] [--layouts N]
[--lookaheads 0 1 2] [--out-dir results/value_ik]``.

The benchmark's layouts (``benchmark_layout``: seed box, seed 0) in the DeLaN order; per robot,
size and layout the joint arc length of value-ik at each lookahead (0 = the greedy nearest
solution of every target) and of the oracle (SNOPT over one configuration per target from the
RoboTSP path). Writes ``value_ik_lookahead_runs.{csv,md}`` (every plan) and
``value_ik_lookahead.{csv,md}`` (mean and max ratio to the oracle per robot, size, lookahead).
"""

import argparse
import time
from pathlib import Path

import numpy as np

from drake_base.progress import progress_bar
from drake_base.robots import get_robot
from drake_base.tables import write_table
from drake_pickplace.execution.ik_based import oracle
from drake_pickplace.execution.legs import ExecutorSettings, path_arc_length
from drake_pickplace.execution.planning import layout_order, ordered_targets
from drake_pickplace.execution.value_ik import value_ik
from drake_pickplace.reports.benchmark import benchmark_layout


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=["panda", "ur5e"])
    parser.add_argument("--sizes", nargs="+", type=int, default=[4, 6, 10, 20, 50])
    parser.add_argument("--layouts", type=int, default=10)
    parser.add_argument("--lookaheads", nargs="+", type=int, default=[0, 1, 2])
    parser.add_argument("--out-dir", default="out/value_ik_lookahead")
    args = parser.parse_args()
    robots = [get_robot(name) for name in args.robots]  # unknown names fail here, first
    settings = ExecutorSettings()
    runs = []
    jobs = [(r, s, i) for r in robots for s in args.sizes for i in range(args.layouts)]
    for robot, size, index in progress_bar(jobs, desc="layouts"):
        layout = benchmark_layout(robot, "seed", size, index, seed=0)
        targets = ordered_targets(layout, layout_order(robot, layout, "delan"))
        best = path_arc_length(oracle(robot, layout.start_q, targets, settings))
        row = [robot.name, size, index, f"{best:.4f}"]
        for h in args.lookaheads:
            start = time.perf_counter()
            legs = value_ik(robot, layout.start_q, targets, settings, lookahead=h)
            row += [f"{path_arc_length(legs):.4f}", legs.stats["lookahead_legs"],
                    f"{time.perf_counter() - start:.2f}"]
        runs.append(row)
    out = Path(args.out_dir)
    header = ["robot", "objects", "layout", "oracle_rad"]
    for h in args.lookaheads:
        header += [f"lookahead_{h}_rad", f"lookahead_{h}_moved_legs", f"lookahead_{h}_s"]
    write_table(out / "value_ik_lookahead_runs", header, runs)
    summary = []
    for robot in robots:
        for size in args.sizes:
            sel = [r for r in runs if r[0] == robot.name and r[1] == size]
            row = [robot.name, size, len(sel)]
            for j, _ in enumerate(args.lookaheads):
                ratio = [float(r[4 + 3 * j]) / float(r[3]) for r in sel]
                row += [f"{np.mean(ratio):.3f}", f"{np.max(ratio):.3f}"]
            summary.append(row)
    header = ["robot", "objects", "layouts"]
    for h in args.lookaheads:
        header += [f"lookahead {h} / oracle mean", "max"]
    write_table(out / "value_ik_lookahead", header, summary)
    print((out / "value_ik_lookahead.md").read_text())


if __name__ == "__main__":
    main()
