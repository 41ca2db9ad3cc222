"""The Drake controllers step the executors' own leg objects: the same legs, run through the
benchmark loop and through the LeafSystem tick by tick, give the same joint paths, stall
recovery and step-budget fallback included."""

import numpy as np
import pytest

from drake_pickplace.execution.legs import ExecutorSettings
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep, run_leg
from drake_pickplace.execution.systems import MetricIKController, ValueIkController


def _drive(system, robot, q0, fix_inputs, dt, max_ticks=5000):
    """The controller ticked with the arm moving by command x dt a tick (as the benchmark loop
    moves it); the arm's joint path until the controller's leg is over."""
    context = system.CreateDefaultContext()
    q = np.array(q0, float)
    path = [q.copy()]
    for _ in range(max_ticks):
        system.GetInputPort("measured_position").FixValue(context, q)
        fix_inputs(context, q)
        update = system.EvalUniquePeriodicDiscreteUpdate(context)
        context.get_mutable_discrete_state().SetFrom(update)
        leg = system.leg(context)
        if leg is None or leg.done:
            return np.array(path), leg
        qd = system.GetOutputPort("commanded_velocity").Eval(context)
        q = np.clip(q + qd * dt, robot.position_lower, robot.position_upper)
        path.append(q.copy())
    pytest.fail(f"the controller's leg did not end in {max_ticks} ticks")


class _ZeroMetric:
    """A metric that never moves the arm (H = 0): every leg stalls and needs the recovery."""

    def metric(self, x, goal):
        return np.zeros((3, 3))

    def error(self, x, goal):
        return x - goal


def _metric_inputs(system, cost, goal):
    def fix(context, q):
        x = system.GetOutputPort("flange_position").Eval(context)
        system.GetInputPort("goal").FixValue(context, goal)
        system.GetInputPort("metric").FixValue(context, np.ravel(cost.metric(x, goal)))
        system.GetInputPort("error").FixValue(context, cost.error(x, goal))
    return fix


@pytest.fixture(scope="module")
def delan():
    from drake_pickplace.learning.value_functions import get_cost

    return get_cost("panda", "delan")


@pytest.mark.parametrize("case", ["method", "stall_recovery", "reversed_error"])
def test_metric_ik_controller_steps_the_benchmark_leg(panda, delan, case):
    from drake_pickplace.ik.solutions import ik_solutions_for

    settings = ExecutorSettings()
    q0 = panda.nominal_q
    goal = np.array([0.4, -0.2, 0.4])
    cost = delan if case == "method" else _ZeroMetric()
    if case == "reversed_error":  # the metric's error pointing away: the leg stalls moving off
        class _Away(_ZeroMetric):
            def metric(self, x, goal):
                return np.eye(3)

            def error(self, x, goal):
                return goal - x
        cost = _Away()
    step = MetricIkStep(panda, MetricIkOptions.from_settings(settings))

    def solutions(x):
        return ik_solutions_for(panda, x, settings)

    benchmark = run_leg(step, cost.metric, q0, goal, ik_solutions=solutions, error=cost.error)
    held = run_leg(step, cost.metric, q0, goal, ik_solutions=solutions, error=cost.error,
                   rewind=False)
    system = MetricIKController(panda, settings=settings)
    path, leg = _drive(system, panda, q0, _metric_inputs(system, cost, goal), settings.dt)
    assert leg.result.reached and benchmark.reached
    np.testing.assert_array_equal(path, held.q)
    np.testing.assert_array_equal(path, leg.result.q)
    assert leg.result.recovery_steps == held.recovery_steps
    if case == "method":
        assert benchmark.recovery_steps == 0
        np.testing.assert_array_equal(path, benchmark.q)
    elif case == "stall_recovery":  # stalled where it started: nothing to drop, the same leg
        assert benchmark.recovery_steps > 0
        np.testing.assert_array_equal(path, benchmark.q)
    else:  # the planner drops the part that moved away; the running arm finishes from there
        assert benchmark.recovery_steps > 0 and len(benchmark.q) < len(path)
        np.testing.assert_array_equal(benchmark.q[0], q0)


def test_metric_ik_controller_without_recovery_stalls(panda):
    system = MetricIKController(panda, recovery=False)
    goal = np.array([0.4, -0.2, 0.4])
    path, leg = _drive(system, panda, panda.nominal_q, _metric_inputs(system, _ZeroMetric(), goal),
                       0.02, max_ticks=4000)
    assert not leg.result.reached and leg.result.recovery_steps == 0


def test_metric_ik_diagram_recovers_from_a_stall(panda):
    """The public Diagram under the Simulator: a metric that never moves the arm, and the
    controller still arrives (on the recovery line, as the benchmark's legs do)."""
    from pydrake.systems.analysis import Simulator

    from drake_pickplace.execution.systems import build_metric_ik_diagram

    class _Cost(_ZeroMetric):
        def arc_length(self, x, goal):
            return np.zeros(len(x))

    goal = np.array([0.4, -0.2, 0.4])
    diagram = build_metric_ik_diagram(panda, _Cost(), goal)
    simulator = Simulator(diagram)
    simulator.AdvanceTo(6.0)
    q = diagram.GetOutputPort("q").Eval(simulator.get_context())
    assert np.linalg.norm(panda.fk(q) - goal) <= 1e-3 + 1e-9
    controller = diagram.GetSubsystemByName("controller")
    leg = controller.leg(controller.GetMyContextFromRoot(simulator.get_context()))
    assert leg.done and leg.result.reached and leg.result.recovery_steps > 0


