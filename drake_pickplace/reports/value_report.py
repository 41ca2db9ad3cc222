"""Reports on the learned value functions: Table 4.4, the inference benchmark, Fig. 4.2."""

from __future__ import annotations

import os
import time
from pathlib import Path

import numpy as np
import torch

from drake_base.packages import MODELS_DIR
from drake_base.tables import to_markdown, write_table
from drake_pickplace.ground_truth.dataset import load_dataset, load_datasets
from drake_pickplace.learning.checkpoints import (
    find_network,
    load_checkpoint,
    require_network,
    shipped_checkpoint,
)
from drake_pickplace.learning.training import errors, solved_pairs, split_indices
from drake_pickplace.tasks import SEED_BOX

#: Shipped checkpoint variants reported in Table 4.4 (None: the default model).
VARIANTS = (None, "thesis")


def shipped_dataset(robot: str, name: str = "seed_box") -> Path:
    """``models/datasets/{robot}_{name}.npz``; ``name="seed_box_test"`` is the held-out set."""
    return MODELS_DIR / "datasets" / f"{robot}_{name}.npz"


def training_datasets(meta: dict) -> list[Path]:
    """The datasets a checkpoint was trained on, in training order: each recorded path when it
    is an existing absolute one (e.g. ``fit-robot``'s), else the shipped file of that name."""
    data = meta["training"]["data"]
    names = [data] if isinstance(data, str) else data
    return [Path(name) if Path(name).is_absolute() and Path(name).is_file()
            else MODELS_DIR / "datasets" / Path(name).name for name in names]


def evaluate_split(robot: str, kind: str, checkpoint=None, dataset=None,
                   variant: str | None = None) -> dict[str, dict]:
    """Errors of a checkpoint on the fixed train and test rows of its training data.

    ``dataset``: one or several .npz files (default: those the checkpoint was trained on)."""
    model, meta = load_checkpoint(checkpoint or shipped_checkpoint(robot, kind, variant), robot,
                                  kind)
    if dataset is None:
        paths = training_datasets(meta)
    else:
        paths = [dataset] if isinstance(dataset, str | os.PathLike) else list(dataset)
    data, _ = load_datasets(paths)
    x_i, x_j, arc = solved_pairs(data)
    split = split_indices(len(arc))
    return {name: errors(model, x_i[rows], x_j[rows], arc[rows])
            for name, rows in split.items() if name in ("train", "test")}


def evaluate_heldout(robot: str, kind: str, checkpoint=None, dataset=None,
                     variant: str | None = None) -> dict[str, float]:
    """Errors on a test set drawn with its own seed (default: the shipped ``seed_box_test``)."""
    model, _ = load_checkpoint(checkpoint or shipped_checkpoint(robot, kind, variant), robot,
                               kind)
    data, _ = load_dataset(dataset or shipped_dataset(robot, "seed_box_test"))
    return errors(model, *solved_pairs(data))


def _configuration(meta: dict) -> str:
    c = meta["metrics"]["config"]
    displacement = c.get("displacement", "xyz")
    return (f"{c.get('features', 'xyz')}{', symmetric' if c.get('symmetric') else ''}"
            f"{f', {displacement} displacement' if displacement != 'xyz' else ''}, "
            f"{c.get('loss', 'mse')} loss, lr {c['learning_rate']:g} "
            f"{c.get('lr_schedule', 'constant')}, width {c['hidden']}")


