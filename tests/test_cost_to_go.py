"""Cost-to-go ground truth and network, the value-ik executor and controller, value order."""

import json

import numpy as np
import pytest
import torch

from drake_pickplace.execution.legs import ExecutorSettings
from drake_pickplace.ground_truth.cost_to_go_dataset import (
    CostToGoConfig,
    CostToGoWriter,
    load_cost_to_go_dataset,
)
from drake_pickplace.ik.joint_space import rank_candidates
from drake_pickplace.ik.refine import CostToGoSolver
from drake_pickplace.learning.cost_to_go import (
    CostToGoTrainConfig,
    get_cost_to_go,
    load_cost_to_go,
    save_cost_to_go,
    train_cost_to_go,
)
from drake_pickplace.sequencing.value_order import (
    chain_targets,
    improve_order,
    neighbours,
    order_score,
)
from drake_pickplace.tasks import TaskBox

NEAR_BOX = TaskBox("near", (0.35, -0.2, 0.3), (0.55, 0.2, 0.5))


def test_rank_candidates_uses_the_nearest_equivalent():
    lower, upper = np.full(2, -2 * np.pi), np.full(2, 2 * np.pi)
    candidates = np.array([[3.0, 0.0], [0.5, 0.5]])
    ranked, distance = rank_candidates(candidates, np.array([-3.0, 0.0]), lower, upper)
    np.testing.assert_allclose(ranked[0], [3.0 - 2 * np.pi, 0.0])
    assert distance[0] == pytest.approx(abs(-3.0 - (3.0 - 2 * np.pi)))
    assert np.all(np.diff(distance) >= 0)


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
def test_solution_is_the_nearest_point_of_the_target_manifold(robot_name, request):
    robot = request.getfixturevalue(robot_name)
    solver = CostToGoSolver(robot, ik_starts=12)
    rng = np.random.default_rng(3)
    x = NEAR_BOX.sample(1, rng)[0]
    candidates = solver.candidates(x)
    for q in robot.random_configurations(3, rng):
        value, q_star, ok = solver.solve(q, x, candidates)
        assert ok and robot.within_limits(q_star)
        assert np.linalg.norm(robot.fk(q_star) - x) < 1e-6
        assert value == pytest.approx(np.linalg.norm(q_star - q))
        assert value <= rank_candidates(candidates, q, robot.position_lower,
                                        robot.position_upper)[1][0] + 1e-12
        # First-order optimality away from the limits: q - q* lies in the row space of J(q*).
        inside = np.all((q_star > robot.position_lower + 1e-4)
                        & (q_star < robot.position_upper - 1e-4))
        if inside:
            _, J = robot.fk_jacobian(q_star)
            residual = (q - q_star) - np.linalg.pinv(J) @ J @ (q - q_star)
            assert np.linalg.norm(residual) < 1e-4 * max(1.0, value)


def test_dataset_resumes_refuses_other_settings_and_merges(tmp_path):
    config = CostToGoConfig(robot="ur5e", samples=6, configurations_per_target=3, ik_starts=6,
                            chunk_size=3)
    out = tmp_path / "ctg.npz"
    writer = CostToGoWriter(config, out)
    writer._prepare_parts()
    from drake_pickplace.ground_truth.cost_to_go_dataset import _run_chunk

    _run_chunk(config, 0, str(writer.chunk_path(0)))
    first = dict(np.load(writer.chunk_path(0)))
    assert writer.pending() == [1]
    with pytest.raises(ValueError, match="other settings"):
        CostToGoWriter(CostToGoConfig(robot="ur5e", samples=6, chunk_size=2), out).run(1)
    writer.run(workers=1)
    data, meta = load_cost_to_go_dataset(out)
    assert not writer.parts.exists() and meta["solved"] == 6 == len(data["value"])
    np.testing.assert_array_equal(data["q"][:3], first["q"])  # the finished chunk was kept
    np.testing.assert_allclose(np.linalg.norm(data["q_star"] - data["q"], axis=1), data["value"])
    with pytest.raises(ValueError, match="must end in .npz"):
        CostToGoWriter(config, tmp_path / "x.txt")
    with pytest.raises(ValueError, match="unknown robot"):
        CostToGoWriter(CostToGoConfig(robot="nope", samples=1), out)


