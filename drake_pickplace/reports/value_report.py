"""Reports on the learned value functions: Table 4.4, the inference benchmark, Fig. 4.2."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np
import torch

from drake_base.packages import MODELS_DIR
from drake_base.tables import to_markdown, write_table
from drake_pickplace.ground_truth.dataset import load_dataset
from drake_pickplace.ground_truth.task_space import SEED_BOX
from drake_pickplace.learning.checkpoints import load_checkpoint, shipped_checkpoint
from drake_pickplace.learning.training import errors, solved_pairs, split_indices


def shipped_dataset(robot: str) -> Path:
    return MODELS_DIR / "datasets" / f"{robot}_seed_box.npz"


def evaluate_split(robot: str, kind: str, checkpoint=None, dataset=None) -> dict[str, dict]:
    """Errors of a checkpoint on the fixed train and test rows of its dataset."""
    model, _ = load_checkpoint(checkpoint or shipped_checkpoint(robot, kind), robot, kind)
    data, _ = load_dataset(dataset or shipped_dataset(robot))
    x_i, x_j, arc = solved_pairs(data)
    split = split_indices(len(arc))
    return {name: errors(model, x_i[rows], x_j[rows], arc[rows])
            for name, rows in split.items() if name in ("train", "test")}


def table_4_4(robots, out_dir) -> list[list]:
    rows = []
    for robot in robots:
        for kind in ("mlp", "delan"):
            e = evaluate_split(robot, kind)
            rows.append([robot, kind, e["train"]["mse"], e["test"]["mse"],
                         100 * e["train"]["median_relative"], 100 * e["test"]["median_relative"],
                         e["test"]["mae"]])
    header = ["robot", "model", "train_mse_rad2", "test_mse_rad2", "train_median_rel_%",
              "test_median_rel_%", "test_mae_rad"]
    write_table(Path(out_dir) / "table_4_4", header, rows,
                "Table 4.4: value-function errors (fixed test split)")
    print(to_markdown(header, rows))
    return rows


def inference_benchmark(robot: str, objects: int = 50, repeats: int = 300) -> dict[str, float]:
    """Median time of the full (2 objects + 1)^2 DeLaN cost matrix, fp32 torch on the CPU."""
    from drake_pickplace.learning.value_functions import NetworkCost

    cost = NetworkCost.load(robot, "delan")
    points = SEED_BOX.sample(2 * objects + 1, np.random.default_rng(0))
    for _ in range(20):
        cost.cost_matrix(points)
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        cost.cost_matrix(points)
        times.append(time.perf_counter() - start)
    return {"points": len(points), "median_ms": 1e3 * float(np.median(times)),
            "p90_ms": 1e3 * float(np.percentile(times, 90)), "threads": torch.get_num_threads()}


def gradient_flow_figure(robot: str, out: str | Path, goal=(0.4, 0.0, 0.5)) -> Path:
    """Fig. 4.2: flow lines of -grad v(x, x_goal) on the z = goal_z slice, beside Euclidean."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    model, _ = load_checkpoint(shipped_checkpoint(robot, "delan"), robot, "delan")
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
