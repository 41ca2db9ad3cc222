"""The pick-and-place benchmark: thesis Tables 4.1 and 4.2 and Figs. 4.5/4.6, per robot and box.

Layout ``k`` of size ``m`` in box ``b`` is drawn from the generator seeded with
``(seed, m, k, box index)``, so every sequencer x executor pair sees the same layouts. Layouts and
start-goal pairs run in parallel (engine ``local`` or ``dask``, as the ``dataset`` command). A
plan that fails (a target not reached, a step budget exhausted) is counted as failed in the
tables, never dropped silently.

Resumable: each finished job (the rows of one layout: robot, box, size, layout index; or of one
start-goal pair) is stored atomically in ``OUT_DIR/benchmark.parts/ROBOT/BOX/`` beside the
settings of the run (``config.json``). An interrupted run continues with the jobs still missing
when rerun with the same settings (workers and engine may differ) and writes the same tables,
since every table is built from the stored rows; a rerun with other settings is refused, naming
the folder and the settings that differ. Once every table is written the parts folder is removed.
"""

from __future__ import annotations

import json
import shutil
import typing
from collections.abc import Callable
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_base.atomic_io import save_json
from drake_base.chunked_output import claim_parts
from drake_base.cli_options import option
from drake_base.cli_support import positive_int
from drake_base.parallel import ENGINES, check_engine, run_resumable
from drake_base.robots import known_robots
from drake_base.tables import finite_mean as _mean
from drake_base.tables import to_markdown, write_table
from drake_pickplace.execution.executors import (
    EXECUTORS,
    METRIC_EXECUTORS,
    make_executor,
)
from drake_pickplace.execution.legs import ExecutorSettings, path_arc_length
from drake_pickplace.tasks import BOXES, ROBOT_BOX

#: The executors on the learned metric whose ratios to jac-ik and the oracle are the targets.
#: The task-space boxes in a fixed order (a box's index seeds its layouts).
BOX_NAMES = tuple(BOXES)


def _sequencers():
    from drake_pickplace.execution.planning import SEQUENCERS

    return SEQUENCERS


def _executor_rows():
    from drake_pickplace.reports.cell_benchmark import cell_benchmark_rows

    return cell_benchmark_rows()


def _robots_with_networks() -> list[str]:
    from drake_pickplace.learning.checkpoints import robots_with_networks

    return robots_with_networks()


@dataclass
class BenchmarkConfig:
    """The settings of a benchmark run (the ``benchmark`` command's flags)."""

    #: How a run resumes (the command's description).
    RESUMES: typing.ClassVar[str] = (
        "Resumes: each finished job (one layout's rows: robot, box, size, layout index; or one "
        "start-goal pair's) is kept in OUT_DIR/benchmark.parts/ with the run's settings, and a "
        "rerun with the same settings (--workers, --engine and --scheduler may differ) skips the "
        "finished jobs and writes the same tables. A rerun into the same --out-dir with other "
        "settings is refused with an error naming the folder and the settings that differ: "
        "delete the folder or choose another --out-dir. The folder is removed once every table "
        "is written.")

    robots: list[str] = option(help="robots from models/robots.yaml (default: those with "
                                    "networks)", choices=known_robots,
                               default_factory=_robots_with_networks)
    pairs: int = option(1000, help="start-goal pairs for Figs. 4.5/4.6 (0: none)", type=int)
    layouts: int = option(10, help="layouts per size and box", type=positive_int)
    sizes: list[int] = option(help="numbers of objects", type=positive_int,
                              default_factory=lambda: [4, 6, 10, 20, 50])
    sequencers: list[str] = option(
        help="edge costs of the routing, or value (the cost-to-go rolled along the chain)",
        choices=_sequencers, default_factory=lambda: ["euclidean", "mlp", "delan", "exact"])
    executors: list[str] = option(help="executors to compare (with --cells default: metric-ik "
                                       "value-ik jac-ik rrt-connect oracle ompl-rrtconnect; "
                                       "the planning baselines rrt-connect, ompl-rrtconnect "
                                       "and ompl-aorrtc only there; there an executor "
                                       "with /cell-order or /cell-order-metric uses the "
                                       "cell's own learned value for the order, or the order "
                                       "and metric IK's metric)", choices=_executor_rows,
                                  metavar="EXECUTOR",
                                  default_factory=lambda: list(EXECUTORS))
    #: the work-cell benchmark instead (:mod:`~drake_pickplace.reports.cell_benchmark`)
    cells: list[str] = option(help="work cells (shipped names or YAML files): the work-cell "
                                   "benchmark instead, with --layouts, --sizes (default 4 6 10 "
                                   "20 there), --executors, --seed and the engine flags",
                              default_factory=list)
    boxes: list[str] = option(help="task-space boxes of the layouts", choices=BOX_NAMES,
                              default_factory=lambda: [b for b in BOX_NAMES if b != ROBOT_BOX])
    seed: int = option(0, help="seed of the layouts and pairs")
    exact_max_objects: int = option(10, help="the exact sequencer only up to this many objects "
                                             "(it is slow)", type=positive_int)
    #: metric-ik-sweep's lookahead
    sweep_lookahead: bool = option(
        ExecutorSettings.sweep_lookahead,
        help="metric-ik-sweep: score each leg with the method's next leg from its end")
    workers: int | None = option(None, help="worker processes (default: all cores)",
                                 type=positive_int)
    engine: str = option("local", help="local process pool or a dask.distributed cluster",
                         choices=ENGINES)
    scheduler: str | None = option(None, help="dask scheduler address (default: "
                                              "$DASK_SCHEDULER_ADDRESS or a local cluster)")

    def settings(self) -> dict:
        """The settings an interrupted run must be resumed with: all but :data:`HOW_TO_RUN`."""
        return {k: v for k, v in asdict(self).items() if k not in HOW_TO_RUN}


