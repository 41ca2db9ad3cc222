import base64
import re

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator

from drake_pickplace.execution.executors import EXECUTORS
from drake_pickplace.execution.legs import ExecutionError, ExecutorSettings
from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep, run_leg
from drake_pickplace.execution.planning import plan_layout
from drake_pickplace.execution.systems import build_metric_ik_diagram
from drake_pickplace.learning.value_functions import get_cost
from drake_pickplace.tasks import TABLETOP_BOX, TaskBox, random_layout

#: A small layout well inside both arms' reach: the reactive executors can fail on hard legs
#: (the benchmark counts those); here every executor must produce a valid plan.
NEAR_BOX = TaskBox("near", (0.35, -0.2, 0.3), (0.55, 0.2, 0.5))


@pytest.fixture(scope="module")
def small_layouts(panda, ur5e):
    return {r.name: random_layout(r, 2, NEAR_BOX, np.random.default_rng(4)) for r in (panda, ur5e)}


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
@pytest.mark.parametrize("executor", EXECUTORS)
def test_every_executor_plan_is_valid(robot_name, executor, small_layouts, request):
    robot = request.getfixturevalue(robot_name)
    layout = small_layouts[robot_name]
    plan = plan_layout(robot, layout, "delan", executor)
    # plan_layout checks these itself; assert them here independently.
    assert len(plan.targets) == 2 * layout.num_objects + 1
    error = np.linalg.norm(robot.fk(plan.q[plan.target_index]) - plan.targets, axis=1)
    assert np.all(error <= 1e-3 + 1e-9)
    assert np.all(plan.q >= robot.position_lower - 1e-9)
    assert np.all(plan.q <= robot.position_upper + 1e-9)
    speed = np.abs(np.diff(plan.q, axis=0)) / np.diff(plan.t)[:, None]
    assert np.all(speed <= robot.velocity_limit * 1.001)
    assert np.all(np.diff(plan.t) > 0) and plan.arc_length > 0
    np.testing.assert_allclose(plan.q[0], layout.start_q)


def test_oracle_is_a_lower_bound(panda, small_layouts):
    layout = small_layouts["panda"]
    plans = {e: plan_layout(panda, layout, "euclidean", e) for e in ("oracle", "multi-ik",
                                                                      "robotsp")}
    arcs = {e: plan.arc_length for e, plan in plans.items()}
    assert arcs["oracle"] <= arcs["robotsp"] + 1e-6 and arcs["robotsp"] <= arcs["multi-ik"] + 1e-6
    # Whether the oracle kept SNOPT's solution or fell back to its RoboTSP start is recorded.
    assert isinstance(plans["oracle"].meta["executor_stats"]["oracle_fallback"], str)


def test_metric_ik_tolerance_and_budget(panda):
    delan = get_cost("panda", "delan")
    goal = np.array([0.45, 0.2, 0.35])
    step = MetricIkStep(panda, MetricIkOptions(tolerance=5e-4))
    leg = run_leg(step, delan.metric, panda.nominal_q, goal)
    assert leg.reached and np.linalg.norm(panda.fk(leg.q[-1]) - goal) <= 5e-4
    assert np.median(leg.step_times) < 5e-3  # the benchmark reports the real figure
    short = run_leg(MetricIkStep(panda, MetricIkOptions(max_steps=3)), delan.metric,
                    panda.nominal_q, goal)
    assert not short.reached and short.steps == 3
    layout = random_layout(panda, 1, TABLETOP_BOX, np.random.default_rng(0))
    with pytest.raises(ExecutionError, match="target 0"):
        plan_layout(panda, layout, "euclidean", "metric-ik", ExecutorSettings(max_steps=2))


def test_metric_ik_controller_under_simulator(panda):
    delan = get_cost("panda", "delan")
    goal = np.array([0.4, -0.2, 0.4])
    diagram = build_metric_ik_diagram(panda, delan, goal, q0=panda.nominal_q)
    simulator = Simulator(diagram)
    q_start = diagram.GetOutputPort("q").Eval(simulator.get_context())
    np.testing.assert_array_equal(q_start, panda.nominal_q)
    simulator.AdvanceTo(4.0)
    q = diagram.GetOutputPort("q").Eval(simulator.get_context())
    assert np.linalg.norm(panda.fk(q) - goal) < 2e-3
    assert np.all(q >= panda.position_lower) and np.all(q <= panda.position_upper)