@pytest.mark.slow
def test_cost_to_go_dataset_on_dask_matches_local(tmp_path):
    """The dataset command's engines, through ``main``: the same rows on a dask cluster."""
    pytest.importorskip("dask.distributed")
    from drake_pickplace.cli import main

    common = ["cost-to-go-dataset", "--robot", "ur5e", "--samples", "4",
              "--configurations-per-target", "2", "--ik-starts", "6", "--chunk-size", "2"]
    assert main([*common, "--out", str(tmp_path / "local.npz"), "--workers", "1"]) == 0
    assert main([*common, "--out", str(tmp_path / "dask.npz"), "--workers", "2",
                 "--engine", "dask"]) == 0
    local, local_meta = load_cost_to_go_dataset(tmp_path / "local.npz")
    dask, dask_meta = load_cost_to_go_dataset(tmp_path / "dask.npz")
    for name in ("q", "x", "value", "q_star", "success"):
        np.testing.assert_array_equal(dask[name], local[name])
    assert dask_meta["sampled_targets"] == local_meta["sampled_targets"] >= 2
    assert dask_meta["solved"] == 4


def test_training_is_deterministic_and_numpy_matches_torch(tmp_path):
    rng = np.random.default_rng(0)
    q = rng.uniform(-2, 2, (200, 6))
    x = rng.uniform(-1, 1, (200, 3))
    q_star = q + 0.3 * np.sin(q) + 0.1 * x[:, :1]
    data = {"q": q, "x": x, "q_star": q_star, "value": np.linalg.norm(q_star - q, axis=1),
            "success": np.ones(200, bool), "near_ik": np.zeros(200, bool)}
    config = CostToGoTrainConfig(hidden=16, layers=2, max_epochs=3, patience=None)
    a, metrics = train_cost_to_go(data, "ur5e", config, heldout=data, progress=False)
    b, _ = train_cost_to_go(data, "ur5e", config, progress=False)
    np.testing.assert_array_equal(a.predict(q, x)[0], b.predict(q, x)[0])
    assert {"train", "validation", "heldout"} <= set(metrics)
    from drake_base.robots import get_robot
    from drake_pickplace.learning.cost_to_go import kinematic_features

    k = kinematic_features(get_robot("ur5e"), q[:5], x[:5])
    with torch.inference_mode():
        value, delta = a.model(*(torch.as_tensor(v, dtype=torch.float32)
                                 for v in (q[:5], x[:5], k)))
    v_np, q_np = a.predict(q[:5], x[:5])
    np.testing.assert_allclose(v_np, value.numpy(), rtol=1e-4, atol=1e-5)
    np.testing.assert_allclose(q_np - q[:5], delta.numpy(), rtol=1e-4, atol=1e-5)
    path = tmp_path / "c.pt"
    save_cost_to_go(path, a, {"command": "test"})
    np.testing.assert_array_equal(load_cost_to_go(path, "ur5e").predict(q, x)[1],
                                  a.predict(q, x)[1])
    with pytest.raises(ValueError, match="trained for robot"):
        load_cost_to_go(path, "panda")
    (tmp_path / "bad.pt").write_bytes(b"nope")
    with pytest.raises(ValueError, match="damaged"):
        load_cost_to_go(tmp_path / "bad.pt")


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
def test_shipped_network_reproduces_its_heldout_metrics(robot_name):
    from drake_base.packages import MODELS_DIR

    cost = get_cost_to_go(robot_name)
    heldout = cost.meta["metrics"]["heldout"]
    data, _ = load_cost_to_go_dataset(
        MODELS_DIR / "datasets" / f"{robot_name}_cost_to_go_heldout.npz")
    value, _ = cost.predict(data["q"], data["x"])
    rel = np.abs(value - data["value"]) / data["value"]
    assert np.median(rel) == pytest.approx(heldout["median_relative"], rel=1e-3)
    assert np.median(rel) < 0.15  # a regression bound (the corrected V below meets 0.03)


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
def test_value_ik_legs_reach_within_limits(robot_name, request):
    from drake_pickplace.execution.value_ik import value_ik

    robot = request.getfixturevalue(robot_name)
    settings = ExecutorSettings()
    targets = NEAR_BOX.sample(3, np.random.default_rng(1))
    legs = value_ik(robot, robot.nominal_q, targets, settings)
    q = robot.nominal_q
    for leg, x in zip(legs, targets):
        np.testing.assert_allclose(leg[0], q)
        assert np.linalg.norm(robot.fk(leg[-1]) - x) <= settings.tolerance
        assert robot.within_limits(leg)
        assert np.all(np.abs(np.diff(leg, axis=0)) <= robot.velocity_limit * settings.dt + 1e-9)
        q = leg[-1]
    assert legs.stats["steps"] > 0 and "fallback_legs" in legs.stats


