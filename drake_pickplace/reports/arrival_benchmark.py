"""Does metric IK always arrive? Random layouts, the DeLaN order, metric IK against the oracle.

Layout ``k`` is the benchmark's (:func:`~drake_pickplace.reports.benchmark.benchmark_layout`), so
the same seed gives the same layouts as ``drake-pickplace benchmark``. Per layout: whether metric
IK (``executor``: the method, or ``metric-ik-sweep``) reached every target, how many of its legs
and steps used the stall recovery, and its joint arc length against the whole-sequence oracle's
and Jacobian IK's on the same order.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_base.cli_options import option
from drake_base.cli_support import positive_int
from drake_base.parallel import run_parallel
from drake_base.robots import known_robots
from drake_base.tables import finite_mean, to_markdown, write_table
from drake_pickplace.execution.executors import METRIC_EXECUTORS
from drake_pickplace.tasks import BOXES

#: The references run on every layout beside the measured executor.
REFERENCE_EXECUTORS = ("oracle", "jac-ik")


def _robots_with_networks() -> list[str]:
    from drake_pickplace.learning.checkpoints import robots_with_networks

    return robots_with_networks()


@dataclass
class ArrivalConfig:
    """The settings of an arrival benchmark (the ``arrival-benchmark`` command's flags)."""

    robots: list[str] = option(help="robots from models/robots.yaml (default: those with "
                                    "networks)", choices=known_robots,
                               default_factory=_robots_with_networks)
    layouts: int = option(100, help="random layouts per robot", type=positive_int)
    objects: int = option(10, help="objects per layout", type=positive_int)
    box: str = option("seed", help="task-space box of the layouts", choices=lambda: list(BOXES))
    seed: int = option(0, help="seed of the layouts, as in `benchmark`")
    workers: int | None = option(None, help="worker processes (default: all cores)",
                                 type=positive_int)
    executor: str = option("metric-ik", help="the executor measured (the method, or "
                                             "metric-ik-sweep)", choices=METRIC_EXECUTORS)


def arrival_job(robot_name: str, box: str, objects: int, index: int, seed: int,
                executor: str = "metric-ik") -> dict:
    """One layout: ``executor``'s arrival, recovery counts and arc length, and the
    references'."""
    from drake_base.robots import get_robot
    from drake_pickplace.execution.legs import ExecutorSettings
    from drake_pickplace.execution.planning import plan_layout
    from drake_pickplace.learning.value_functions import get_cost
    from drake_pickplace.reports.benchmark import benchmark_layout
    from drake_pickplace.sequencing.sequence import sequence_layout

    robot = get_robot(robot_name)
    delan = get_cost(robot_name, "delan")
    layout = benchmark_layout(robot, box, objects, index, seed)
    order = sequence_layout(layout, delan)["order"]
    row = {"robot": robot_name, "box": box, "objects": objects, "layout": index}
    for name in (executor, *REFERENCE_EXECUTORS):
        try:
            plan = plan_layout(robot, layout, "delan", name, ExecutorSettings(seed=index),
                               order=order, metric_cost=delan)
            arc, status, stats = plan.arc_length, "ok", plan.meta["executor_stats"]
        except Exception as e:  # noqa: BLE001 - a failure is the result, recorded
            arc, status, stats = np.nan, f"failed: {e}", {}
        row[f"{name}_arc_rad"] = arc
        row[f"{name}_status"] = status
        if name == executor:
            row["legs"] = 2 * objects + 1
            row["recovery_legs"] = stats.get("recovery_legs", np.nan)
            row["recovery_steps"] = stats.get("recovery_steps", np.nan)
            row["steps"] = stats.get("steps", np.nan)
    row["vs_oracle"] = row[f"{executor}_arc_rad"] / row["oracle_arc_rad"]
    row["vs_jac_ik"] = row[f"{executor}_arc_rad"] / row["jac-ik_arc_rad"]
    return row


def _max(values) -> float:
    kept = [v for v in values if np.isfinite(v)]
    return float(max(kept)) if kept else float("nan")


def run_arrival_benchmark(config: ArrivalConfig, out_dir) -> list[list]:
    """Writes ``arrival_<robot>_<box>`` (every layout) and ``arrival_summary`` (per robot) as
    CSV + Markdown; returns the summary rows (their ``failed`` column is the measured
    executor's)."""
    if config.layouts < 1 or config.objects < 1:
        raise ValueError("layouts and objects must be at least 1")
    if config.executor not in METRIC_EXECUTORS:
        raise ValueError(f"executor: must be one of {METRIC_EXECUTORS}, got "
                         f"{config.executor!r}")
    measured = config.executor
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    summary = []
    for robot in config.robots:
        jobs = [(arrival_job, (robot, config.box, config.objects, k, config.seed, measured))
                for k in range(config.layouts)]
        rows = run_parallel(jobs, config.workers, f"{robot} arrival")
        tag = f"{robot}_{config.box}"
        write_table(out / f"arrival_{tag}", list(rows[0]), [list(r.values()) for r in rows],
                    f"{measured} arrival, {tag}, {config.objects} objects, DeLaN order")
        ok = [r for r in rows if r[f"{measured}_status"] == "ok"]
        ratios = [r["vs_oracle"] for r in rows]
        summary.append([robot, config.box, config.objects, len(rows), len(rows) - len(ok),
                        sum(r["legs"] for r in rows), sum(r["recovery_legs"] for r in ok),
                        sum(r["recovery_steps"] for r in ok), sum(r["steps"] for r in ok),
                        finite_mean(ratios), _max(ratios),
                        finite_mean([r["vs_jac_ik"] for r in rows]),
                        _max([r["vs_jac_ik"] for r in rows]),
                        sum(r["oracle_status"] != "ok" for r in rows),
                        sum(r["jac-ik_status"] != "ok" for r in rows)])
    header = ["robot", "box", "objects", "layouts", "failed", "legs", "recovery_legs",
              "recovery_steps", "steps", "mean_vs_oracle", "max_vs_oracle", "mean_vs_jac_ik",
              "max_vs_jac_ik", "oracle_failed", "jac_ik_failed"]
    write_table(out / "arrival_summary", header, summary,
                f"{measured} arrival over {config.layouts} random {config.objects}-object "
                f"layouts per robot (seed {config.seed}); arc-length ratios on the same order")
    print(to_markdown(header, summary))
    return summary
