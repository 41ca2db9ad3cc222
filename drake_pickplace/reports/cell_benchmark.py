"""The work-cell benchmark (``drake-pickplace benchmark --cells ...``): per cell, seeded random
layouts at several sizes (:mod:`~drake_pickplace.cell_layouts`), every executor on each, every
plan audited (:mod:`~drake_pickplace.execution.cell_planning`).

Layout ``k`` of size ``m`` is drawn from the generator seeded with ``(seed, m, k)``, so every
executor sees the same layouts; a size the cell cannot hold is recorded as ``no layout``. A
failed plan (a collision, a target not reached) counts as failed, never dropped.

Resumable as the other benchmarks: each finished layout's rows are stored in
``OUT_DIR/cell_benchmark.parts/`` beside the run's settings; a rerun with the same settings runs
only the missing layouts, one with other settings is refused; the folder is removed once the
tables are written. OMPL (the oracle's AORRTC, the OMPL rows) draws from one process-wide
generator, so every layout runs in a fresh process: its plans do not depend on the layouts run
before it in the same worker. Tables: ``cells_runs`` (every plan), ``cells_summary`` (per cell and
executor: arrived, collisions, joint arc length and its ratios to the collision-aware ``oracle``
and to the planning baseline ``ompl-rrtconnect``, each on the layouts both arrived on, Toppra
execution time, planning time per leg, the share of the transit legs the executor's own step
made (the rest planned by the joint planner instead), minimum clearance, step time),
``cells_sizes`` (per size and executor); the figure ``cells_arrival.png``.
"""

from __future__ import annotations

import shutil
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

from drake_base.atomic_io import save_json
from drake_base.chunked_output import claim_parts
from drake_base.parallel import check_engine, run_resumable
from drake_base.tables import finite_mean, to_markdown, write_table

#: The folder of the finished layouts of an unfinished run, inside the output folder.
PARTS = "cell_benchmark.parts"
#: The arc-length references of the summary: the collision-aware oracle (the shortest
#: collision-free transits it finds) and OMPL's RRT-Connect with its simplification.
ORACLE_REFERENCE = "oracle"
REFERENCE = "ompl-rrtconnect"
REFERENCES = (ORACLE_REFERENCE, REFERENCE)


#: A row that uses the cell's own learned value is its executor's name with one of these.
CELL_VALUE_ROWS = {"/cell-order": "order", "/cell-order-metric": "order-metric"}


def cell_benchmark_rows() -> list[str]:
    """Every row the cell benchmark can run (see :func:`row_executor`)."""
    from drake_pickplace.execution.executors import CELL_EXECUTORS, METRIC_EXECUTORS

    return [*CELL_EXECUTORS, *(e + "/cell-order" for e in CELL_EXECUTORS),
            *(e + "/cell-order-metric" for e in METRIC_EXECUTORS)]


def row_executor(row: str) -> tuple[str, str]:
    """(the executor, where the cell's own value is used) of a benchmark row: ``EXECUTOR`` (the
    robot's obstacle-free networks), ``EXECUTOR/cell-order`` (the cell's DeLaN orders the
    objects) or ``EXECUTOR/cell-order-metric`` (it also gives metric IK its metric)."""
    from drake_pickplace.execution.executors import CELL_EXECUTORS, METRIC_EXECUTORS

    executor, slash, use = row.partition("/")
    cell_value = CELL_VALUE_ROWS.get(slash + use, "none" if not slash else None)
    if executor not in CELL_EXECUTORS or cell_value is None:
        raise ValueError(f"--executors: unknown {row!r} (choose from {', '.join(CELL_EXECUTORS)}"
                         f", each optionally with {' or '.join(CELL_VALUE_ROWS)})")
    if cell_value == "order-metric" and executor not in METRIC_EXECUTORS:
        raise ValueError(f"--executors: {row!r}: only metric IK ({', '.join(METRIC_EXECUTORS)}) "
                         "follows a metric")
    return executor, cell_value