#: Settings that change how the jobs are run, never their rows: free to change on a resume.
HOW_TO_RUN = ("workers", "engine", "scheduler")
#: The folder of the finished jobs of an unfinished run, inside the output folder.
PARTS = "benchmark.parts"


def _costs(robot_name: str):
    from drake_pickplace.cache import CACHE
    from drake_pickplace.learning.value_functions import get_cost

    return CACHE.get("costs", ("benchmark", robot_name),
                     lambda: {"delan": get_cost(robot_name, "delan")})


def benchmark_layout(robot, box: str, size: int, index: int, seed: int):
    """Layout ``index`` of ``size`` objects in ``box``: the same for every benchmark and run."""
    from drake_pickplace.tasks import get_box, random_layout

    rng = np.random.default_rng([seed, size, index, BOX_NAMES.index(box)])
    return random_layout(robot, size, get_box(box, robot), rng)


def layout_job(robot_name: str, box: str, size: int, index: int, seed: int, sequencers,
               executors, exact_max_objects: int,
               sweep_lookahead: bool = ExecutorSettings.sweep_lookahead) -> list[dict]:
    """Every sequencer x executor on one layout: rows of arc length, duration, status."""
    from drake_base.robots import get_robot
    from drake_pickplace.execution.planning import layout_order, plan_layout

    robot = get_robot(robot_name)
    layout = benchmark_layout(robot, box, size, index, seed)
    rows = []
    for sequencer in sequencers:
        if sequencer == "exact" and size > exact_max_objects:
            continue
        order = layout_order(robot, layout, sequencer)
        for executor in executors:
            row = {"robot": robot_name, "box": box, "objects": size, "layout": index,
                   "sequencer": sequencer, "executor": executor}
            try:
                settings = ExecutorSettings(seed=index, sweep_lookahead=sweep_lookahead)
                plan = plan_layout(robot, layout, sequencer, executor, settings, order=order,
                                   metric_cost=_costs(robot_name)["delan"])
                stats = plan.meta["executor_stats"]
                row.update(arc_length=plan.arc_length, duration=plan.duration, status="ok",
                           recovery_legs=stats.get("recovery_legs", 0),
                           recovery_steps=stats.get("recovery_steps", 0))
            except Exception as e:  # noqa: BLE001 - one failed plan must not end the benchmark
                row.update(arc_length=np.nan, duration=np.nan, status=f"failed: {e}",
                           recovery_legs=np.nan, recovery_steps=np.nan)
            rows.append(row)
    return rows


