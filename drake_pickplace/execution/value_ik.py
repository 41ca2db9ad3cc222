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

Lookahead (``lookahead`` targets, default 1): the leg ends not at the configuration nearest the
arm but where this leg plus the cost-to-go of the next targets is least,
min_{q_1} ||q_1 - q|| + V(q_1, x_2) (+ ...), solved exactly as one program over q_1 .. q_{H+1}
(:class:`LookaheadProgram`) warm-started at the greedy chain (the network's branches, corrected).
It is kept only when it is shorter over the horizon than that chain, so it never does worse
there; ``Legs.stats["lookahead_legs"]`` counts the legs whose end it moved.
"""

from __future__ import annotations

import copy
import math
import time

import numpy as np

from drake_base.robots import Robot
from drake_pickplace.cache import CACHE
from drake_pickplace.execution.legs import ExecutionError, ExecutorSettings, Legs
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep
from drake_pickplace.ik.joint_space import nearest_solution
from drake_pickplace.ik.seeds import project_to_point
from drake_pickplace.ik.solutions import ik_solutions_for
from drake_pickplace.ik.solvers import POSITION_TOLERANCE

#: Targets looked ahead by default (0: the greedy nearest solution of each target).
LOOKAHEAD = 1
#: Smooths the norm at zero in the lookahead's costs (coincident configurations).
_NORM_EPS = 1e-8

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

def value_ik_velocity(step: MetricIkStep, cost_to_go, q: np.ndarray, qd_prev: np.ndarray,
                      x_goal: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """One step: the joint velocity toward the predicted q*(q, x_goal), and that prediction."""
    q_star = predicted_solution(step.robot, cost_to_go, q, x_goal)
    return step.joint_step(q, qd_prev, q_star), q_star


def predicted_solution(robot: Robot, cost_to_go, q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """The network's nearest solution q*(q, x), clipped to the joint limits."""
    _, q_star = cost_to_go.predict(q, x)
    return np.clip(q_star, robot.position_lower, robot.position_upper)


def _refiner(robot: Robot):
    from drake_pickplace.ik.refine import CostToGoSolver

    return CACHE.get("refiners", robot.name, lambda: CostToGoSolver(robot))


def exact_solution(robot: Robot, q: np.ndarray, x_goal: np.ndarray, q_init: np.ndarray,
                   settings: ExecutorSettings, accept=None) -> tuple[np.ndarray, bool]:
    """The nearest configuration to ``q`` that reaches ``x_goal`` (the refine program from
    ``q_init``), or, if that fails, the nearest IK solution; (solution, fell back). With
    ``accept`` (e.g. collision-free), only configurations it takes."""
    refiner = _refiner(robot)
    best, best_value = None, np.inf
    # From the prediction (the network's branch) and from q moved onto x_goal; the nearer wins.
    for start in (q_init, project_to_point(robot, np.asarray(q, float)[None], x_goal)[0][0]):
        q_exact, ok = refiner.refine(q, x_goal, start)
        value = float(np.linalg.norm(q_exact - q))
        if ok and value < best_value:
            best, best_value = q_exact, value
    if (best is not None and np.linalg.norm(robot.fk(best) - x_goal) <= settings.tolerance
            and (accept is None or accept(best))):
        return best, False
    solutions = ik_solutions_for(robot, x_goal, settings)
    if accept is not None and len(solutions):
        solutions = solutions[[accept(s) for s in solutions]]
    if len(solutions) == 0:
        raise ExecutionError(-1, f"no IK solution for {np.round(x_goal, 4).tolist()}")
    return nearest_solution(solutions, q, robot.position_lower, robot.position_upper), True


class LookaheadProgram:
    """min sum_k ||q_k - q_{k-1}|| over q_1 .. q_H (q_0 = the arm, fixed by its bounds),
    FK(q_k) = x_k, the joint limits: the first leg plus the exact cost-to-go of the next
    ``H - 1`` targets, one SNOPT program per (robot, H) re-targeted at every call."""

    def __init__(self, robot: Robot, horizon: int):
        from pydrake.multibody.inverse_kinematics import PositionConstraint
        from pydrake.solvers import MathematicalProgram, SnoptSolver
        from pydrake.symbolic import sqrt

        if horizon < 2:
            raise ValueError(f"a lookahead spans at least 2 targets, got {horizon}")
        plant, n = robot.plant, robot.num_positions
        prog = MathematicalProgram()
        self._q = prog.NewContinuousVariables(horizon + 1, n, "q")
        self._start = prog.AddBoundingBoxConstraint(np.zeros(n), np.zeros(n), self._q[0])
        self._positions = []
        # The constraints keep pointers to their contexts: the program holds them.
        self._contexts = [plant.CreateDefaultContext() for _ in range(horizon)]
        for k in range(1, horizon + 1):
            position = PositionConstraint(plant, plant.world_frame(), np.zeros(3), np.zeros(3),
                                          robot.end_effector_frame(), np.zeros(3),
                                          self._contexts[k - 1])
            prog.AddConstraint(position, self._q[k])
            prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, self._q[k])
            self._positions.append(position)
            with np.errstate(invalid="ignore"):  # symbolic arrays trip numpy's float flags
                d = self._q[k] - self._q[k - 1]
                prog.AddCost(sqrt(d.dot(d) + _NORM_EPS))
        self._prog, self._solver, self.robot = prog, SnoptSolver(), robot

    def solve(self, q: np.ndarray, targets: np.ndarray, init: np.ndarray
              ) -> tuple[np.ndarray, bool]:
        """(q_1 .. q_H (H, n), feasible to the targets and limits) from the chain ``init``."""
        q = np.asarray(q, float)
        self._start.evaluator().set_bounds(q, q)
        for position, x in zip(self._positions, np.asarray(targets, float)):
            position.set_bounds(x, x)
        guess = np.zeros(self._prog.num_vars())
        self._prog.SetDecisionVariableValueInVector(self._q, np.vstack([q[None], init]), guess)
        result = self._solver.Solve(self._prog, guess)
        chain = result.GetSolution(self._q)[1:]
        robot = self.robot
        miss = np.linalg.norm(robot.fk(chain) - targets, axis=1)
        ok = bool(result.is_success() and np.all(np.isfinite(chain))
                  and all(robot.within_limits(c) for c in chain)
                  and np.all(miss <= POSITION_TOLERANCE))
        return chain, ok