@dataclass
class CellBenchmarkConfig:
    """What a cell benchmark runs (from ``benchmark``'s flags with ``--cells``)."""

    cells: list[str]
    layouts: int = 10
    sizes: tuple[int, ...] = (4, 6, 10, 20)
    executors: tuple[str, ...] = ("metric-ik", "value-ik", "jac-ik", "rrt-connect",
                                  *REFERENCES)
    seed: int = 0
    workers: int | None = None
    engine: str = "local"
    scheduler: str | None = None

    def settings(self) -> dict:
        return {k: v for k, v in asdict(self).items()
                if k not in ("workers", "engine", "scheduler")}


def layout_job(cell_name: str, size: int, index: int, seed: int, executors) -> list[dict]:
    """The rows of one layout: every executor's plan of it."""
    from drake_pickplace.cache import CACHE
    from drake_pickplace.cell_layouts import CellLayouts
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner

    base = load_cell(cell_name)
    layouts = CACHE.get("cell_layouts", str(base.path), lambda: CellLayouts(base))
    common = {"cell": base.name, "robot": base.robot, "objects": size, "layout": index}
    try:
        cell = layouts.layout(size, [seed, size, index])
    except ValueError as e:
        return [{**common, "executor": executor, "status": "no layout", "reason": str(e)}
                for executor in executors]
    rows = []
    for executor in executors:
        name, cell_value = row_executor(executor)
        planner = CellPlanner(cell, name, cell_value=cell_value)
        plan = planner.plan()
        meta, failure = plan.meta, plan.meta.get("failure") or {}
        legs = [s for s in meta.get("segments", []) if s["kind"] == "transit"]
        transits = len(legs)
        own = sum(not s["planned"] for s in legs) if planner.steps else np.nan
        rows.append({**common, "executor": executor, "status": plan.status,
                     "reason": failure.get("reason", ""),
                     "arc_length": plan.arc_length if plan.status == "arrived" else np.nan,
                     "duration": meta.get("duration_s", np.nan) or np.nan,
                     "execute_time_s": meta.get("execute_time_s", np.nan),
                     "plan_time_per_leg_s": meta.get("execute_time_s", np.nan) / max(transits, 1),
                     "planned_transits": meta.get("planned_transits", np.nan),
                     "legs": transits if plan.status == "arrived" else np.nan,
                     "legs_own_step": own if plan.status == "arrived" else np.nan,
                     "min_clearance_m": meta.get("min_clearance_m", np.nan),
                     "step_ms_p99": (meta.get("step_ms") or {}).get("p99", np.nan)})
    return rows


def job_order(cells: list[str], sizes, layouts: int) -> list[tuple[str, int, int]]:
    """The benchmark's (cell, size, layout) jobs in the order they run: layout by layout
    across every cell and size, so that an interrupted run has finished a like share of each
    (the tables read cell by cell)."""
    return [(cell, size, k) for k in range(layouts) for size in sizes for cell in cells]