def table_4_4(robots, out_dir) -> list[list]:
    """Train / split-test errors and those on the held-out set, every shipped variant."""
    rows = []
    for robot in robots:
        for variant in VARIANTS:
            for kind in ("mlp", "delan"):
                # the default variant as every command finds it (a user's models folder first)
                path = (find_network(robot, kind) if variant is None
                        else shipped_checkpoint(robot, kind, variant))
                if path is None or not path.exists():
                    continue
                _, meta = load_checkpoint(path, robot, kind)
                e = evaluate_split(robot, kind, path)
                heldout = shipped_dataset(robot, "seed_box_test")
                h = (evaluate_heldout(robot, kind, path, heldout) if heldout.is_file() else
                     dict.fromkeys(("mse", "median_relative", "p90_relative", "mae"),
                                   float("nan")))  # fit-robot's: in ROBOT_fit_report.md
                rows.append([robot, kind, variant or "default", _configuration(meta),
                             len(split_indices_of(meta)), meta["metrics"]["epochs"],
                             e["train"]["mse"], e["test"]["mse"],
                             h["mse"], 100 * h["median_relative"], 100 * h["p90_relative"],
                             h["mae"]])
    header = ["robot", "model", "variant", "configuration", "train_pairs", "epochs",
              "train_mse_rad2",
              "split_test_mse_rad2", "heldout_mse_rad2", "heldout_median_rel_%",
              "heldout_p90_rel_%", "heldout_mae_rad"]
    write_table(Path(out_dir) / "table_4_4", header, rows,
                "Table 4.4: value-function errors (split test: the fixed 15% of the training "
                "datasets; held-out: models/datasets/ROBOT_seed_box_test.npz, its own seed)")
    print(to_markdown(header, rows))
    return rows


def split_indices_of(meta: dict) -> np.ndarray:
    """The training rows of a checkpoint's datasets (their count goes into Table 4.4)."""
    data, _ = load_datasets(training_datasets(meta))
    return split_indices(int(data["success"].astype(bool).sum()))["train"]


def inference_benchmark(robot: str, objects: int = 50, repeats: int = 300,
                        threads: int = 1) -> dict[str, float]:
    """Median time of the full (2 objects + 1)^2 DeLaN cost matrix, fp32 torch on the CPU.

    Beside it, in the same loop (alternating, so that load hits both alike), a plain
    (P^2 x hidden) @ (hidden x hidden) matmul into a preallocated output: the ratio of the two
    travels across machines. Wall-clock and this thread's CPU time, both medians in ms."""
    from drake_pickplace.learning.value_functions import NetworkCost

    cost = NetworkCost.load(robot, "delan")
    points = SEED_BOX.sample(2 * objects + 1, np.random.default_rng(0))
    hidden = cost.model.layer2.weight.shape[0]
    lhs, rhs = torch.randn(len(points) ** 2, hidden), torch.randn(hidden, hidden)
    out = torch.empty(len(points) ** 2, hidden)

    def matmul():
        with torch.inference_mode():
            torch.mm(lhs, rhs, out=out)

    previous = torch.get_num_threads()
    torch.set_num_threads(threads)
    try:
        timed = {"cost_matrix": lambda: cost.cost_matrix(points), "matmul": matmul}
        for _ in range(20):
            for f in timed.values():
                f()
        wall = {name: [] for name in timed}
        cpu = {name: [] for name in timed}
        for _ in range(repeats):
            for name, f in timed.items():
                w, c = time.perf_counter(), time.thread_time()
                f()
                cpu[name].append(time.thread_time() - c)
                wall[name].append(time.perf_counter() - w)
    finally:
        torch.set_num_threads(previous)
    result = {"points": len(points), "hidden": hidden, "threads": threads,
              "load_1min": os.getloadavg()[0]}
    for name in timed:
        result[f"{name}_ms"] = 1e3 * float(np.median(wall[name]))
        result[f"{name}_p90_ms"] = 1e3 * float(np.percentile(wall[name], 90))
        result[f"{name}_cpu_ms"] = 1e3 * float(np.median(cpu[name]))
    result["ratio"] = result["cost_matrix_ms"] / result["matmul_ms"]
    result["cpu_ratio"] = result["cost_matrix_cpu_ms"] / result["matmul_cpu_ms"]
    return result


