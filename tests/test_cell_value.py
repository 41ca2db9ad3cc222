"""A work cell's own learned value: trained on a cell's dataset, found as the cell's network
(never as the robot's obstacle-free one), evaluated by ``value --cell`` and ``get_cell_cost``,
queried at flange positions by the cell planner."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from drake_base.atomic_io import save_npz
from drake_pickplace.learning.checkpoints import (
    CHECKPOINTS_ENV,
    USER_MODELS_ENV,
    find_cell_network,
    network_cell,
    network_identity,
    use_network,
)
from drake_pickplace.learning.training import TrainConfig, train_to_checkpoint
from drake_pickplace.learning.value_functions import (
    ShiftedCost,
    flange_to_tcp_shift,
    get_cell_cost,
    get_cost,
)

CELL = "panda_open_table"


def _dataset(path, cell: str | None = CELL, pairs: int = 200, seed: int = 0):
    """A small dataset in the cell's format (labels: a smooth stand-in for arc lengths)."""
    rng = np.random.default_rng(seed)
    x_start = rng.uniform([0.3, -0.4, 0.05], [0.65, 0.4, 0.3], (pairs, 3))
    x_goal = rng.uniform([0.3, -0.4, 0.05], [0.65, 0.4, 0.3], (pairs, 3))
    meta = {"robot": "panda", "box": "seed", "pairs": pairs}
    if cell is not None:
        meta["cell"] = cell
    save_npz(path, x_start=x_start, x_goal=x_goal,
             arc_length=2.0 * np.linalg.norm(x_start - x_goal, axis=1) + 0.05,
             success=np.ones(pairs, bool), status=np.array(["solved"] * pairs),
             meta=np.array(json.dumps(meta)))
    return path


def _run(*args):
    return subprocess.run([sys.executable, "-m", "drake_pickplace", *map(str, args)],
                          capture_output=True, text=True)


@pytest.fixture(scope="module")
def cell_network(tmp_path_factory):
    """A cell DeLaN trained by the command, in a user models folder."""
    folder = tmp_path_factory.mktemp("models")
    data = _dataset(folder / "data.npz")
    out = folder / f"{CELL}_delan.pt"
    done = _run("train", "--cell", CELL, "--data", data, "--model", "delan", "--epochs", 3,
                "--threads", 1, "--out", out)
    assert done.returncode == 0, done.stderr
    return out


def test_the_cell_network_records_its_cell_and_is_found_only_as_the_cells(
        cell_network, monkeypatch):
    assert network_cell(cell_network) == CELL
    assert network_identity(cell_network) == ("panda", "delan")
    monkeypatch.setenv(USER_MODELS_ENV, str(cell_network.parent))
    assert find_cell_network(CELL, "delan") == cell_network
    assert find_cell_network("panda_two_bins", "delan") != cell_network
    # given on a command line, it is the cell's network, never the robot's obstacle-free one
    monkeypatch.delenv(USER_MODELS_ENV)
    monkeypatch.setenv(CHECKPOINTS_ENV, "")  # use_network's registration ends with the test
    use_network(cell_network, "panda", "delan")
    assert find_cell_network(CELL, "delan") == cell_network.resolve()
    assert get_cost("panda", "delan").meta.get("cell") is None
    assert get_cell_cost(CELL).meta["cell"] == CELL


def test_a_network_of_another_cell_or_none_is_refused(cell_network):
    with pytest.raises(ValueError, match="without a cell"):
        get_cost("panda", "delan", checkpoint=_shipped("panda"), cell=CELL)
    with pytest.raises(ValueError, match=f"on the cell {CELL!r}, not on 'panda_two_bins'"):
        get_cost("panda", "delan", checkpoint=cell_network, cell="panda_two_bins")
    with pytest.raises(ValueError, match="no per-cell variant"):
        get_cost("panda", "euclidean", cell=CELL)


def _shipped(robot):
    from drake_pickplace.learning.checkpoints import shipped_checkpoint

    return shipped_checkpoint(robot, "delan")


