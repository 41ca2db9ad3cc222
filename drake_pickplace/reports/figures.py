"""The thesis's pick-and-place figures that need their own plot: Fig. 4.4 (one start-goal pair
by every executor), Fig. 4.7 (arc length per executor, sequencer fixed) and Fig. 4.8 (a t-SNE
projection of each executor's joint-space trajectory). Each writes a PNG beside the CSV of the
numbers it plots (:func:`drake_base.figures.save_figure`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_base.figures import new_figure, save_figure
from drake_base.paths import path_length
from drake_base.robots import Robot

#: One colour per executor, the same in every figure.
COLORS = {"metric-ik": "tab:green", "metric-ik-sweep": "tab:olive", "jac-ik": "tab:red",
          "pybullet-ik": "tab:orange", "multi-ik": "tab:blue", "robotsp": "tab:purple",
          "oracle": "k", "value-ik": "tab:cyan"}


def _color(executor: str) -> str:
    return COLORS.get(executor, "tab:gray")


def fig_4_4(robot: Robot, paths: dict[str, np.ndarray], stem, title: str = "") -> Path:
    """``paths``: executor -> joint path (L, n) of one leg, all from the same start to the same
    target. Left: the flange paths in Cartesian space; right: each joint against the path's
    arc-length parameter, one panel row per executor."""
    fig = new_figure(figsize=(13, 4.5))[0]
    fig.clf()
    ax3d = fig.add_subplot(1, 2, 1, projection="3d")
    rows = []
    for k, (name, q) in enumerate(paths.items()):
        x = robot.fk(q)
        ax3d.plot(*x.T, color=_color(name), label=f"{name} ({path_length(q):.2f} rad)")
        ax = fig.add_subplot(len(paths), 2, 2 * k + 2)
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        ax.plot(s, q, color=_color(name), lw=1)
        ax.set_ylabel(name, fontsize=7, rotation=0, ha="right")
        ax.tick_params(labelsize=6)
        rows.append([name, len(q), path_length(q), path_length(x)])
    first = next(iter(paths.values()))
    ax3d.scatter(*robot.fk(first[0]), color="k", marker="o", label="start")
    ax3d.scatter(*robot.fk(first[-1]), color="k", marker="*", s=80, label="target")
    ax3d.set_title(title or f"Fig. 4.4: one start-goal pair, {robot.name}")
    ax3d.legend(fontsize=7)
    fig.axes[-1].set_xlabel("joint arc length along the path (rad)", fontsize=7)
    fig.tight_layout()
    return save_figure(fig, stem, ["executor", "waypoints", "joint_arc_rad", "flange_path_m"],
                       rows, "Fig. 4.4: one start-goal pair by every executor")


def fig_4_7(runs: list[dict], stem, sequencer: str = "delan", title: str = "") -> Path:
    """``runs``: benchmark rows (robot, objects, sequencer, executor, arc_length, status). Left:
    mean and median joint arc length per executor over the completed layouts; right: the best
    and worst layout per executor and size."""
    runs = [r for r in runs if r["sequencer"] == sequencer]
    executors = list(dict.fromkeys(r["executor"] for r in runs))
    sizes = sorted({int(r["objects"]) for r in runs})
    fig, (left, right) = new_figure(1, 2, figsize=(12, 4))
    rows = []
    for i, name in enumerate(executors):
        arcs = np.array([float(r["arc_length"]) for r in runs if r["executor"] == name
                         and r["status"] == "ok"])
        failed = sum(r["executor"] == name and r["status"] != "ok" for r in runs)
        mean = float(np.mean(arcs)) if len(arcs) else np.nan
        median = float(np.median(arcs)) if len(arcs) else np.nan
        left.bar(i - 0.2, mean, 0.4, color=_color(name), alpha=0.5)
        left.bar(i + 0.2, median, 0.4, color=_color(name))
        for k, m in enumerate(sizes):
            sel = [float(r["arc_length"]) for r in runs if r["executor"] == name
                   and int(r["objects"]) == m and r["status"] == "ok"]
            if sel:
                x = k + (i - (len(executors) - 1) / 2) * 0.8 / max(len(executors), 1)
                right.plot([x, x], [min(sel), max(sel)], color=_color(name), lw=4,
                           label=name if k == 0 else None)
                rows.append([name, m, len(sel), min(sel), max(sel), mean, median, failed])
    left.set_xticks(range(len(executors)), executors, rotation=30, fontsize=8)
    left.set_ylabel("joint arc length (rad): mean (light), median")
    right.set_xticks(range(len(sizes)), [str(m) for m in sizes])
    right.set_xlabel("objects")
    right.set_ylabel("best to worst layout (rad)")
    right.legend(fontsize=7)
    fig.suptitle(title or f"Fig. 4.7: arc length per executor, {sequencer} sequencer")
    fig.tight_layout()
    return save_figure(fig, stem, ["executor", "objects", "layouts", "best_rad", "worst_rad",
                                   "mean_rad_all_sizes", "median_rad_all_sizes", "failed"],
                       rows, f"Fig. 4.7: arc length per executor ({sequencer} sequencer)")


def trajectory_spread(embedding: np.ndarray) -> float:
    """RMS distance of 2-D points to their centroid: the cluster size Fig. 4.8 reads."""
    return float(np.sqrt(np.mean(np.sum((embedding - embedding.mean(axis=0)) ** 2, axis=1))))


def fig_4_8(trajectories: dict[str, np.ndarray], stem, points_per_executor: int = 150,
            seed: int = 0, title: str = "") -> Path:
    """``trajectories``: executor -> joint path (L, n) of the same task. Every executor's
    waypoints (resampled evenly along the path) are projected together by t-SNE; a longer joint
    path spreads into a larger cluster, reported as :func:`trajectory_spread` in the CSV."""
    from sklearn.manifold import TSNE

    samples, labels = [], []
    for name, q in trajectories.items():
        s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
        grid = np.linspace(0.0, s[-1], points_per_executor)
        samples.append(np.stack([np.interp(grid, s, q[:, j]) for j in range(q.shape[1])], 1))
        labels += [name] * points_per_executor
    data = np.vstack(samples)
    perplexity = float(min(30.0, (len(data) - 1) / 3))
    embedding = TSNE(2, perplexity=perplexity, init="pca", random_state=seed).fit_transform(data)
    labels = np.array(labels)
    fig, ax = new_figure(figsize=(6.5, 5))
    rows = []
    for name, q in trajectories.items():
        points = embedding[labels == name]
        spread = trajectory_spread(points)
        ax.scatter(*points.T, s=6, color=_color(name), label=f"{name} (spread {spread:.1f})")
        rows.append([name, path_length(q), spread])
    ax.legend(fontsize=7)
    ax.set_title(title or "Fig. 4.8: t-SNE of the joint-space trajectories")
    fig.tight_layout()
    return save_figure(fig, stem, ["executor", "joint_arc_rad", "tsne_spread"], rows,
                       "Fig. 4.8: t-SNE cluster spread per executor")


def read_runs(paths) -> list[dict]:
    """Benchmark rows from ``runs_*.csv`` files (as ``drake-pickplace benchmark`` writes them)."""
    import csv

    rows = []
    for path in paths:
        with open(path, newline="") as f:
            for row in csv.DictReader(f):
                row["objects"] = int(row["objects"])
                row["arc_length"] = float(row["arc_length"] or "nan")
                rows.append(row)
    return rows


def make_figures(robot_name: str, out_dir, runs=(), objects: int = 10, seed: int = 0,
                 executors=None) -> list[Path]:
    """Fig. 4.4 (a seed-box start-goal pair by every executor), Fig. 4.8 (one ``objects``-object
    layout in the DeLaN order by every executor) and, from benchmark ``runs`` CSV files, Fig.
    4.7; executors that fail are left out of a figure and named in its title."""
    from drake_base.robots import get_robot
    from drake_pickplace.execution.executors import EXECUTORS, make_executor
    from drake_pickplace.execution.legs import ExecutorSettings
    from drake_pickplace.execution.planning import plan_layout
    from drake_pickplace.learning.value_functions import get_cost
    from drake_pickplace.reports.benchmark import benchmark_layout

    robot = get_robot(robot_name)
    executors = list(executors or EXECUTORS)
    out = Path(out_dir)
    delan = get_cost(robot_name, "delan")
    settings = ExecutorSettings(seed=seed)
    pair = benchmark_layout(robot, "seed", 1, 0, seed)
    paths, failed = {}, []
    for name in executors:
        try:
            paths[name] = make_executor(robot, name, settings, delan)(
                pair.start_q, pair.picks[:1])[0]
        except RuntimeError:
            failed.append(name)
    note = f" ({', '.join(failed)} failed)" if failed else ""
    written = [fig_4_4(robot, paths, out / f"fig_4_4_{robot_name}",
                       f"Fig. 4.4: one start-goal pair, {robot_name}{note}")]
    layout = benchmark_layout(robot, "seed", objects, 0, seed)
    trajectories, failed = {}, []
    for name in executors:
        try:
            trajectories[name] = plan_layout(robot, layout, "delan", name, settings,
                                             metric_cost=delan).q
        except RuntimeError:
            failed.append(name)
    note = f" ({', '.join(failed)} failed)" if failed else ""
    written.append(fig_4_8(trajectories, out / f"fig_4_8_{robot_name}", seed=seed,
                           title=f"Fig. 4.8: t-SNE of {objects}-object trajectories, "
                                 f"{robot_name}{note}"))
    rows = [r for r in read_runs(runs) if r["robot"] == robot_name]
    if rows:
        written.append(fig_4_7(rows, out / f"fig_4_7_{robot_name}",
                               title=f"Fig. 4.7: arc length per executor, {robot_name}"))
    return written
