"""A whole pick-and-place plan: sequence, execute, retime, check, save, replay.

A plan is valid only if every target is reached within the tolerance and the retimed trajectory
respects the joint position and velocity limits; anything else raises before a file is written,
or, with ``keep_failed``, gives a plan whose status is ``failed`` (``meta["failure"]``: the leg,
its target and the reason; it holds the start configuration alone and is not saved by the
``plan`` command). ``meta["status"]`` is ``arrived`` or ``failed``; ``meta["retiming"]`` lists
the legs Toppra retimed only on coarser knots
(:func:`~drake_pickplace.execution.retiming.retime_leg_report`).
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass

import numpy as np

from drake_base.atomic_io import save_npz
from drake_base.robots import Robot
from drake_base.versions import package_versions
from drake_pickplace.execution.executors import make_executor
from drake_pickplace.execution.legs import ExecutionError, ExecutorSettings, path_arc_length
from drake_pickplace.execution.retiming import RetimingError, retime_leg_report
from drake_pickplace.learning.value_functions import COSTS, get_cost
from drake_pickplace.sequencing.sequence import sequence_layout
from drake_pickplace.tasks import Layout

#: Every sequencer: an edge cost of the routing, or ``value`` (the learned cost-to-go rolled
#: along the chain, :mod:`~drake_pickplace.sequencing.value_order`).
SEQUENCERS = (*COSTS, "value")


def layout_order(robot: Robot, layout: Layout, sequencer: str) -> list[int]:
    """The object order of ``layout`` under ``sequencer`` (one of :data:`SEQUENCERS`)."""
    if sequencer == "value":
        from drake_pickplace.sequencing.value_order import value_sequence

        return value_sequence(robot, layout)["order"]
    return sequence_layout(layout, get_cost(robot.name, sequencer))["order"]


@dataclass
class Plan:
    q: np.ndarray  # (T, n)
    t: np.ndarray  # (T,)
    targets: np.ndarray  # (M, 3): picks and places in visiting order, then the depot
    target_index: np.ndarray  # (M,) row of q where each target is reached
    order: list[int]
    arc_length: float  # joint arc length of the executed path (rad)
    meta: dict

    @property
    def duration(self) -> float:
        return float(self.t[-1])

    @property
    def status(self) -> str:
        """``arrived`` or ``failed`` (plans from before statuses: ``arrived``)."""
        return self.meta.get("status", "arrived")

    def describe_status(self) -> str:
        """One line: the status, where and why a plan failed, legs retimed on coarser knots."""
        failure = self.meta.get("failure")
        if failure:
            where = "" if failure.get("leg") is None else (
                f" at leg {failure['leg']} (target {failure['leg']}, {failure['target']})")
            return f"status: failed{where}: {failure['reason']}"
        retried = self.meta.get("retiming", {}).get("retried_legs", [])
        notes = "; ".join(f"leg {r['leg']} retimed on {r['knot_spacing']} rad knots after "
                          f"{r['failed_tries']} failed Toppra tries" for r in retried)
        clearance = self.meta.get("min_clearance_m")
        audited = ("" if clearance is None
                   else f"; collision-free, min clearance {1e3 * clearance:.1f} mm")
        return (f"status: arrived ({len(self.targets)} legs{audited}"
                + (f"; {notes})" if notes else ")"))

    def save(self, path) -> None:
        save_npz(path, q=self.q, t=self.t, targets=self.targets, target_index=self.target_index,
                 order=np.asarray(self.order, int), meta=np.array(json.dumps(self.meta)))


def ordered_targets(layout: Layout, order: list[int]) -> np.ndarray:
    points = []
    for k in order:
        points += [layout.picks[k], layout.places[k]]
    return np.array(points + [layout.depot])


def check_plan(robot: Robot, plan: Plan, tolerance: float) -> None:
    """Raises unless targets are reached and limits hold along the retimed samples."""
    reached = robot.fk(plan.q[plan.target_index])
    error = np.linalg.norm(reached - plan.targets, axis=1)
    if np.any(error > tolerance + 1e-9):
        k = int(np.argmax(error))
        raise ExecutionError(k, f"missed by {1e3 * error[k]:.2f} mm")
    if not robot.within_limits(plan.q):
        raise RuntimeError("plan leaves the joint position limits")
    dt = np.diff(plan.t)
    moving = dt > 1e-9
    speed = np.abs(np.diff(plan.q, axis=0)[moving]) / dt[moving, None]
    if np.any(speed > robot.velocity_limit * (1 + 1e-3)):
        raise RuntimeError(f"plan exceeds joint velocity limits (max ratio "
                           f"{np.max(speed / robot.velocity_limit):.3f})")


def target_name(order: list[int], leg: int) -> str:
    """What leg ``leg`` of a plan visiting ``order`` goes to: ``object K pick``, ... ``depot``."""
    if leg >= 2 * len(order) or leg < 0:
        return "depot"
    return f"object {order[leg // 2]} {('pick', 'place')[leg % 2]}"


def plan_layout(robot: Robot, layout: Layout, sequencer: str, executor: str,
                settings: ExecutorSettings | None = None, order: list[int] | None = None,
                metric_cost=None, keep_failed: bool = False) -> Plan:
    """Sequences, executes, retimes and checks ``layout``; a failure raises (an
    :class:`ExecutionError` names the target), or with ``keep_failed`` gives a plan whose status
    is ``failed`` (see the module docstring)."""
    settings = settings or ExecutorSettings()
    run = make_executor(robot, executor, settings, metric_cost)  # loads its networks first
    start = time.perf_counter()
    if order is None:
        order = layout_order(robot, layout, sequencer)
    sequence_time = time.perf_counter() - start
    targets = ordered_targets(layout, order)
    meta = {"robot": robot.name, "sequencer": sequencer, "executor": executor,
            "settings": asdict(settings), "sequence_time_s": sequence_time}
    leg_k = None
    try:
        start = time.perf_counter()
        legs = run(layout.start_q, targets)
        meta["execute_time_s"] = time.perf_counter() - start
        qs, ts, index, t0, retried = [layout.start_q[None]], [np.zeros(1)], [], 0.0, []
        for leg_k, leg in enumerate(legs):
            t, q, report = retime_leg_report(robot, leg)
            if report["failed_tries"]:
                retried.append({"leg": leg_k, **report})
            qs.append(q[1:])
            ts.append(t0 + t[1:])
            t0 += t[-1]
            index.append(sum(len(a) for a in qs) - 1)
        leg_k = None
        q_all, t_all = np.vstack(qs), np.concatenate(ts)
        meta.update({"status": "arrived", "failure": None, "arc_length_rad": path_arc_length(legs),
                     "duration_s": float(t_all[-1]), "retiming": {"retried_legs": retried},
                     "executor_stats": dict(getattr(legs, "stats", {})),
                     "versions": package_versions()})
        plan = Plan(q_all, t_all, targets, np.array(index), list(order),
                    meta["arc_length_rad"], meta)
        check_plan(robot, plan, settings.tolerance)
        return plan
    except RuntimeError as e:
        if not keep_failed:
            raise
        leg = getattr(e, "target", leg_k)
        reason = str(e).split(": ", 1)[-1] if isinstance(e, ExecutionError) else str(e)
        if isinstance(e, RetimingError):
            reason = f"retiming: {reason}"
        meta.update({"status": "failed", "failure": {
            "leg": leg, "target": None if leg is None else target_name(order, leg),
            "reason": reason}, "arc_length_rad": 0.0, "duration_s": 0.0,
            "versions": package_versions()})
        return Plan(layout.start_q[None].copy(), np.zeros(1), targets, np.zeros(0, int),
                    list(order), 0.0, meta)