def pair_job(robot_name: str, box: str, index: int, seed: int, executors) -> list[dict]:
    """Figs. 4.5/4.6: every executor from one start (IK nearest the nominal pose) to one goal."""
    from drake_base.robots import get_robot
    from drake_pickplace.ik.seeds import reachable
    from drake_pickplace.ik.solutions import IkSolutions
    from drake_pickplace.tasks import get_box

    robot = get_robot(robot_name)
    rng = np.random.default_rng([seed, 999, index, BOX_NAMES.index(box)])
    for _ in range(1000):
        points = get_box(box, robot).sample(2, rng)
        if reachable(robot, points, rng=rng).all():
            break
    else:
        raise ValueError(f"the {box} box is out of {robot_name}'s reach: no reachable start-goal "
                         "pair in 1000 draws (--boxes robot: the robot's own)")
    solutions = IkSolutions(robot, seed=index).solve(points[0])
    q0 = solutions[np.argmin(np.linalg.norm(solutions - robot.nominal_q, axis=1))]
    rows = []
    settings = ExecutorSettings(seed=index)
    for executor in executors:
        run = make_executor(robot, executor, settings, _costs(robot_name)["delan"])
        try:
            arc = path_arc_length(run(q0, points[1:]))
            status = "ok"
        except Exception as e:  # noqa: BLE001 - recorded, never dropped
            arc, status = np.nan, f"failed: {type(e).__name__}: {e}"
        rows.append({"robot": robot_name, "box": box, "pair": index, "executor": executor,
                     "arc_length": arc, "status": status})
    return rows


@dataclass
class _Group:
    """The jobs behind one entry of the results (a robot and box's pairs or layouts): one file
    of rows per job, and what is written from all the rows."""

    key: str
    jobs: dict[Path, tuple]  # file of the rows -> (function, arguments)
    write: Callable[[list[dict]], None]  # the tables and figures from all the rows
    left: int = 0

    def rows(self) -> list[dict]:
        return [row for path in self.jobs for row in json.loads(path.read_text())]


def run_benchmark(config: BenchmarkConfig, out_dir) -> dict:
    """Runs the jobs of ``config`` not yet finished in ``out_dir`` (see the module's doc) and
    writes each robot and box's tables as soon as its jobs are done; the rows by robot and box."""
    check_engine(config.engine)  # before any work
    for executor in config.executors:
        if executor not in EXECUTORS:
            raise ValueError(f"--executors {executor}: only with --cells")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = claim_parts(out / PARTS, config.settings())
    groups = []
    for robot in config.robots:
        for box in config.boxes:
            tag, folder = f"{robot}_{box}", parts / robot / box
            if config.pairs > 0:
                groups.append(_Group(f"{tag}_pairs", {
                    folder / f"pair_{k:05d}.json": (pair_job, (robot, box, k, config.seed,
                                                                config.executors))
                    for k in range(config.pairs)},
                    lambda rows, tag=tag: _pairs_outputs(rows, config.executors,
                                                         out / f"fig_4_5_pairs_{tag}", tag)))
            groups.append(_Group(tag, {
                folder / f"layout_{size}_{k:04d}.json": (
                    layout_job, (robot, box, size, k, config.seed, config.sequencers,
                                 config.executors, config.exact_max_objects,
                                 config.sweep_lookahead))
                for size in config.sizes for k in range(config.layouts)},
                lambda rows, tag=tag: _layout_outputs(rows, config, out, tag)))
    group_of = {path: group for group in groups for path in group.jobs}
    for path in group_of:
        if not path.is_file():
            group_of[path].left += 1
    for group in groups:
        if group.left == 0:
            group.write(group.rows())  # finished before an interruption: written again

    def stored(path: Path, _rows: list[dict]) -> None:
        group = group_of[path]
        group.left -= 1
        if group.left == 0:
            group.write(group.rows())

    run_resumable({path: group.jobs[path] for path, group in group_of.items()}, save_json,
                  config.workers, config.engine, config.scheduler, "benchmark jobs", stored)
    results = {group.key: group.rows() for group in groups}
    shutil.rmtree(parts)
    return results