def chain_length(q: np.ndarray, chain: np.ndarray) -> float:
    """Joint arc length of the straight lines q -> chain[0] -> chain[1] -> ..."""
    return float(np.linalg.norm(np.diff(np.vstack([q[None], chain]), axis=0), axis=1).sum())


def lookahead_solution(robot: Robot, cost_to_go, q: np.ndarray, targets: np.ndarray,
                       first: np.ndarray, settings: ExecutorSettings) -> tuple[np.ndarray, bool]:
    """Where the leg to ``targets[0]`` should end given the next targets: the greedy chain
    (``first`` = the corrected solution of ``targets[0]``, then each next target's corrected
    nearest solution from the network's branch) improved by :class:`LookaheadProgram`;
    (end configuration, whether the program moved it)."""
    chain = [np.asarray(first, float)]
    for x in targets[1:]:
        chain.append(corrected_value(robot, cost_to_go, chain[-1], x, settings)[1])
    chain = np.array(chain)
    program = CACHE.get("lookaheads", (robot.name, len(targets)),
                        lambda: LookaheadProgram(robot, len(targets)))
    better, ok = program.solve(q, targets, chain)
    if ok and chain_length(q, better) < chain_length(q, chain) - 1e-9:
        return better[0], True
    return chain[0], False


def corrected_value(robot: Robot, cost_to_go, q: np.ndarray, x: np.ndarray,
                    settings: ExecutorSettings) -> tuple[float, np.ndarray]:
    """V(q, x) as value-ik acts on it: the network's q* as the branch and warm start of the
    exact correction (:func:`exact_solution`); (joint distance, the corrected solution)."""
    solution, _ = exact_solution(robot, q, x, predicted_solution(robot, cost_to_go, q, x),
                                 settings)
    return float(np.linalg.norm(solution - q)), solution


