"""Benchmark of the ground truth: throughput, success, starts versus value, eq. 4.1 agreement.

``drake-pickplace dataset-benchmark`` solves the same reachable pairs with 1, 4, 16 and 64 starts
on one core, then solves a sample with the method's full trajectory optimisation (eq. 4.1) from
the same starts and compares its arc length with the pair program's.
"""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_base.paths import linear_path
from drake_base.progress import progress_bar
from drake_base.robots import get_robot
from drake_base.tables import to_markdown, write_table
from drake_pickplace.ground_truth.arc_length import ArcLengthSolver
from drake_pickplace.tasks import robot_box

DEFAULT_STARTS = 4


def ik_seeds_for(starts: int) -> int:
    """The IK seed pool for ``starts`` starts: the default 128, more for very many starts."""
    return max(128, 4 * starts)


def reachable_pairs(robot, count: int, seed: int) -> tuple[np.ndarray, np.ndarray, int]:
    """``count`` pairs of points of the robot's box (the seed box for the shipped arms) both
    reachable; also the unreachable draws."""
    probe = ArcLengthSolver(robot, starts=1, ik_seeds=256, seed=seed)
    rng = np.random.default_rng(seed)
    box = robot_box(robot)
    points, unreachable = [], 0
    while len(points) < 2 * count:
        x = box.sample(64, rng)
        for p, solutions in zip(x, probe.ik_solutions(x)):
            if len(solutions):
                points.append(p)
            else:
                unreachable += 1
    points = np.array(points[: 2 * count])
    return points[0::2], points[1::2], unreachable


def run_dataset_benchmark(robots, pairs: int, out_dir, seed: int = 1,
                          starts_list=(1, 4, 16, 64), trajectory_pairs: int = 20) -> list[list]:
    out_dir = Path(out_dir)
    rows, agreement_rows = [], []
    for name in robots:
        robot = get_robot(name)
        x_i, x_j, unreachable = reachable_pairs(robot, pairs, seed)
        results = {}
        for starts in starts_list:
            solver = ArcLengthSolver(robot, starts=starts, ik_seeds=ik_seeds_for(starts), seed=seed)
            start = time.perf_counter()
            bar = progress_bar(zip(x_i, x_j), total=pairs, desc=f"{name} {starts} starts")
            results[starts] = [solver.solve_pair(a, b) for a, b in bar]
            results[starts + 0.5] = time.perf_counter() - start
        reference_starts = max(starts_list)
        ref = np.array([r.arc_length for r in results[reference_starts]])
        for starts in starts_list:
            value = np.array([r.arc_length for r in results[starts]])
            ok = np.array([r.success for r in results[starts]])
            both = ok & np.isfinite(ref)
            rows.append([name, starts, ik_seeds_for(starts), pairs, f"{100 * ok.mean():.2f}",
                         float(np.mean(value[both])),
                         f"{100 * (np.mean(value[both]) / np.mean(ref[both]) - 1):.3f}",
                         float(pairs / results[starts + 0.5]), unreachable])
        # The full trajectory optimisation (eq. 4.1) from the default's starts, best kept.
        solver = ArcLengthSolver(robot, starts=DEFAULT_STARTS, seed=seed)
        diffs = []
        for a, b in progress_bar(list(zip(x_i, x_j))[:trajectory_pairs], desc=f"{name} eq. 4.1"):
            seeds, _ = solver.seed_pairs(a, b)  # the same starts for both formulations
            pair = solver.solve_pair_from(a, b, seeds)
            arcs = [solver.solve_trajectory(a, b, linear_path(qa, qb, 11)) for qa, qb in seeds]
            best = min((arc for _, arc, ok in arcs if ok), default=np.inf)
            if pair.success and np.isfinite(best):
                diffs.append(best - pair.arc_length)
        diffs = np.array(diffs)
        agreement_rows.append([name, len(diffs), float(np.mean(np.abs(diffs))),
                               float(np.max(np.abs(diffs))), float(np.mean(diffs))])
    header = ["robot", "starts", "ik_seeds", "pairs", "success_%", "mean_arc_rad",
              "vs_max_starts_%", "pairs_per_s_per_core", "unreachable_draws"]
    write_table(out_dir / "starts_vs_value", header, rows,
                "Ground truth: starts versus mean arc length (one core)")
    agreement_header = ["robot", "pairs", "mean_abs_diff_rad", "max_abs_diff_rad",
                        "mean_diff_(eq4.1-pair)_rad"]
    write_table(out_dir / "trajectory_agreement", agreement_header, agreement_rows,
                "Full trajectory optimisation (eq. 4.1, 10 steps) against the pair program")
    print(to_markdown(header, rows))
    print(to_markdown(agreement_header, agreement_rows))
    return rows