def test_value_cell_cli_evaluates_the_cells_network(cell_network, tmp_path):
    query = tmp_path / "q.npz"
    rng = np.random.default_rng(1)
    np.savez(query, x_start=rng.uniform(0.3, 0.5, (5, 3)), x_goal=rng.uniform(0.3, 0.5, (5, 3)))
    out = tmp_path / "v.npz"
    done = _run("value", "--cell", CELL, "--model", "delan", "--query", query, "--out", out,
                "--models-dir", cell_network.parent)
    assert done.returncode == 0, done.stderr
    with np.load(out) as f, np.load(query) as q:
        expected = get_cost("panda", "delan", checkpoint=cell_network).arc_length(
            q["x_start"], q["x_goal"])
        np.testing.assert_allclose(f["value"], expected, rtol=1e-6)
        assert not np.allclose(f["value"], get_cost("panda", "delan").arc_length(
            q["x_start"], q["x_goal"]))
    # a cell network without --cell, the robot's network with it, a cell of another robot
    bad = _run("value", "--robot", "panda", "--model", "delan", "--query", query, "--out", out,
               "--checkpoint", cell_network)
    assert bad.returncode == 2 and f"give --cell {CELL}" in bad.stderr
    bad = _run("value", "--cell", CELL, "--model", "delan", "--query", query, "--out", out,
               "--checkpoint", _shipped("panda"))
    assert bad.returncode == 2 and "an obstacle-free network" in bad.stderr
    bad = _run("value", "--cell", CELL, "--robot", "ur5e", "--model", "delan", "--query", query,
               "--out", out)
    assert bad.returncode == 2 and "is panda's" in bad.stderr


def test_train_cell_refuses_datasets_of_another_cell_or_none(tmp_path):
    free = _dataset(tmp_path / "free.npz", cell=None)
    other = _dataset(tmp_path / "other.npz", cell="panda_two_bins")
    config = TrainConfig(model="delan", max_epochs=1)
    with pytest.raises(ValueError, match="obstacle-free"):
        train_to_checkpoint("panda", [free], config, tmp_path / "a.pt", "", cell=CELL)
    with pytest.raises(ValueError, match="of the cell 'panda_two_bins'"):
        train_to_checkpoint("panda", [other], config, tmp_path / "a.pt", "", cell=CELL)
    with pytest.raises(ValueError, match="differ in cell"):
        train_to_checkpoint("panda", [free, other], config, tmp_path / "a.pt", "")
    assert not (tmp_path / "a.pt").exists()
    bad = _run("train", "--model", "delan", "--data", free, "--out", tmp_path / "a.pt")
    assert bad.returncode == 2 and "--robot or --cell" in bad.stderr


def test_a_shifted_cost_is_the_cost_at_the_tool_centre_point(cell_network):
    from drake_base.robots import get_robot
    from drake_pickplace.execution.cell_planning import flange_position
    from drake_pickplace.ik.grasps import grasp_pose

    robot = get_robot("panda")
    X_WO = np.eye(4)
    X_WO[:3, 3] = [0.5, 0.1, 0.2]
    X_WT = grasp_pose(X_WO)
    shift = flange_to_tcp_shift(robot)
    np.testing.assert_allclose(flange_position(robot, X_WT) + shift, X_WT[:3, 3], atol=1e-12)
    cost = get_cost("panda", "delan", checkpoint=cell_network)
    shifted = ShiftedCost(cost, shift)
    a, b = np.array([[0.5, 0.1, 0.4]]), np.array([[0.4, -0.2, 0.35]])
    np.testing.assert_allclose(shifted.arc_length(a, b), cost.arc_length(a + shift, b + shift))
    points = np.vstack([a, b, [[0.6, 0.0, 0.3]]])
    np.testing.assert_allclose(shifted.cost_matrix(points), cost.cost_matrix(points + shift))
    np.testing.assert_allclose(shifted.metric(a[0], b[0]), cost.metric(a[0] + shift,
                                                                       b[0] + shift))