class ValueIkLeg:
    """One value-ik leg stepped one period at a time: the object the benchmark loop
    (:func:`run_value_leg`) and the Drake controller
    (:class:`~drake_pickplace.execution.systems.ValueIkController`, which keeps it in its
    Context) both step.

    While no solution is held, each step heads for the network's prediction q*; once it is within
    ``handover`` rad, or has stopped closing in (``STALL_STEPS``), the exact correction (moved by
    :func:`lookahead_solution` when ``next_targets`` are given) becomes the held solution
    (``q_target``) and the steps follow the line onto it. Should the step budget run out first,
    the leg finishes on the line to the exact nearest solution (``fallback``). :meth:`velocity`
    returns ``None`` once the arm is on the held solution (``ARRIVED``)."""

    def __init__(self, step: MetricIkStep, cost_to_go, q_start: np.ndarray, x_goal: np.ndarray,
                 settings: ExecutorSettings, handover: float = HANDOVER,
                 next_targets: np.ndarray | None = None):
        self.step, self.cost_to_go, self.settings = step, cost_to_go, settings
        self.x_goal = x_goal
        self.handover, self.next_targets = handover, next_targets
        self.q = np.array(q_start, float)
        self.qd = np.zeros_like(self.q)
        self.path = [self.q.copy()]
        self.step_times: list[float] = []
        #: the solution the leg heads for once corrected (None before)
        self.q_target: np.ndarray | None = None
        self.fallback = False  # the correction fell back to an IK solution, or the budget ran out
        self.lookahead = False  # the lookahead moved the held solution
        self.steps = 0
        self._budget_spent = False
        self._main_steps, self._finish_steps = 0, 0
        self._best, self._since_best = np.inf, 0
        self._line_best, self._line_since = np.inf, 0  # the line to the held solution
        self.done = False

    def __deepcopy__(self, memo):
        # Each Context holds its own leg; the program, network and settings are shared.
        clone = copy.copy(self)
        for name, value in vars(self).items():
            if name not in ("step", "cost_to_go", "settings", "x_goal", "next_targets"):
                setattr(clone, name, copy.deepcopy(value, memo))
        return clone

    def counts(self) -> dict:
        return {"steps": self.steps, "step_times": self.step_times, "fallback": self.fallback,
                "lookahead": self.lookahead}

    @property
    def _accept(self):
        clearance = self.step.clearance
        return None if clearance is None else clearance.collision_free

    def _line_stalled(self, q: np.ndarray) -> bool:
        """With the step's dampers (collision-aware), whether the line to the held solution
        has stopped closing in (held at an obstacle) for ``STALL_STEPS`` steps."""
        if self.step.clearance is None:
            return False
        gap = float(np.linalg.norm(self.q_target - q))
        if gap < 0.99 * self._line_best:
            self._line_best, self._line_since = gap, 0
        else:
            self._line_since += 1
        return self._line_since >= STALL_STEPS

    def _arrived(self, q: np.ndarray) -> bool:
        return self.q_target is not None and np.linalg.norm(self.q_target - q) <= ARRIVED

    def velocity(self, q: np.ndarray) -> np.ndarray | None:
        """The joint velocity from ``q`` (the arm after the previous velocity) for one period,
        or ``None`` once the leg is over."""
        if self.done:
            return None
        step, robot, settings, x_goal = self.step, self.step.robot, self.settings, self.x_goal
        if self.steps > 0:
            self.q = np.array(q, float)
            self.path.append(self.q.copy())
        q = self.q
        if not self._budget_spent:
            if self._main_steps > 0 and self._arrived(q):
                self.done = True
                return None
            if self._main_steps < settings.max_steps:
                self._main_steps += 1
                self.steps += 1
                if self.q_target is None:
                    start = time.perf_counter()
                    qd_star, q_star = value_ik_velocity(step, self.cost_to_go, q, self.qd, x_goal)
                    self.step_times.append(time.perf_counter() - start)
                    ahead = float(np.linalg.norm(q_star - q))
                    if ahead < 0.99 * self._best:
                        self._best, self._since_best = ahead, 0
                    else:
                        self._since_best += 1
                    if ahead <= self.handover or self._since_best >= STALL_STEPS:
                        self.q_target, self.fallback = exact_solution(
                            robot, q, x_goal, q_star, settings, self._accept)
                        ahead_targets = self.next_targets
                        if ahead_targets is not None and len(ahead_targets) and not self.fallback:
                            moved, self.lookahead = lookahead_solution(
                                robot, self.cost_to_go, q, np.vstack([x_goal, ahead_targets]),
                                self.q_target, settings)
                            if self._accept is None or self._accept(moved):
                                self.q_target = moved
                            else:
                                self.lookahead = False
                        self.qd = step.joint_step(q, self.qd, self.q_target)  # from the last
                    else:
                        self.qd = qd_star
                else:
                    if self._line_stalled(q):
                        self.done = True
                        return None
                    self.qd = step.joint_step(q, self.qd, self.q_target)
                return self.qd
            # Budget spent: finish on the straight line to the exact nearest solution.
            self._budget_spent, self.fallback = True, True
            if self.q_target is None:
                self.q_target, _ = exact_solution(robot, q, x_goal, q, settings, self._accept)
        if (self._finish_steps >= settings.max_steps or self._arrived(q)
                or self._line_stalled(q)):
            self.done = True
            return None
        self._finish_steps += 1
        self.steps += 1
        self.qd = step.joint_step(q, self.qd, self.q_target)
        return self.qd


