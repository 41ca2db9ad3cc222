"""V(q, x) on the held-out cost-to-go samples, the network alone and as value-ik uses it:
``python benchmarks/cost_to_go_heldout.py [--samples N] [--out-dir results/value_ik]``.

Per robot, on the first N solved rows of ``models/datasets/{robot}_cost_to_go_heldout.npz``
(seed 1, drawn independently of the training set): the relative error of the network's V head,
and of ``corrected_value`` (the network's q* as the IK branch and warm start of the exact
nearest-point program, the correction value-ik runs once a leg); median, p90, share above 5%,
and the time per sample. Writes ``cost_to_go_heldout.{csv,md}``.
"""

import argparse
import time
from pathlib import Path

import numpy as np

from drake_base.packages import MODELS_DIR
from drake_base.progress import progress_bar
from drake_base.robots import get_robot
from drake_base.tables import write_table
from drake_pickplace.execution.legs import ExecutorSettings
from drake_pickplace.execution.value_ik import corrected_value
from drake_pickplace.ground_truth.cost_to_go_dataset import load_cost_to_go_dataset
from drake_pickplace.learning.cost_to_go import get_cost_to_go


def relative_errors(estimate: np.ndarray, truth: np.ndarray) -> list[str]:
    rel = np.abs(estimate - truth) / np.maximum(truth, 1e-9)
    return [f"{100 * np.median(rel):.2f}%", f"{100 * np.percentile(rel, 90):.2f}%",
            f"{100 * np.mean(rel > 0.05):.1f}%"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--robots", nargs="+", default=["panda", "ur5e"])
    parser.add_argument("--samples", type=int, default=1000)
    parser.add_argument("--out-dir", default="out/cost_to_go_heldout")
    args = parser.parse_args()
    if args.samples < 1:
        parser.error(f"--samples must be at least 1, got {args.samples}")
    settings = ExecutorSettings()
    rows = []
    for name in args.robots:
        robot, cost = get_robot(name), get_cost_to_go(name)
        data, _ = load_cost_to_go_dataset(MODELS_DIR / "datasets"
                                          / f"{name}_cost_to_go_heldout.npz")
        ok = np.flatnonzero(data["success"].astype(bool))[: args.samples]
        q, x, truth = data["q"][ok], data["x"][ok], data["value"][ok]
        start = time.perf_counter()
        network, _ = cost.predict(q, x)
        network_ms = 1e3 * (time.perf_counter() - start) / len(q)
        corrected, start = [], time.perf_counter()
        for qi, xi in progress_bar(list(zip(q, x)), desc=f"{name} corrections"):
            corrected.append(corrected_value(robot, cost, qi, xi, settings)[0])
        corrected_ms = 1e3 * (time.perf_counter() - start) / len(q)
        rows.append([name, "network V head", len(q), *relative_errors(network, truth),
                     f"{network_ms:.4f}"])
        rows.append([name, "network q* + exact correction (value-ik)", len(q),
                     *relative_errors(np.array(corrected), truth), f"{corrected_ms:.2f}"])
    header = ["robot", "estimate", "samples", "median relative error", "p90", "share > 5%",
              "ms per sample"]
    write_table(Path(args.out_dir) / "cost_to_go_heldout", header, rows)
    print((Path(args.out_dir) / "cost_to_go_heldout.md").read_text())


if __name__ == "__main__":
    main()
