"""The collision-free ground truth of work cells, checked and tabled
(`python benchmarks/cell_dataset_table.py out/cell_datasets/*.npz --out-dir DIR`).

For each cell dataset written by `drake-pickplace dataset --cell`: the pairs solved, the sampled
points with no collision-free hand-down configuration, how far the collision-free arc lengths lie
above the obstacle-free ones, the pairs solved per second per core, and every stored path checked
again in a fresh collision model (:func:`~drake_pickplace.ground_truth.cell_dataset.check_paths`).
Writes ``DIR/cell_ground_truth.{csv,md}``.
"""

import argparse
from pathlib import Path

import numpy as np

from drake_base.tables import write_table
from drake_pickplace.cells import load_cell
from drake_pickplace.ground_truth.cell_dataset import check_paths
from drake_pickplace.ground_truth.dataset import load_dataset

HEADER = ["cell", "robot", "pairs", "solved", "unreachable_points", "sampled_points",
          "detour_median", "detour_mean", "detour_p90", "detour_max", "share_above_1pct",
          "pairs_per_s_per_core", "paths_checked", "paths_failing"]


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("datasets", nargs="+", help="cell datasets (.npz)")
    parser.add_argument("--out-dir", required=True, help="folder for the table")
    args = parser.parse_args()
    for path in args.datasets:
        if not Path(path).is_file():
            parser.error(f"dataset {path!r} does not exist")
    rows = []
    for path in args.datasets:
        data, meta = load_dataset(path)
        if "cell" not in meta:
            raise SystemExit(f"{path} is not a cell dataset (written without --cell)")
        failures = check_paths(load_cell(meta["cell_file"]), data)
        for line in failures:
            print(f"{meta['cell']}: {line}")
        ok = data["success"].astype(bool)
        d = meta["detour"]
        rows.append([meta["cell"], meta["robot"], len(ok), f"{ok.sum()} ({100 * ok.mean():.1f}%)",
                     meta["unreachable_points"], meta["sampled_points"],
                     *(round(d.get(k, np.nan), 3) for k in ("median", "mean", "p90", "max")),
                     round(d.get("share_above_1pct", np.nan), 3),
                     round(meta["pairs_per_s_per_core"], 3), int(ok.sum()), len(failures)])
        print(f"{meta['cell']}: {ok.sum()} of {len(ok)} solved, detour median "
              f"{d.get('median', np.nan):.3f}, {len(failures)} failing paths", flush=True)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    for written in write_table(out / "cell_ground_truth", HEADER, rows,
                               "Collision-free arc-length ground truth per cell "
                               "(detour: collision-free / obstacle-free arc length)"):
        print(f"wrote {written}")


if __name__ == "__main__":
    main()