@pytest.mark.slow
def test_metric_ik_sweep_keeps_the_best_arriving_leg(ur5e, small_layouts):
    from drake_base.paths import path_length
    from drake_pickplace.execution.planning import ordered_targets
    from drake_pickplace.execution.reactive import metric_ik, metric_ik_sweep

    delan = get_cost("ur5e", "delan")
    layout = small_layouts["ur5e"]
    targets = ordered_targets(layout, [0, 1])
    settings = ExecutorSettings(w_rel_sweep=(1.0, 3.0, 30.0))

    def alone(q, target_list, w):
        return metric_ik(ur5e, q, target_list, ExecutorSettings(w_rel=w), delan.metric,
                         delan.error)

    # Greedy: every leg is no longer than the leg each gain alone would take from its start.
    greedy = metric_ik_sweep(ur5e, layout.start_q, targets, settings, delan.metric, delan.error,
                             lookahead=False)
    assert sum(greedy.stats["legs_per_w_rel"].values()) == len(targets) == len(greedy)
    q = layout.start_q
    for leg, target in zip(greedy, targets):
        np.testing.assert_array_equal(leg[0], q)
        assert np.linalg.norm(ur5e.fk(leg[-1]) - target) <= settings.tolerance
        for w in settings.w_rel_sweep:
            assert path_length(leg) <= path_length(alone(q, target[None], w)[0]) + 1e-12
        q = leg[-1]
    # Lookahead (the default): the first leg is the gain whose leg plus the method's next leg
    # from its end is least.
    ahead = metric_ik_sweep(ur5e, layout.start_q, targets, settings, delan.metric, delan.error)
    scores = {}
    for w in settings.w_rel_sweep:
        first = alone(layout.start_q, targets[:1], w)[0]
        scores[w] = path_length(first) + path_length(alone(first[-1], targets[1:2],
                                                           settings.w_rel)[0])
    best = min(scores, key=scores.get)
    np.testing.assert_array_equal(ahead[0], alone(layout.start_q, targets[:1], best)[0])
    assert ahead.stats["legs_per_w_rel"][f"{best:g}"] >= 1
    # One gain without lookahead is the method itself, leg for leg.
    method = metric_ik(ur5e, layout.start_q, targets, settings, delan.metric, delan.error)
    single = metric_ik_sweep(ur5e, layout.start_q, targets, settings, delan.metric, delan.error,
                             gains=(settings.w_rel,), lookahead=False)
    for a, b in zip(method, single, strict=True):
        np.testing.assert_array_equal(a, b)
    assert single.stats == method.stats
    with pytest.raises(ValueError, match="gains"):
        metric_ik_sweep(ur5e, layout.start_q, targets, settings, delan.metric, gains=(1.0, -2.0))


def test_a_leg_is_abandoned_only_when_certainly_longer(panda, small_layouts):
    from drake_base.paths import path_length
    from drake_pickplace.execution.planning import ordered_targets
    from drake_pickplace.execution.reactive import ik_solutions_for

    delan = get_cost("panda", "delan")
    layout = small_layouts["panda"]
    target = ordered_targets(layout, [0, 1])[0]
    step = MetricIkStep(panda, MetricIkOptions())

    def solutions(x):
        return ik_solutions_for(panda, x, ExecutorSettings())

    def leg(bound):
        return run_leg(step, delan.metric, layout.start_q, target, ik_solutions=solutions,
                       error=delan.error, give_up_above=bound)

    full = leg(np.inf)
    length = path_length(full.q)
    assert full.reached and not full.abandoned
    for bound in (length, 1.5 * length):  # not certainly longer: the same leg, bit for bit
        same = leg(bound)
        assert same.reached and not same.abandoned
        np.testing.assert_array_equal(same.q, full.q)
    short = leg(0.5 * length)
    assert short.abandoned and not short.reached
    assert path_length(short.q) > 0.5 * length and len(short.q) < len(full.q)


def test_plan_cli_and_replay(tmp_path, panda, capsys):
    layout = random_layout(panda, 2, TABLETOP_BOX, np.random.default_rng(1))
    objects = tmp_path / "objects.yaml"
    layout.save(objects)
    out, html = tmp_path / "plan.npz", tmp_path / "replay.html"
    assert _main(["plan", "--robot", "panda", "--objects", objects, "--sequencer", "delan",
                  "--executor", "multi-ik", "--out", out, "--html", html], capsys)[0] == 0
    with np.load(out) as f:
        assert f["q"].shape[1] == 7 and f["targets"].shape == (5, 3)
        assert len(f["t"]) == len(f["q"]) and len(f["target_index"]) == 5
    text = html.read_text()
    assert "<html" in text.lower()
    # the recorded scene (base64 msgpack): every target (picks, places, the depot last), the
    # flange path and the collision layer
    scene = b"".join(base64.b64decode(blob)
                     for blob in re.findall(r"base64,([A-Za-z0-9+/=]+)", text))
    for name in ("000_pick", "001_place", "002_pick", "003_place", "004_depot", "/path",
                 "collision"):
        assert name.encode() in scene, name


