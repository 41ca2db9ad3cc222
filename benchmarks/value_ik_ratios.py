"""Whole-task ratios to the whole-sequence oracle from benchmark runs:
``python benchmarks/value_ik_ratios.py out/benchmark/runs_panda_seed.csv [...]``.

Per file, objects, sequencer and executor: plans, failed plans, and the mean and maximum over
layouts of the joint arc length divided by the oracle's on the same layout, in the same order
(``vs same-order oracle``) and in the DeLaN order (``vs delan oracle``).
"""

import csv
import sys

import numpy as np

from drake_base.tables import to_markdown


def ratios(path: str) -> list[list]:
    with open(path) as f:
        rows = [r for r in csv.DictReader(f) if not r.get("robot", "").startswith("#")]
    oracle = {(r["sequencer"], r["objects"], r["layout"]): float(r["arc_length"])
              for r in rows if r["executor"] == "oracle" and r["status"] == "ok"}
    out = []
    keys = sorted({(int(r["objects"]), r["sequencer"], r["executor"]) for r in rows})
    for objects, sequencer, executor in keys:
        sel = [r for r in rows if (int(r["objects"]), r["sequencer"], r["executor"])
               == (objects, sequencer, executor)]
        ok = [r for r in sel if r["status"] == "ok"]
        same = [float(r["arc_length"]) / oracle[(sequencer, r["objects"], r["layout"])]
                for r in ok if (sequencer, r["objects"], r["layout"]) in oracle]
        delan = [float(r["arc_length"]) / oracle[("delan", r["objects"], r["layout"])]
                 for r in ok if ("delan", r["objects"], r["layout"]) in oracle]
        out.append([objects, sequencer, executor, len(sel), len(sel) - len(ok),
                    f"{np.mean(same):.3f}" if same else "n/a",
                    f"{np.max(same):.3f}" if same else "n/a",
                    f"{np.mean(delan):.3f}" if delan else "n/a",
                    f"{np.max(delan):.3f}" if delan else "n/a"])
    return out


def main() -> None:
    header = ["objects", "sequencer", "executor", "plans", "failed", "vs same-order oracle",
              "max", "vs delan oracle", "max"]
    for path in sys.argv[1:]:
        print(f"\n{path}")
        print(to_markdown(header, ratios(path)))


if __name__ == "__main__":
    main()