def test_init_fine_tunes_from_a_checkpoint_and_checks_it(cell_network, tmp_path):
    from drake_pickplace.learning.checkpoints import load_checkpoint

    data = _dataset(tmp_path / "data.npz", seed=2)
    config = TrainConfig(model="delan", max_epochs=1, learning_rate=1e-9, init=str(cell_network))
    out = tmp_path / "tuned.pt"
    train_to_checkpoint("panda", [data], config, out, "", cell=CELL)
    tuned, meta = load_checkpoint(out)
    start, start_meta = load_checkpoint(cell_network)
    assert meta["model_kwargs"] == start_meta["model_kwargs"]
    # a vanishing learning rate: the weights it started from (the input scaling is refitted)
    for name, value in start.state_dict().items():
        if not name.startswith("normalizer"):
            np.testing.assert_allclose(tuned.state_dict()[name], value, atol=1e-6)
    with pytest.raises(ValueError, match="--init: .*holds a 'delan' model, not 'mlp'"):
        train_to_checkpoint("panda", [data], TrainConfig(model="mlp", init=str(cell_network)),
                            out, "")
    with pytest.raises(ValueError, match="--init: .*trained for robot 'panda', not 'ur5e'"):
        train_to_checkpoint("ur5e", [data], TrainConfig(model="delan", init=str(cell_network)),
                            out, "")


def _cells_with_networks():
    from drake_pickplace.cells import shipped_cells
    from drake_pickplace.learning.checkpoints import MODELS_DIR

    return [c for c in shipped_cells()
            if (MODELS_DIR / "value_functions" / "cells" / f"{c}_delan.pt").is_file()]


@pytest.mark.parametrize("cell", _cells_with_networks())
def test_shipped_cell_networks_reach_their_errors_and_beat_the_obstacle_free_ones(cell):
    from drake_base.robots import get_robot
    from drake_pickplace.ground_truth.dataset import load_datasets
    from drake_pickplace.learning.training import errors, solved_pairs, split_indices

    costs = {kind: get_cell_cost(cell, kind) for kind in ("delan", "mlp")}
    measured = {}
    for kind, cost in costs.items():
        assert cost.meta["cell"] == cell
        data, metas = load_datasets(cost.meta["training"]["data"])
        assert {m["cell"] for m in metas} == {cell}
        x_i, x_j, arc = solved_pairs(data)
        test = split_indices(len(arc))["test"]
        measured[kind] = errors(cost.model, x_i[test], x_j[test], arc[test])
        for key in ("mse", "median_relative"):
            assert measured[kind][key] == pytest.approx(cost.meta["metrics"]["test"][key],
                                                        rel=1e-3)
    assert measured["delan"]["mse"] < measured["mlp"]["mse"]
    robot = get_robot(costs["delan"].meta["robot"])
    free = ShiftedCost(get_cost(robot.name, "delan"), -flange_to_tcp_shift(robot))
    pred = free.arc_length(x_i[test], x_j[test])
    free_median = float(np.median(np.abs(pred - arc[test]) / arc[test]))
    assert measured["delan"]["median_relative"] < free_median / 2


def test_a_random_layout_of_a_cell_uses_the_cells_own_value():
    from drake_pickplace.cell_layouts import CellLayouts
    from drake_pickplace.cells import load_cell

    base = load_cell(CELL)
    drawn = CellLayouts(base).layout(4, [0, 4, 0])
    assert drawn.name != CELL and drawn.value_cell == CELL and base.value_cell == CELL
    assert get_cell_cost(drawn).meta["cell"] == CELL


def test_benchmark_rows_name_where_the_cells_value_is_used():
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner
    from drake_pickplace.reports.cell_benchmark import cell_benchmark_rows, row_executor

    assert row_executor("metric-ik") == ("metric-ik", "none")
    assert row_executor("metric-ik/cell-order") == ("metric-ik", "order")
    assert row_executor("metric-ik/cell-order-metric") == ("metric-ik", "order-metric")
    assert row_executor("value-ik/cell-order") == ("value-ik", "order")
    assert all(row_executor(row) for row in cell_benchmark_rows())
    with pytest.raises(ValueError, match="only metric IK"):
        row_executor("jac-ik/cell-order-metric")
    with pytest.raises(ValueError, match="unknown 'metric-ik/cell-metric'"):
        row_executor("metric-ik/cell-metric")
    with pytest.raises(ValueError, match="unknown cell_value 'metric'"):
        CellPlanner(load_cell(CELL), "metric-ik", cell_value="metric")