def test_plan_cli_failures_write_nothing(tmp_path, capsys):
    objects = tmp_path / "objects.yaml"
    objects.write_text("objects:\n  - {pick: [0.5, 0.1, 0.3], place: [0.4, 0.2, 0.4]}\n"
                       "  - {pick: [1.9, 0.1, 0.3], place: [0.4, 0.2, 0.4]}\n")
    out = tmp_path / "plan.npz"
    plan = ["plan", "--robot", "panda", "--objects", objects, "--out", out]
    code, err = _main([*plan, "--executor", "jac-ik"], capsys)
    assert code == 2 and "object 1 pick" in err and not out.exists()
    objects.write_text("objects:\n  - {pick: [0.5, 0.1, 0.3], place: [0.4, 0.2, 0.4]}\n")
    code, err = _main([*plan, "--executor", "metric-ik", "--max-steps", "2"], capsys)
    assert code == 1 and "target 0" in err and not out.exists()
    code, err = _main([*plan, "--executor", "metric-ik-sweep", "--w-rel-sweep", "3", "0"], capsys)
    assert code == 2 and "--w-rel-sweep" in err and not out.exists()


def test_plans_carry_a_status(panda):
    layout = random_layout(panda, 2, TABLETOP_BOX, np.random.default_rng(1))
    plan = plan_layout(panda, layout, "euclidean", "multi-ik")
    assert plan.status == "arrived" and plan.meta["failure"] is None
    assert plan.describe_status().startswith("status: arrived (5 legs")
    failed = plan_layout(panda, layout, "euclidean", "metric-ik", ExecutorSettings(max_steps=2),
                         keep_failed=True)
    assert failed.status == "failed" and failed.meta["failure"]["leg"] == 0
    assert failed.meta["failure"]["target"] == f"object {failed.order[0]} pick"
    assert "status: failed at leg 0 (target 0, object" in failed.describe_status()
    with pytest.raises(ExecutionError):
        plan_layout(panda, layout, "euclidean", "metric-ik", ExecutorSettings(max_steps=2))


def test_shortest_layered_path_matches_brute_force():
    import itertools

    from drake_pickplace.execution.ik_based import shortest_layered_path

    rng = np.random.default_rng(0)
    q0 = rng.normal(size=3)
    layers = [rng.normal(size=(k, 3)) for k in (3, 4, 2, 3)]

    def length(path):
        points = [q0, *path]
        return sum(np.linalg.norm(b - a) for a, b in zip(points[:-1], points[1:]))

    best = min(itertools.product(*layers), key=length)
    assert length(shortest_layered_path(q0, layers)) == pytest.approx(length(best))


def test_joint_step_keeps_limits_and_lands_on_the_target(panda):
    step = MetricIkStep(panda)
    dt = step.options.dt
    rng = np.random.default_rng(7)
    q, q_target = panda.random_configurations(2, rng)
    qd = np.zeros_like(q)
    path = [q]
    for _ in range(2000):
        new = step.joint_step(q, qd, q_target)
        assert np.all(np.abs(new) <= panda.velocity_limit + 1e-9)
        assert np.all(np.abs(new - qd) <= panda.acceleration_limit * dt + 1e-9)
        qd, q = new, q + new * dt
        path.append(q)
        if np.array_equal(q, q_target) or np.linalg.norm(q - q_target) < 1e-12:
            break
    path = np.array(path)
    assert np.linalg.norm(path[-1] - q_target) < 1e-9
    assert panda.within_limits(path)
    # straight in joint space from rest: the path is exactly as long as the line
    assert np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)) == pytest.approx(
        np.linalg.norm(q_target - path[0]), rel=1e-9)