@pytest.mark.parametrize("case", ["first_step", "lookahead", "steered", "budget_spent"])
def test_value_ik_controller_steps_the_benchmark_leg(panda, case):
    from drake_pickplace.execution.value_ik import HANDOVER, run_value_leg
    from drake_pickplace.learning.cost_to_go import get_cost_to_go
    from drake_pickplace.tasks import TaskBox

    cost_to_go = get_cost_to_go("panda")
    goals = TaskBox("near", (0.35, -0.2, 0.3), (0.55, 0.2, 0.5)).sample(2, np.random.default_rng(5))
    # steered: by the network alone until its prediction is 0.5 rad away; budget spent: by the
    # network alone (no handover) for 6 steps, then the fallback line (6 steps more)
    settings = ExecutorSettings(max_steps=6) if case == "budget_spent" else ExecutorSettings()
    handover = {"budget_spent": 0.0, "steered": 0.5}.get(case, HANDOVER)
    step = MetricIkStep(panda, MetricIkOptions.from_settings(settings))
    ahead = goals[1:] if case == "lookahead" else None
    expected, counts = run_value_leg(step, cost_to_go, panda.nominal_q, goals[0], settings,
                                     handover, ahead)
    system = ValueIkController(panda, cost_to_go, settings, handover=handover)

    def fix(context, q):
        system.GetInputPort("goal").FixValue(context, goals[0])
        if ahead is not None:
            system.GetInputPort("next_goal").FixValue(context, goals[1])

    path, leg = _drive(system, panda, panda.nominal_q, fix, settings.dt)
    np.testing.assert_array_equal(path, expected)
    assert leg.counts()["fallback"] == counts["fallback"] == (case == "budget_spent")
    assert leg.counts()["lookahead"] == counts["lookahead"] == (case == "lookahead")
    assert leg.counts()["steps"] == counts["steps"] == len(path) - 1
    if case == "budget_spent":
        assert counts["steps"] == 2 * settings.max_steps
    else:
        assert np.linalg.norm(panda.fk(path[-1]) - goals[0]) <= settings.tolerance


def test_each_context_holds_its_own_leg(panda, delan):
    """A cloned Context carries on from the same leg state; stepping one leaves the other."""
    system = MetricIKController(panda)
    goal = np.array([0.4, -0.2, 0.4])
    fix = _metric_inputs(system, delan, goal)
    context = system.CreateDefaultContext()
    q = panda.nominal_q
    for _ in range(3):
        system.GetInputPort("measured_position").FixValue(context, q)
        fix(context, q)
        context.get_mutable_discrete_state().SetFrom(
            system.EvalUniquePeriodicDiscreteUpdate(context))
        q = q + system.GetOutputPort("commanded_velocity").Eval(context) * 0.02
    clone = context.Clone()
    assert system.leg(clone) is not system.leg(context)
    assert system.leg(clone).step is system.leg(context).step  # the program is shared
    for c in (context, clone):
        system.GetInputPort("measured_position").FixValue(c, q)
        fix(c, q)
    first = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    assert system.leg(context).k == 4 and system.leg(clone).k == 3
    second = system.EvalUniquePeriodicDiscreteUpdate(clone).get_vector().CopyToVector()
    np.testing.assert_array_equal(first, second)


def test_value_ik_diagram_arrives_where_the_benchmark_leg_ends(panda):
    """The public Diagram under the Simulator ends on the benchmark leg's end configuration
    (the same leg object; the continuous integrator differs from the benchmark's sum only in
    rounding), the lookahead included."""
    from pydrake.systems.analysis import Simulator

    from drake_pickplace.execution.systems import build_value_ik_diagram
    from drake_pickplace.execution.value_ik import HANDOVER, run_value_leg
    from drake_pickplace.learning.cost_to_go import get_cost_to_go
    from drake_pickplace.tasks import TaskBox

    goals = TaskBox("near", (0.35, -0.2, 0.3), (0.55, 0.2, 0.5)).sample(2, np.random.default_rng(5))
    settings = ExecutorSettings()
    step = MetricIkStep(panda, MetricIkOptions.from_settings(settings))
    path, counts = run_value_leg(step, get_cost_to_go("panda"), panda.nominal_q, goals[0],
                                 settings, HANDOVER, goals[1:])
    diagram = build_value_ik_diagram(panda, goals[0], next_goal=goals[1])
    simulator = Simulator(diagram)
    simulator.AdvanceTo(settings.dt * (len(path) + 5))
    context = simulator.get_context()
    controller = diagram.GetSubsystemByName("controller")
    leg = controller.leg(controller.GetMyContextFromRoot(context))
    assert leg.done and counts["lookahead"] and leg.lookahead
    q = diagram.GetOutputPort("q").Eval(context)
    np.testing.assert_allclose(q, path[-1], atol=1e-6)
    assert np.linalg.norm(panda.fk(q) - goals[0]) <= settings.tolerance
