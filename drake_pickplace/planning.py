"""A whole pick-and-place plan: sequence, execute, retime, check, save, replay.

A plan is valid only if every target is reached within the tolerance and the retimed trajectory
respects the joint position and velocity limits; anything else raises before a file is written.
"""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass

import numpy as np

from drake_base.atomic_io import save_npz
from drake_base.robots import Robot
from drake_base.versions import package_versions
from drake_pickplace import executors as ex
from drake_pickplace.layout import Layout
from drake_pickplace.retiming import retime_leg
from drake_pickplace.sequencing import sequence_layout
from drake_pickplace.value_functions import get_cost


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

    def save(self, path) -> None:
        save_npz(path, q=self.q, t=self.t, targets=self.targets, target_index=self.target_index,
                 order=np.asarray(self.order, int), meta=np.array(json.dumps(self.meta)))


def ordered_targets(layout: Layout, order: list[int]) -> np.ndarray:
    points = []
    for k in order:
        points += [layout.picks[k], layout.places[k]]
    return np.array(points + [layout.depot])


def make_executor(robot: Robot, name: str, settings: ex.ExecutorSettings, metric_cost=None):
    """``executor(q0, targets) -> legs`` for ``name``."""
    if name not in ex.EXECUTORS:
        raise ValueError(f"unknown executor {name!r}; choose one of {', '.join(ex.EXECUTORS)}")
    if name == "metric-ik":
        cost = metric_cost or get_cost(robot.name, "delan")
        return lambda q0, targets: ex.metric_ik(robot, q0, targets, settings, cost.metric)
    function = {"jac-ik": ex.jac_ik, "pybullet-ik": ex.pybullet_ik, "multi-ik": ex.multi_ik,
                "robotsp": ex.robotsp, "oracle": ex.oracle}[name]
    return lambda q0, targets: function(robot, q0, targets, settings)


def check_plan(robot: Robot, plan: Plan, tolerance: float) -> None:
    """Raises unless targets are reached and limits hold along the retimed samples."""
    reached = robot.fk(plan.q[plan.target_index])
    error = np.linalg.norm(reached - plan.targets, axis=1)
    if np.any(error > tolerance + 1e-9):
        k = int(np.argmax(error))
        raise ex.ExecutionError(k, f"missed by {1e3 * error[k]:.2f} mm")
    if np.any(plan.q < robot.position_lower - 1e-9) or np.any(plan.q > robot.position_upper + 1e-9):
        raise RuntimeError("plan leaves the joint position limits")
    dt = np.diff(plan.t)
    moving = dt > 1e-9
    speed = np.abs(np.diff(plan.q, axis=0)[moving]) / dt[moving, None]
    if np.any(speed > robot.velocity_limit * (1 + 1e-3)):
        raise RuntimeError(f"plan exceeds joint velocity limits (max ratio "
                           f"{np.max(speed / robot.velocity_limit):.3f})")


def plan_layout(robot: Robot, layout: Layout, sequencer: str, executor: str,
                settings: ex.ExecutorSettings | None = None, order: list[int] | None = None,
                metric_cost=None) -> Plan:
    settings = settings or ex.ExecutorSettings()
    start = time.perf_counter()
    if order is None:
        order = sequence_layout(layout, get_cost(robot.name, sequencer))["order"]
    sequence_time = time.perf_counter() - start
    targets = ordered_targets(layout, order)
    run = make_executor(robot, executor, settings, metric_cost)
    start = time.perf_counter()
    legs = run(layout.start_q, targets)
    execute_time = time.perf_counter() - start
    qs, ts, index, t0 = [layout.start_q[None]], [np.zeros(1)], [], 0.0
    for leg in legs:
        t, q = retime_leg(robot, leg)
        qs.append(q[1:])
        ts.append(t0 + t[1:])
        t0 += t[-1]
        index.append(sum(len(a) for a in qs) - 1)
    q_all, t_all = np.vstack(qs), np.concatenate(ts)
    meta = {"robot": robot.name, "sequencer": sequencer, "executor": executor,
            "settings": asdict(settings), "arc_length_rad": ex.path_arc_length(legs),
            "duration_s": float(t_all[-1]), "sequence_time_s": sequence_time,
            "execute_time_s": execute_time, "versions": package_versions()}
    plan = Plan(q_all, t_all, targets, np.array(index), list(order), meta["arc_length_rad"], meta)
    check_plan(robot, plan, settings.tolerance)
    return plan
