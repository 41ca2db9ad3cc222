"""How repeatable a cell dataset's labels are: its first pairs solved again with other IK seeds
(`python benchmarks/cell_label_repeatability.py DATASET [--pairs 30] [--starts 4 8]
[--seeds 11 12]`).

A pair's label is the shortest path *found* from a few sampled hand-down IK branches per end;
re-solving with other branches shows how far that is from a fixed value (the label noise a
network trained on it cannot get below). Prints, per ``--starts`` and IK seed, the re-solved /
stored ratio: median, the median and 90th percentile of its distance from 1, min and max; and
the same of the second seed's re-solve over the first's (how repeatable the labels of that many
starts are).
"""

import argparse

import numpy as np

from drake_pickplace.cells import load_cell
from drake_pickplace.ground_truth.cell_dataset import CellArcLengthSolver
from drake_pickplace.ground_truth.dataset import load_dataset


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("dataset", help="a cell dataset (.npz of `dataset --cell`)")
    parser.add_argument("--pairs", type=int, default=30, help="its first pairs re-solved")
    parser.add_argument("--starts", type=int, nargs="+", default=[4], help="branches per end")
    parser.add_argument("--seeds", type=int, nargs="+", default=[11, 12], help="IK seeds")
    args = parser.parse_args()
    data, meta = load_dataset(args.dataset)
    if "cell" not in meta:
        parser.error(f"{args.dataset!r} is not a cell dataset (made without --cell)")
    cell = load_cell(meta["cell"])
    solved = np.flatnonzero(data["success"].astype(bool))[:args.pairs]
    for starts in args.starts:
        solver = CellArcLengthSolver(cell, starts=starts, ik_seeds=meta["ik_seeds"])
        resolved = []
        for seed in args.seeds:
            solver.reseed(seed, meta["seed"])
            resolved.append(np.array([solver.solve_pair(data["x_start"][k],
                                                        data["x_goal"][k]).arc_length
                                      for k in solved]))
            _print(f"{meta['cell']} ({meta['starts']} starts stored), {len(solved)} pairs, "
                   f"{starts} starts, IK seed {seed}: re-solved / stored",
                   resolved[-1] / data["arc_length"][solved])
        if len(resolved) > 1:
            _print(f"{meta['cell']}, {len(solved)} pairs, {starts} starts: IK seed "
                   f"{args.seeds[1]} / IK seed {args.seeds[0]}", resolved[1] / resolved[0])


def _print(what: str, ratio: np.ndarray) -> None:
    off = 100 * np.abs(ratio - 1)
    print(f"{what} median {np.nanmedian(ratio):.3f}, off by median {np.nanmedian(off):.2f}% / "
          f"p90 {np.nanpercentile(off, 90):.2f}%, min {np.nanmin(ratio):.3f}, max "
          f"{np.nanmax(ratio):.3f}", flush=True)


if __name__ == "__main__":
    main()