def test_value_ik_controller_step(panda):
    from drake_pickplace.execution.systems import ValueIkController

    system = ValueIkController(panda)
    context = system.CreateDefaultContext()
    q = panda.nominal_q
    goal = panda.fk(q) + np.array([0.1, -0.05, 0.05])
    system.GetInputPort("measured_position").FixValue(context, q)
    system.GetInputPort("goal").FixValue(context, goal)
    np.testing.assert_array_equal(system.GetOutputPort("commanded_velocity").Eval(context), 0.0)
    assert system.leg(context) is None
    qd = system.EvalUniquePeriodicDiscreteUpdate(context).get_vector().CopyToVector()
    leg = system.leg(context)
    held = leg.q_target
    assert not leg.fallback and np.linalg.norm(panda.fk(held) - goal) < 1e-6  # corrected
    np.testing.assert_array_equal(leg.x_goal, goal)
    assert np.all(np.abs(qd) <= panda.acceleration_limit * 0.02 + 1e-9)  # from rest
    direction = (held - q) / np.linalg.norm(held - q)
    # Along the straight line to the solution, even when the acceleration bounds bind.
    assert np.dot(qd / np.linalg.norm(qd), direction) > 1 - 1e-9
    still = system.CreateDefaultContext()
    system.GetInputPort("measured_position").FixValue(still, q)
    system.GetInputPort("goal").FixValue(still, panda.fk(q))  # at the goal: hold still
    qd = system.EvalUniquePeriodicDiscreteUpdate(still).get_vector().CopyToVector()
    np.testing.assert_array_equal(qd, 0.0)
    assert system.leg(still) is None


class _PointCost:
    """A stand-in cost-to-go on 3-D 'configurations': V = distance, q* = the target."""

    def predict(self, q, x):
        x = np.broadcast_to(x, np.shape(q))
        return np.linalg.norm(q - x, axis=-1), np.array(x, float)


def test_value_order_search_is_deterministic_and_never_worse():
    from drake_pickplace.tasks import Layout

    rng = np.random.default_rng(2)
    layout = Layout(np.zeros(3), np.zeros(3), rng.uniform(-1, 1, (6, 3)),
                    rng.uniform(-1, 1, (6, 3)))
    start = list(range(6))
    a = improve_order(_PointCost(), layout, start)
    b = improve_order(_PointCost(), layout, start)
    assert a == b and sorted(a["order"]) == start
    assert a["score"] <= a["start_score"]
    assert a["score"] == pytest.approx(order_score(_PointCost(), layout, a["order"]))
    targets = chain_targets(layout.picks, layout.places, layout.depot, np.array([a["order"]]))
    legs = np.diff(np.vstack([layout.start_q, targets[0]]), axis=0)
    assert a["score"] == pytest.approx(np.linalg.norm(legs, axis=1).sum())
    candidates, first = neighbours([0, 1, 2, 3])
    assert len(candidates) == 4 * 3 + 3 and len({tuple(c) for c in candidates}) <= len(candidates)
    for order, i in zip(candidates, first):
        assert list(order[:i]) == [0, 1, 2, 3][:i] and list(order) != [0, 1, 2, 3]