def run_value_leg(step: MetricIkStep, cost_to_go, q_start: np.ndarray, x_goal: np.ndarray,
                  settings: ExecutorSettings, handover: float = HANDOVER,
                  next_targets: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """Waypoints of one leg (first = ``q_start``) and its counts (steps, step times, ...):
    a :class:`ValueIkLeg` stepped with the arm moving by velocity x dt a period (clipped to the
    limits); with ``next_targets`` the corrected end is moved by :func:`lookahead_solution`."""
    leg = ValueIkLeg(step, cost_to_go, q_start, x_goal, settings, handover, next_targets)
    robot, dt = step.robot, step.options.dt
    q = leg.q
    while (qd := leg.velocity(q)) is not None:
        q = np.clip(q + qd * dt, robot.position_lower, robot.position_upper)
    return np.array(leg.path), leg.counts()


def value_ik(robot: Robot, q0, targets, settings: ExecutorSettings, cost_to_go=None,
             handover: float = HANDOVER, lookahead: int = LOOKAHEAD,
             clearance=None) -> Legs:
    """Every target in turn, each leg's end chosen ``lookahead`` targets ahead (0: greedy);
    ``cost_to_go`` defaults to the network shipped for ``robot``. With ``clearance`` (a cell's
    :class:`~drake_pickplace.execution.clearance.ClearanceRows`) the steps keep the dampers, the
    held solutions are collision-free and a line held at an obstacle ends its leg."""
    if lookahead < 0:
        raise ValueError(f"lookahead must be at least 0, got {lookahead}")
    if cost_to_go is None:
        from drake_pickplace.learning.cost_to_go import get_cost_to_go

        cost_to_go = get_cost_to_go(robot.name)
    step = MetricIkStep(robot, MetricIkOptions.from_settings(settings), clearance)
    legs = Legs(stats={"steps": 0, "fallback_legs": 0, "lookahead_legs": 0})
    q = np.asarray(q0, float)
    targets = np.asarray(targets, float)
    for k, x in enumerate(targets):
        ahead = targets[k + 1:k + 1 + lookahead] if lookahead else None
        try:
            path, counts = run_value_leg(step, cost_to_go, q, x, settings, handover, ahead)
        except ExecutionError as e:
            raise ExecutionError(k, str(e).split(": ", 1)[-1]) from None
        if np.linalg.norm(robot.fk(path[-1]) - x) > settings.tolerance:
            raise ExecutionError(k, f"value-ik ended {np.linalg.norm(robot.fk(path[-1]) - x):.4f}"
                                    f" m from {np.round(x, 4).tolist()}")
        legs.append(path)
        legs.step_times += counts["step_times"]
        legs.stats["steps"] += counts["steps"]
        legs.stats["fallback_legs"] += int(counts["fallback"])
        legs.stats["lookahead_legs"] += int(counts["lookahead"])
        q = path[-1]
    return legs