def test_line_velocity_stays_on_the_line_inside_the_box():
    from drake_pickplace.execution.metric_ik import line_velocity

    u = np.array([0.6, -0.8, 0.0])
    v = line_velocity(u, 2.0, np.array([-1.0, -0.4, -1.0]), np.ones(3))
    np.testing.assert_allclose(v, 0.5 * u)  # joint 1's lower bound binds: -0.8 s >= -0.4
    v = line_velocity(u, 0.1, -np.ones(3), np.ones(3))
    np.testing.assert_allclose(v, 0.1 * u)  # the speed binds
    # No point of the line in the box (the previous velocity pointed elsewhere): the clip.
    v = line_velocity(u, 1.0, np.array([0.7, -1.0, 0.2]), np.array([1.0, 1.0, 1.0]))
    np.testing.assert_allclose(v, [0.7, -0.8, 0.2])


#: Layouts where metric IK without the stall recovery misses a target: the README demo's depot
#: return on the Panda, and benchmark layouts (seed box, 10 objects, seed 0) that creep along a
#: joint limit or near a singular configuration until the step budget runs out.
NEED_THE_RECOVERY = [("panda", "demo", 20), ("panda", 7, 3), ("ur5e", 5, 19)]


@pytest.mark.slow
@pytest.mark.parametrize("robot_name,layout_index,target", NEED_THE_RECOVERY)
def test_metric_ik_arrives_where_the_recovery_is_needed(robot_name, layout_index, target, request):
    from drake_pickplace.reports.benchmark import benchmark_layout
    from drake_pickplace.tasks import SEED_BOX

    robot = request.getfixturevalue(robot_name)
    if layout_index == "demo":
        layout, settings = random_layout(robot, 10, SEED_BOX, np.random.default_rng(0)), None
    else:
        layout = benchmark_layout(robot, "seed", 10, layout_index, 0)
        settings = ExecutorSettings(seed=layout_index)
    plan = plan_layout(robot, layout, "delan", "metric-ik", settings)  # checks arrival, limits
    error = np.linalg.norm(robot.fk(plan.q[plan.target_index]) - plan.targets, axis=1)
    assert len(plan.targets) == 21 and np.all(error <= 1e-3 + 1e-9)
    assert robot.within_limits(plan.q)
    speed = np.abs(np.diff(plan.q, axis=0)) / np.diff(plan.t)[:, None]
    assert np.all(speed <= robot.velocity_limit * 1.001)
    stats = plan.meta["executor_stats"]
    assert 1 <= stats["recovery_legs"] <= 2 * layout.num_objects + 1
    assert 0 < stats["recovery_steps"] < stats["steps"]


def test_ik_solutions_near_the_base_axis(panda):
    """A reachable point 3.6 cm from the Panda's base axis (in a 50-object benchmark layout):
    the first 24 starts of the executors' seeding find no solution there, the further rounds do;
    without them (``max_start_factor=1``) the target would count as unreachable."""
    from drake_pickplace.ik.solutions import IkSolutions, ik_solutions_for

    x = np.array([0.0175, -0.0318, 0.2628])
    solutions = ik_solutions_for(panda, x, ExecutorSettings())
    assert len(solutions) >= 1
    assert np.all(np.linalg.norm(panda.fk(solutions) - x, axis=1) <= 1e-6)
    assert panda.within_limits(solutions)
    with pytest.raises(ValueError, match="max_start_factor"):
        IkSolutions(panda, max_start_factor=0)


def test_arrival_benchmark_measures_the_chosen_executor(tmp_path):
    import csv

    from drake_pickplace.reports.arrival_benchmark import ArrivalConfig, run_arrival_benchmark

    config = ArrivalConfig(robots=["panda"], layouts=1, objects=1, executor="metric-ik-sweep",
                           workers=1)
    (summary,) = run_arrival_benchmark(config, tmp_path)
    assert summary[4] == 0 and summary[5] == 3  # no failed plan; 3 legs
    with open(tmp_path / "arrival_panda_seed.csv") as f:
        (row,) = csv.DictReader(f)
    assert row["metric-ik-sweep_status"] == "ok" and "metric-ik_status" not in row
    assert float(row["vs_oracle"]) == pytest.approx(
        float(row["metric-ik-sweep_arc_rad"]) / float(row["oracle_arc_rad"]))
    with pytest.raises(ValueError, match="executor"):
        run_arrival_benchmark(ArrivalConfig(robots=["panda"], executor="jac-ik"), tmp_path)


def _main(argv, capsys) -> tuple[int, str]:
    """``drake-pickplace ARGV`` in process: (exit code, stderr)."""
    from drake_pickplace.cli import main

    try:
        code = main([str(a) for a in argv])
    except SystemExit as e:
        code = e.code
    return code, capsys.readouterr().err
