"""``value-ik``: an executor that rides the learned cost-to-go V(q, x) (beyond the thesis).

Each step the network predicts the nearest solution q*(q, x_goal) from the current configuration
and the arm moves along the straight joint line toward it, as fast as the velocity limits allow
while it can still brake within the acceleration limits, clipped to the position limits (the
joint step of :class:`~drake_pickplace.execution.metric_ik.MetricIkStep`). Once the prediction is
within ``HANDOVER`` rad of the arm (or has stopped closing in, or the step budget is spent), the
exact correction: the
cost-to-go refine program from the current configuration (min ||q' - q|| s.t. FK(q') = x_goal,
the limits; started at the prediction) and the same joint step onto its solution. Should the
program fail, the leg falls back to the target's nearest IK solution (``ik_solutions_for``) and
``Legs.stats["fallback_legs"]`` counts it; a leg fails only when the target has no IK solution.
By default (``HANDOVER`` infinite) the correction runs at the leg's first step: the network
chooses the branch and the warm start, the exact program the configuration, the steps the line.
"""

from __future__ import annotations

import math
import time

import numpy as np

from drake_base.robots import Robot
from drake_pickplace.execution.ik_based import ik_solutions_for
from drake_pickplace.execution.legs import ExecutionError, ExecutorSettings, Legs
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep
from drake_pickplace.ground_truth.arc_length import nearest_solution
from drake_pickplace.ground_truth.ik_seeds import project_to_point

#: Joint distance (rad) between the arm and the predicted q* at which the exact correction starts.
#: The default, infinity, corrects at the leg's first step: the prediction picks the branch and
#: warm-starts the program, the steps follow the line to its solution. Steering by the network
#: alone for longer makes legs longer (``benchmarks/value_ik_handover.py``, 12 pairs per robot:
#: Panda 1.67x the oracle leg at 0.05 rad, 1.04x at 0.5 rad, 1.003x at infinity; UR5e 2.53x,
#: 1.32x, 1.015x).
HANDOVER = math.inf
#: The correction starts too once that distance has not fallen by 1% for this many steps (the
#: prediction has stopped moving ahead of the arm).
STALL_STEPS = 10
#: Joint distance (rad) below which the arm counts as on the corrected solution.
ARRIVED = 1e-9

_REFINERS: dict = {}


def value_ik_velocity(step: MetricIkStep, cost_to_go, q: np.ndarray, qd_prev: np.ndarray,
                      x_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One step: the joint velocity toward the predicted q*(q, x_goal), and that prediction."""
    _, q_star = cost_to_go.predict(q, x_goal)
    lower, upper = step.robot.position_lower, step.robot.position_upper
    q_star = np.clip(q_star, lower, upper)
    return step.joint_step(q, qd_prev, q_star), q_star


def _refiner(robot: Robot):
    from drake_pickplace.ground_truth.cost_to_go import CostToGoSolver

    if robot.name not in _REFINERS:
        _REFINERS[robot.name] = CostToGoSolver(robot)
    return _REFINERS[robot.name]


def exact_solution(robot: Robot, q: np.ndarray, x_goal: np.ndarray, q_init: np.ndarray,
                   settings: ExecutorSettings) -> tuple[np.ndarray, bool]:
    """The nearest configuration to ``q`` that reaches ``x_goal`` (the refine program from
    ``q_init``), or, if that fails, the nearest IK solution; (solution, fell back)."""
    refiner = _refiner(robot)
    best, best_value = None, np.inf
    # From the prediction (the network's branch) and from q moved onto x_goal; the nearer wins.
    for start in (q_init, project_to_point(robot, np.asarray(q, float)[None], x_goal)[0][0]):
        q_exact, ok = refiner.refine(q, x_goal, start)
        value = float(np.linalg.norm(q_exact - q))
        if ok and value < best_value:
            best, best_value = q_exact, value
    if best is not None and np.linalg.norm(robot.fk(best) - x_goal) <= settings.tolerance:
        return best, False
    solutions = ik_solutions_for(robot, x_goal, settings)
    if len(solutions) == 0:
        raise ExecutionError(-1, f"no IK solution for {np.round(x_goal, 4).tolist()}")
    return nearest_solution(solutions, q, robot.position_lower, robot.position_upper), True


def run_value_leg(step: MetricIkStep, cost_to_go, q_start: np.ndarray, x_goal: np.ndarray,
                  settings: ExecutorSettings, handover: float = HANDOVER
                  ) -> tuple[np.ndarray, dict]:
    """Waypoints of one leg (first = ``q_start``) and its counts (steps, step times, ...)."""
    robot, dt = step.robot, step.options.dt
    q = np.array(q_start, float)
    qd = np.zeros_like(q)
    path, times = [q.copy()], []
    q_target, fallback, steps = None, False, 0
    best, since_best = np.inf, 0
    for _ in range(settings.max_steps):
        steps += 1
        if q_target is None:
            start = time.perf_counter()
            qd, q_star = value_ik_velocity(step, cost_to_go, q, qd, x_goal)
            times.append(time.perf_counter() - start)
            ahead = float(np.linalg.norm(q_star - q))
            best, since_best = (ahead, 0) if ahead < 0.99 * best else (best, since_best + 1)
            if ahead <= handover or since_best >= STALL_STEPS:
                q_target, fallback = exact_solution(robot, q, x_goal, q_star, settings)
                qd = step.joint_step(q, qd, q_target)
        else:
            qd = step.joint_step(q, qd, q_target)
        q = np.clip(q + qd * dt, robot.position_lower, robot.position_upper)
        path.append(q.copy())
        if q_target is not None and np.linalg.norm(q_target - q) <= ARRIVED:
            break
    else:
        # Budget spent: finish on the straight line to the exact nearest solution.
        if q_target is None:
            q_target, fallback = exact_solution(robot, q, x_goal, q, settings)
        for _ in range(settings.max_steps):
            if np.linalg.norm(q_target - q) <= ARRIVED:
                break
            qd = step.joint_step(q, qd, q_target)
            q = np.clip(q + qd * dt, robot.position_lower, robot.position_upper)
            path.append(q.copy())
            steps += 1
        fallback = True
    return np.array(path), {"steps": steps, "step_times": times, "fallback": fallback}


def value_ik(robot: Robot, q0, targets, settings: ExecutorSettings, cost_to_go=None,
             handover: float = HANDOVER) -> Legs:
    """Every target in turn; ``cost_to_go`` defaults to the network shipped for ``robot``."""
    if cost_to_go is None:
        from drake_pickplace.learning.cost_to_go import get_cost_to_go

        cost_to_go = get_cost_to_go(robot.name)
    step = MetricIkStep(robot, MetricIkOptions(dt=settings.dt, tolerance=settings.tolerance,
                                               max_steps=settings.max_steps))
    legs = Legs(stats={"steps": 0, "fallback_legs": 0})
    q = np.asarray(q0, float)
    for k, x in enumerate(np.asarray(targets, float)):
        try:
            path, counts = run_value_leg(step, cost_to_go, q, x, settings, handover)
        except ExecutionError as e:
            raise ExecutionError(k, str(e).split(": ", 1)[-1]) from None
        if np.linalg.norm(robot.fk(path[-1]) - x) > settings.tolerance:
            raise ExecutionError(k, f"value-ik ended {np.linalg.norm(robot.fk(path[-1]) - x):.4f}"
                                    f" m from {np.round(x, 4).tolist()}")
        legs.append(path)
        legs.stats["steps"] += counts["steps"]
        legs.stats["fallback_legs"] += int(counts["fallback"])
        q = path[-1]
    return legs