def _pairs_outputs(rows, executors, stem: Path, tag: str) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    header = ["executor", "pairs", "failed", "mean_arc_rad", "median_arc_rad", "vs_oracle"]
    by = {e: np.array([r["arc_length"] for r in rows if r["executor"] == e]) for e in executors}
    oracle = by.get("oracle")
    table = []
    for e, arcs in by.items():
        ratio = (float(np.nanmean(arcs / oracle)) if oracle is not None else float("nan"))
        table.append([e, len(arcs), int(np.sum(~np.isfinite(arcs))), _mean(arcs),
                      float(np.nanmedian(arcs)) if np.isfinite(arcs).any() else float("nan"),
                      ratio])
    write_table(stem, header, table, f"Fig. 4.5/4.6 data, {tag}: joint arc length per executor")
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.boxplot([arcs[np.isfinite(arcs)] for arcs in by.values()])
    ax.set_xticks(range(1, len(by) + 1), list(by))
    ax.set_ylabel("joint arc length (rad)")
    ax.set_title(f"start-goal pairs, {tag} ({len(rows) // max(len(by), 1)} pairs)")
    fig.tight_layout()
    fig.savefig(stem.with_suffix(".png"), dpi=120)
    plt.close(fig)
    print(to_markdown(header, table))


def _layout_outputs(rows, config: BenchmarkConfig, out: Path, tag: str) -> None:
    sizes = config.sizes
    header = ["sequencer", "executor"] + [f"{m} objects" for m in sizes]
    table_41, table_42, ratios = [], [], []
    for sequencer in config.sequencers:
        for executor in config.executors:
            cells = []
            for m in sizes:
                sel = [r for r in rows if r["sequencer"] == sequencer and r["executor"] == executor
                       and r["objects"] == m]
                if not sel:
                    cells.append("n/a")
                    continue
                failed = sum(r["status"] != "ok" for r in sel)
                value = _mean([r["arc_length"] for r in sel])
                cells.append(f"{value:.3f}" + (f" ({failed}/{len(sel)} failed)" if failed else ""))
            table_41.append([sequencer, executor] + cells)
    seq = "delan" if "delan" in config.sequencers else config.sequencers[0]
    for executor in config.executors:
        cells = []
        for m in sizes:
            sel = [r for r in rows if r["sequencer"] == seq and r["executor"] == executor
                   and r["objects"] == m]
            cells.append(f"{_mean([r['duration'] for r in sel]):.2f}" if sel else "n/a")
        table_42.append([executor] + cells)
    methods = [e for e in METRIC_EXECUTORS if e in config.executors] or ["metric-ik"]
    for m in sizes:
        def arcs(executor, m=m):
            return {r["layout"]: r["arc_length"] for r in rows if r["sequencer"] == seq
                    and r["executor"] == executor and r["objects"] == m}
        jac, orc = arcs("jac-ik"), arcs("oracle")
        row = [m]
        for method in methods:
            mik = arcs(method)
            vs_jac = [mik[k] / jac[k] for k in mik if k in jac and np.isfinite(mik[k] / jac[k])]
            vs_orc = [mik[k] / orc[k] for k in mik if k in orc and np.isfinite(mik[k] / orc[k])]
            row += [_mean(vs_jac), len(vs_jac), _mean(vs_orc), len(vs_orc)]
        ratios.append(row)
    ratio_header = ["objects"]
    for method in methods:
        ratio_header += [f"{method}/jac-ik", "layouts", f"{method}/oracle", "layouts"]
    write_table(out / f"table_4_1_{tag}", header, table_41,
                f"Table 4.1, {tag}: mean joint arc length (rad) over {config.layouts} layouts")
    write_table(out / f"table_4_2_{tag}", ["executor"] + header[2:], table_42,
                f"Table 4.2, {tag}: mean execution time (s, Toppra), {seq} sequencer")
    write_table(out / f"ratios_{tag}", ratio_header, ratios,
                f"Targets, {tag}: metric IK below jac-ik and <= 1.2 x oracle on the same "
                f"layouts ({seq} order)")
    write_table(out / f"runs_{tag}", list(rows[0]), [list(r.values()) for r in rows],
                f"All runs, {tag}")
    print(f"\n{tag}")
    print(to_markdown(header, table_41))
    print(to_markdown(["executor"] + header[2:], table_42))
    print(to_markdown(ratio_header, ratios))