def run_cell_benchmark(config: CellBenchmarkConfig, out_dir) -> list[dict]:
    """Runs the layouts of ``config`` not yet finished in ``out_dir`` and writes the tables and
    the figure; the rows."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.learning.checkpoints import require_cell_network

    check_engine(config.engine)
    uses = {row: row_executor(row)[1] for row in config.executors}
    cells = [load_cell(c) for c in config.cells]  # bad names fail before any work
    for cell in cells:  # and cells without their own networks
        if any(use != "none" for use in uses.values()):
            require_cell_network(cell.value_cell, "delan")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    parts = claim_parts(out / PARTS, config.settings())
    by_name = {cell.name: cell for cell in cells}

    def part(name: str, size: int, k: int) -> Path:
        return parts / f"{name}_{size}_{k:04d}.json"

    jobs = {part(name, size, k): (layout_job, (str(by_name[name].path), size, k, config.seed,
                                               tuple(config.executors)))
            for name, size, k in job_order(list(by_name), config.sizes, config.layouts)}
    run_resumable(jobs, save_json, config.workers, config.engine, config.scheduler,
                  "cell benchmark layouts", fresh_processes=True)
    import json

    rows = [row for name in by_name for size in config.sizes for k in range(config.layouts)
            for row in json.loads(part(name, size, k).read_text())]
    write_outputs(rows, config, out)
    shutil.rmtree(parts)
    return rows


def _summary_row(rows: list[dict], references: list[dict]) -> list:
    drawn = [r for r in rows if r["status"] != "no layout"]
    arrived = [r for r in drawn if r["status"] == "arrived"]
    collisions = sum(r["reason"].startswith("collision on") for r in drawn)
    compared = []
    for reference in references:
        ratios = [r["arc_length"] / reference[key] for r in arrived
                  if (key := (r["cell"], r["objects"], r["layout"])) in reference]
        compared += [finite_mean(ratios), len(ratios)]
    return [len(drawn), len(arrived),
            f"{100 * len(arrived) / len(drawn):.1f}" if drawn else "n/a", collisions,
            finite_mean([r["arc_length"] for r in arrived]), *compared,
            finite_mean([r["duration"] for r in arrived]),
            finite_mean([r["plan_time_per_leg_s"] for r in arrived]),
            _own_step_share(arrived),
            min((r["min_clearance_m"] for r in arrived), default=np.nan),
            max((r["step_ms_p99"] for r in arrived if np.isfinite(r["step_ms_p99"])),
                default=np.nan)]


def _own_step_share(arrived: list[dict]) -> str:
    """The share (%) of the arrived plans' transit legs that the executor's own step made (the
    rest the joint planner planned instead); n/a for a planner."""
    legs = [(r.get("legs", np.nan), r.get("legs_own_step", np.nan)) for r in arrived]
    legs = [(n, own) for n, own in legs if np.isfinite(n) and np.isfinite(own)]
    total = sum(n for n, _ in legs)
    return f"{100 * sum(own for _, own in legs) / total:.1f}" if total else "n/a"


SUMMARY_HEADER = ["plans", "arrived", "arrived %", "collisions", "arc length (rad)",
                  *[h for name in REFERENCES for h in (f"arc / {name}", "layouts compared")],
                  "execution (s, Toppra)", "planning per leg (s)",
                  "legs by its own step (%)", "min clearance (m)",
                  "step p99 (ms, max over plans)"]


def write_outputs(rows: list[dict], config: CellBenchmarkConfig, out: Path) -> None:
    """The runs, the summaries per cell and per size, and the arrival figure."""
    from drake_base.figures import save_rate_bars

    reference = [{(r["cell"], r["objects"], r["layout"]): r["arc_length"] for r in rows
                  if r["executor"] == name and r["status"] == "arrived"} for name in REFERENCES]
    names = list(dict.fromkeys(r["cell"] for r in rows))
    summary = [[cell, executor, *_summary_row(
        [r for r in rows if r["cell"] == cell and r["executor"] == executor], reference)]
        for cell in names for executor in config.executors]
    sizes = [[size, executor, *_summary_row(
        [r for r in rows if r["objects"] == size and r["executor"] == executor], reference)]
        for size in config.sizes for executor in config.executors]
    header = list(rows[0]) if rows else []
    write_table(out / "cells_runs", header, [[r.get(k, "") for k in header] for r in rows],
                "Every cell plan")
    title = (f"{config.layouts} layouts at {', '.join(map(str, config.sizes))} objects, "
             f"seed {config.seed}; every plan audited")
    write_table(out / "cells_summary", ["cell", "executor", *SUMMARY_HEADER], summary,
                f"Work cells, per cell: {title}")
    write_table(out / "cells_sizes", ["objects", "executor", *SUMMARY_HEADER], sizes,
                f"Work cells, per size: {title}")
    rates = np.full((len(names), len(config.executors)), np.nan)
    for i, executor in enumerate(config.executors):
        for c, cell in enumerate(names):
            drawn = [r for r in rows if r["cell"] == cell and r["executor"] == executor
                     and r["status"] != "no layout"]
            if drawn:
                rates[c, i] = 100 * np.mean([r["status"] == "arrived" for r in drawn])
    save_rate_bars(out / "cells_arrival", names, config.executors, rates, "cell",
                   "plans arrived, collision-free (%)",
                   f"Plans arrived collision-free (%): {title}")
    print(to_markdown(["cell", "executor", *SUMMARY_HEADER], summary))
