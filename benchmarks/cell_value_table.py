"""How well each work cell's own value networks predict its collision-free arc lengths
(`python benchmarks/cell_value_table.py [--cells ...] [--heldout FILES] --out-dir DIR`).

For each cell with networks (`models/value_functions/cells/`, or a `--models-dir`), each network
(the cell's DeLaN and MLP, and for comparison the robot's obstacle-free DeLaN and MLP queried at
the flange positions above the same tool-centre-point positions): MSE (rad^2), median and
90th-percentile relative error on the test rows of the network's own training data (the fixed
split of :func:`~drake_pickplace.learning.training.split_indices`, never trained on) and, with
``--heldout``, on independent cell datasets (other seeds). Writes ``DIR/cell_value.{csv,md}``.
"""

import argparse
from pathlib import Path

import numpy as np

from drake_base.robots import get_robot
from drake_base.tables import write_table
from drake_pickplace.cells import load_cell
from drake_pickplace.ground_truth.dataset import load_dataset, load_datasets
from drake_pickplace.learning.checkpoints import find_cell_network, user_models_dirs
from drake_pickplace.learning.training import solved_pairs, split_indices
from drake_pickplace.learning.value_functions import (
    NETWORKS,
    ShiftedCost,
    flange_to_tcp_shift,
    get_cell_cost,
    get_cost,
)

HEADER = ["cell", "robot", "network", "split", "pairs", "mse_rad2", "median_relative_pct",
          "p90_relative_pct"]


def _errors(cost, x_i, x_j, arc) -> list:
    pred = cost.arc_length(x_i, x_j)
    rel = np.abs(pred - arc) / np.maximum(arc, 1e-9)
    return [len(arc), float(np.mean((pred - arc) ** 2)), 100 * float(np.median(rel)),
            100 * float(np.percentile(rel, 90))]


def main() -> None:
    from drake_pickplace.cells import shipped_cells

    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--cells", nargs="+", default=None,
                        help="cells (default: the shipped cells that have their own networks)")
    parser.add_argument("--heldout", nargs="*", default=[],
                        help="independent cell datasets (.npz), each used for its cell")
    parser.add_argument("--out-dir", required=True, help="folder for the table")
    args = parser.parse_args()
    names = args.cells or [c for c in shipped_cells() if find_cell_network(c, "delan")]
    if not names:
        parser.error(f"no cell has its own networks (looked in models/value_functions/cells "
                     f"and {[str(d) for d in user_models_dirs()]})")
    heldout = {}
    for path in args.heldout:
        data, meta = load_dataset(path)
        if "cell" not in meta:
            parser.error(f"--heldout {path!r} is not a cell dataset")
        heldout.setdefault(meta["cell"], []).append((path, data))
    rows = []
    for name in names:
        cell = load_cell(name)
        robot = get_robot(cell.robot)
        costs = {f"cell {kind}": get_cell_cost(cell, kind) for kind in NETWORKS}
        # the robot's obstacle-free networks know flange positions and no hand orientation
        costs.update({f"obstacle-free {kind}": ShiftedCost(get_cost(robot.name, kind),
                                                           -flange_to_tcp_shift(robot))
                      for kind in NETWORKS})
        trained, _ = load_datasets(costs["cell delan"].meta["training"]["data"])
        x_i, x_j, arc = solved_pairs(trained)
        test = split_indices(len(arc))["test"]
        splits = [("test rows", x_i[test], x_j[test], arc[test])]
        for path, data in heldout.get(name, []):
            splits.append((f"held-out {Path(path).name}", *solved_pairs(data)))
        for network, cost in costs.items():
            for split, a, b, y in splits:
                rows.append([name, robot.name, network, split, *_errors(cost, a, b, y)])
                print(" | ".join(str(v) if not isinstance(v, float) else f"{v:.4g}"
                                 for v in rows[-1]), flush=True)
    out = Path(args.out_dir)
    out.mkdir(parents=True, exist_ok=True)
    write_table(out / "cell_value", HEADER, rows,
                "Each cell's own value networks on its collision-free arc lengths")
    print(f"wrote {out / 'cell_value.csv'} and .md")


if __name__ == "__main__":
    main()