def gradient_flow_figure(robot: str, out: str | Path, goal=(0.4, 0.0, 0.5)) -> Path:
    """Fig. 4.2: flow lines of -grad v(x, x_goal) on the z = goal_z slice, beside Euclidean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model, _ = load_checkpoint(require_network(robot, "delan"), robot, "delan")
    xs = np.linspace(SEED_BOX.lower[0], SEED_BOX.upper[0], 60)
    ys = np.linspace(SEED_BOX.lower[1], SEED_BOX.upper[1], 30)
    X, Y = np.meshgrid(xs, ys)
    p = np.stack([X.ravel(), Y.ravel(), np.full(X.size, goal[2])], axis=1)
    x = torch.tensor(p, dtype=torch.float32, requires_grad=True)
    g = torch.tensor(goal, dtype=torch.float32).expand_as(x)
    value = model.arc_length(x, g)
    (grad,) = torch.autograd.grad(value.sum(), x)
    grad = -grad.numpy()
    euclid = -(p - np.asarray(goal)) / np.maximum(np.linalg.norm(p - goal, axis=1,
                                                                 keepdims=True), 1e-9)
    fig, axes = plt.subplots(1, 2, figsize=(12, 3.6), sharey=True)
    for ax, field, title in ((axes[0], grad, f"learned DeLaN value, {robot}"),
                             (axes[1], euclid, "Euclidean distance")):
        U, V = field[:, 0].reshape(X.shape), field[:, 1].reshape(X.shape)
        ax.streamplot(X, Y, U, V, density=1.2, color=np.hypot(U, V), cmap="viridis")
        ax.plot(goal[0], goal[1], "r*", markersize=14)
        ax.plot(0, 0, "ks", markersize=8)
        ax.set_title(f"{title}: -grad toward goal (z = {goal[2]} m)")
        ax.set_xlabel("x (m)")
        ax.set_aspect("equal")
    axes[0].set_ylabel("y (m)")
    fig.tight_layout()
    out = Path(out)
    out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return out


def value_benchmark(robots, out_dir, objects: int = 50, threads: int = 1) -> None:
    """The ``value-benchmark`` command: Table 4.4, the cost-matrix inference time beside a plain
    matmul of the same size, and each robot's gradient-flow figure, into ``out_dir``."""
    out = Path(out_dir)
    table_4_4(robots, out)
    rows = []
    for robot in robots:
        r = inference_benchmark(robot, objects=objects, threads=threads)
        rows.append([robot, objects, r["points"], r["cost_matrix_ms"],
                     r["cost_matrix_p90_ms"], r["cost_matrix_cpu_ms"], r["matmul_ms"],
                     r["matmul_cpu_ms"], r["ratio"], r["cpu_ratio"], r["threads"],
                     r["load_1min"]])
        print(f"{robot}: {r['points']}x{r['points']} DeLaN cost matrix, median "
              f"{r['cost_matrix_ms']:.3f} ms (p90 {r['cost_matrix_p90_ms']:.3f} ms, CPU "
              f"{r['cost_matrix_cpu_ms']:.3f} ms); plain "
              f"{r['points'] ** 2}x{r['hidden']}x{r['hidden']} matmul {r['matmul_ms']:.3f} ms "
              f"(CPU {r['matmul_cpu_ms']:.3f} ms): ratio "
              f"{r['ratio']:.2f} ({r['cpu_ratio']:.2f} in CPU time), {r['threads']} threads, "
              f"load {r['load_1min']:.1f}")
        print(f"wrote {gradient_flow_figure(robot, out / f'gradient_flow_{robot}.png')}")
    write_table(out / "inference", ["robot", "objects", "points", "median_ms", "p90_ms",
                                    "cpu_median_ms", "matmul_median_ms", "matmul_cpu_median_ms",
                                    "ratio", "cpu_ratio", "threads", "load_1min"], rows,
                "DeLaN cost-matrix inference (CPU) beside a plain matmul of the same size")