def test_value_sequencer_plan(tmp_path, ur5e):
    from drake_pickplace.execution.planning import plan_layout
    from drake_pickplace.tasks import random_layout

    layout = random_layout(ur5e, 3, NEAR_BOX, np.random.default_rng(4))
    plan = plan_layout(ur5e, layout, "value", "value-ik")
    assert sorted(plan.order) == [0, 1, 2] and plan.meta["sequencer"] == "value"
    plan.save(tmp_path / "p.npz")
    assert json.loads(str(np.load(tmp_path / "p.npz")["meta"]))["executor"] == "value-ik"


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
def test_lookahead_never_lengthens_its_horizon(robot_name, request):
    from drake_pickplace.execution.value_ik import (
        LookaheadProgram,
        chain_length,
        exact_solution,
        lookahead_solution,
    )

    robot = request.getfixturevalue(robot_name)
    settings = ExecutorSettings()
    cost = get_cost_to_go(robot_name)
    rng = np.random.default_rng(3)
    moved = 0
    for _ in range(4):
        targets = NEAR_BOX.sample(2, rng)
        q = robot.nominal_q
        first, _ = exact_solution(robot, q, targets[0], q, settings)
        second, _ = exact_solution(robot, first, targets[1], first, settings)
        end, changed = lookahead_solution(robot, cost, q, targets, first, settings)
        assert np.linalg.norm(robot.fk(end) - targets[0]) <= 1e-6 and robot.within_limits(end)
        # Over the two legs: never longer than ending at the nearest solution first.
        after, _ = exact_solution(robot, end, targets[1], second, settings)
        assert (chain_length(q, np.array([end, after]))
                <= chain_length(q, np.array([first, second])) + 1e-6)
        moved += changed
    assert moved > 0  # it does move ends on these pairs
    with pytest.raises(ValueError, match="at least 2"):
        LookaheadProgram(robot, 1)


def test_value_ik_lookahead_counts_and_validates(panda):
    from drake_pickplace.execution.value_ik import value_ik

    settings = ExecutorSettings()
    targets = NEAR_BOX.sample(4, np.random.default_rng(2))
    greedy = value_ik(panda, panda.nominal_q, targets, settings, lookahead=0)
    ahead = value_ik(panda, panda.nominal_q, targets, settings, lookahead=1)
    assert greedy.stats["lookahead_legs"] == 0
    assert 0 < ahead.stats["lookahead_legs"] <= len(targets) - 1  # never the last leg
    for legs in (greedy, ahead):
        assert np.linalg.norm(panda.fk(legs[-1][-1]) - targets[-1]) <= settings.tolerance
    with pytest.raises(ValueError, match="lookahead"):
        value_ik(panda, panda.nominal_q, targets, settings, lookahead=-1)


def test_value_ik_controller_looks_ahead_with_next_goal(panda):
    from drake_pickplace.execution.systems import ValueIkController
    from drake_pickplace.execution.value_ik import lookahead_solution

    system = ValueIkController(panda)
    q = panda.nominal_q
    goals = NEAR_BOX.sample(2, np.random.default_rng(5))

    def held(next_goal=None):
        context = system.CreateDefaultContext()
        system.GetInputPort("measured_position").FixValue(context, q)
        system.GetInputPort("goal").FixValue(context, goals[0])
        if next_goal is not None:
            system.GetInputPort("next_goal").FixValue(context, next_goal)
        system.EvalUniquePeriodicDiscreteUpdate(context)
        return system.leg(context)

    alone, ahead = held(), held(goals[1])
    expected, _ = lookahead_solution(panda, get_cost_to_go("panda"), q, goals, alone.q_target,
                                     ExecutorSettings())
    np.testing.assert_allclose(ahead.q_target, expected, atol=1e-9)
    assert ahead.lookahead and not alone.lookahead
    assert np.linalg.norm(ahead.q_target - alone.q_target) > 1e-3  # the next goal moved its end
    assert np.linalg.norm(panda.fk(ahead.q_target) - goals[0]) < 1e-6


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
def test_corrected_value_on_heldout_samples(robot_name, request):
    """value-ik's V (network q* + exact correction) on 40 held-out rows: a median below 0.03
    (measured on 1,000 rows: 0.00% for both robots, ``benchmarks/cost_to_go_heldout.py``)."""
    from drake_base.packages import MODELS_DIR
    from drake_pickplace.execution.value_ik import corrected_value

    robot = request.getfixturevalue(robot_name)
    cost = get_cost_to_go(robot_name)
    data, _ = load_cost_to_go_dataset(
        MODELS_DIR / "datasets" / f"{robot_name}_cost_to_go_heldout.npz")
    rows = np.flatnonzero(data["success"])[:40]
    settings = ExecutorSettings()
    rel = []
    for k in rows:
        value, solution = corrected_value(robot, cost, data["q"][k], data["x"][k], settings)
        assert np.linalg.norm(robot.fk(solution) - data["x"][k]) <= settings.tolerance
        assert robot.within_limits(solution)
        rel.append(abs(value - data["value"][k]) / data["value"][k])
    assert np.median(rel) < 0.03
