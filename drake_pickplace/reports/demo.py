"""The README's main demo: a 10-object Panda task, every sequencer and executor, one replay;
then the same method in a shipped work cell (table, obstacles, the hand, the objects carried),
against the collision-aware oracle, audited, with the cell's replay.

The cell's oracle, the demo's longest plan, runs in a process of its own from the start, beside
the rest (a fresh process also keeps its OMPL paths independent of what ran before)."""

from __future__ import annotations

import time
from concurrent.futures import Future, ProcessPoolExecutor
from dataclasses import replace
from multiprocessing import get_context
from pathlib import Path

import numpy as np

from drake_base.robots import get_robot
from drake_base.tables import to_markdown, write_table
from drake_pickplace.execution.executors import EXECUTORS
from drake_pickplace.execution.legs import ExecutorSettings
from drake_pickplace.execution.planning import plan_layout
from drake_pickplace.learning.value_functions import get_cost
from drake_pickplace.reports.replay import write_plan_html
from drake_pickplace.sequencing.sequence import sequence_layout
from drake_pickplace.tasks import SEED_BOX, random_layout

#: The shipped cell of the demo's second part.
DEMO_CELL = "panda_posts"
#: The executors of the demo's cell table: the method and its collision-aware reference.
CELL_EXECUTORS = ("metric-ik", "oracle")


def run_demo(out_dir, objects: int = 10, seed: int = 0, robot_name: str = "panda",
             cell: str | None = DEMO_CELL) -> dict:
    """Writes the table (status last: ``ok`` or why the plan failed) and, when the headline row
    (DeLaN order, metric IK) succeeds, its plan and replay; then, unless ``cell`` is None, the
    cell table and the cell replay (:func:`run_cell_demo`); returns the rows and plans (and the
    cell rows under ``cell_rows``)."""
    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if cell is None:
        return _run_demo(out, objects, seed, robot_name, start)
    with ProcessPoolExecutor(1, mp_context=get_context("spawn")) as pool:
        oracle = pool.submit(plan_cell, cell, "oracle")
        result = _run_demo(out, objects, seed, robot_name, start, cell, oracle)
    return result


def _run_demo(out: Path, objects: int, seed: int, robot_name: str, start: float,
              cell: str | None = None, oracle: Future | None = None) -> dict:
    robot = get_robot(robot_name)
    layout = random_layout(robot, objects, SEED_BOX, np.random.default_rng(seed))
    layout.save(out / "layout.yaml")
    delan = get_cost(robot_name, "delan")
    header = ["sequencer", "executor", "joint_arc_rad", "execution_s", "recovery_legs", "status"]
    print(" | ".join(header), flush=True)
    rows, plans, planned = [], {}, {}
    for sequencer in ("euclidean", "delan"):
        order = sequence_layout(layout, get_cost(robot_name, sequencer))["order"]
        for executor in EXECUTORS:
            key = (tuple(order), executor)  # both sequencers may find the same order
            if key not in planned:
                try:
                    planned[key] = plan_layout(robot, layout, sequencer, executor,
                                               ExecutorSettings(), order=order, metric_cost=delan)
                except RuntimeError as e:
                    planned[key] = e
            plan = planned[key]
            if isinstance(plan, RuntimeError):
                rows.append([sequencer, executor, float("nan"), float("nan"), "",
                             f"failed: {plan}"])
            else:
                plan = replace(plan, meta={**plan.meta, "sequencer": sequencer})
                plans[(sequencer, executor)] = plan
                recovery = plan.meta["executor_stats"].get("recovery_legs", "")
                rows.append([sequencer, executor, plan.arc_length, plan.duration, recovery, "ok"])
            print(" | ".join(f"{c:.2f}" if isinstance(c, float) else str(c) for c in rows[-1]),
                  flush=True)
    write_table(out / "demo_table", header, rows,
                f"{objects}-object {robot_name} task (seed {seed}), shipped models")
    print(to_markdown(header, rows))
    best = plans.get(("delan", "metric-ik"))
    if best is not None:
        best.save(out / "plan_delan_metric_ik.npz")
        write_plan_html(robot, best, out / "replay_delan_metric_ik.html")
        print(f"replay: {out / 'replay_delan_metric_ik.html'}")
    result = {"rows": rows, "plans": plans}
    if cell is not None:
        result["cell_rows"] = run_cell_demo(out, cell, oracle)
    print(f"demo finished in {time.perf_counter() - start:.1f} s; outputs in {out}")
    return result


def plan_cell(cell_name: str, executor: str):
    """The plan of the cell ``cell_name`` (a shipped name or a cell file) by ``executor``, the
    DeLaN order, audited (a job for a process of its own)."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner

    return CellPlanner(load_cell(cell_name), executor).plan()


def run_cell_demo(out: Path, cell_name: str = DEMO_CELL,
                  oracle: Future | None = None) -> list[list]:
    """Plans ``cell_name`` with each of :data:`CELL_EXECUTORS` (the DeLaN order), every plan
    audited; writes ``cell_table`` (status last: ``arrived`` or why it failed), the metric-IK
    plan and its replay ``replay_cell_metric_ik.html``; returns the rows. ``oracle``: the
    oracle's plan, already under way elsewhere (:func:`plan_cell`); planned here when None."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner
    from drake_pickplace.reports.cell_replay import write_cell_plan_html

    cell = load_cell(cell_name)
    header = ["executor", "joint_arc_rad", "vs_oracle", "execution_s", "min_clearance_mm",
              "planned_transits", "status"]
    plans = {executor: oracle.result() if executor == "oracle" and oracle is not None
             else CellPlanner(cell, executor).plan() for executor in CELL_EXECUTORS}
    reference = plans["oracle"].arc_length if plans["oracle"].status == "arrived" else np.nan
    rows = []
    for executor, plan in plans.items():
        meta = plan.meta
        if plan.status == "arrived":
            rows.append([executor, plan.arc_length, plan.arc_length / reference,
                         plan.duration, 1e3 * meta["min_clearance_m"],
                         meta.get("planned_transits", 0), "arrived"])
        else:
            rows.append([executor, np.nan, np.nan, np.nan, np.nan, np.nan,
                         f"failed: {plan.describe_status()}"])
    write_table(out / "cell_table", header, rows,
                f"The cell {cell.name} ({len(cell.objects)} objects, {cell.robot}), the DeLaN "
                "order, every plan audited for collisions")
    print(to_markdown(header, rows))
    best = plans["metric-ik"]
    if best.status == "arrived":
        best.save(out / "plan_cell_metric_ik.npz")
        write_cell_plan_html(cell, best, out / "replay_cell_metric_ik.html")
        print(f"cell replay: {out / 'replay_cell_metric_ik.html'}")
    return rows
