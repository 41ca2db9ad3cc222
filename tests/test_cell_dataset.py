"""Collision-free arc-length ground truth in a work cell (``dataset --cell``)."""

import json

import numpy as np
import pytest

#: A 40 cm wall between two points on either side of it.
WALL_CELL = """robot: panda
table: {box: [1.4, 1.6, 0.04], xyz: [0.35, 0, -0.02]}
obstacles:
  - {box: [0.3, 0.04, 0.4], xyz: [0.45, 0.0, 0.2]}
objects:
  - box: [0.04, 0.04, 0.08]
    pick: {xyz: [0.45, -0.3, 0.04]}
    place: {xyz: [0.45, 0.3, 0.04]}
"""


def _check_paths(cell, data: dict) -> None:
    """Every solved pair's stored path: collision-free by a fresh model's audit (every 0.01 rad
    per joint), its ends at the pair's positions within 1 mm with the hand down, its length the
    stored arc length, never shorter than the obstacle-free one."""
    from drake_base.paths import path_length
    from drake_pickplace.cell_collisions import CellCollisionModel
    from drake_pickplace.ik.grasps import tcp_pose

    model = CellCollisionModel(cell)
    model.set_fixed_only()
    for k in np.flatnonzero(data["success"]):
        path = data["path"][k]
        assert model.audit(path).collision_free, f"pair {k} collides"
        assert model.robot.within_limits(path)
        for q, x in ((path[0], data["x_start"][k]), (path[-1], data["x_goal"][k])):
            X = tcp_pose(model.robot, q)
            assert np.linalg.norm(X[:3, 3] - x) <= 1e-3
            assert X[2, 2] <= -np.cos(1e-2)  # the hand's axis within 0.01 rad of down
        np.testing.assert_allclose(path[0], data["q_start"][k])
        np.testing.assert_allclose(path[-1], data["q_goal"][k])
        assert path_length(path) == pytest.approx(data["arc_length"][k], rel=1e-9)
        assert data["arc_length"][k] >= data["free_arc_length"][k] - 1e-6


def test_the_shortest_path_over_a_wall_is_collision_free_and_longer_than_free_space(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.ground_truth.cell_dataset import CellArcLengthSolver

    path = tmp_path / "wall.yaml"
    path.write_text(WALL_CELL)
    cell = load_cell(path)
    solver = CellArcLengthSolver(cell, starts=2, ik_seeds=32)
    x_a, x_b = np.array([0.45, -0.2, 0.12]), np.array([0.45, 0.2, 0.12])
    result = solver.solve_pair(x_a, x_b)
    assert result.success, result.status
    # the free-space straight line sweeps the hand through the wall: the path goes over it
    assert result.arc_length > 1.5 * result.free_arc_length
    data = {name: np.asarray(value)[None] for name, value in (
        ("path", result.path), ("x_start", x_a), ("x_goal", x_b), ("q_start", result.q_start),
        ("q_goal", result.q_goal), ("arc_length", result.arc_length),
        ("free_arc_length", result.free_arc_length), ("success", result.success))}
    _check_paths(cell, data)
    # inside the wall there is no hand-down configuration: the point counts as unreachable
    inside = solver.solve_pair([0.45, 0.0, 0.2], x_b)
    assert not inside.success and inside.unreachable == (True, False)


def test_dataset_command_writes_a_cells_paths(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.cli import main
    from drake_pickplace.ground_truth.dataset import load_dataset

    out = tmp_path / "posts.npz"
    assert main(["dataset", "--cell", "panda_posts", "--pairs", "3", "--chunk-size", "2",
                 "--starts", "2", "--ik-seeds", "32", "--out", str(out), "--workers", "1"]) == 0
    data, meta = load_dataset(out)
    assert not (tmp_path / "posts.npz.parts").exists()
    assert data["path"].shape == (3, meta["path_knots"], 7)
    assert meta["robot"] == "panda" and meta["cell"] == "panda_posts"
    assert meta["solved_pairs"] == int(data["success"].sum()) >= 2
    assert meta["pairs_per_s_per_core"] > 0
    box = np.array(meta["box_bounds"])
    assert np.all(data["x_start"] >= box[0]) and np.all(data["x_start"] <= box[1])
    _check_paths(load_cell("panda_posts"), data)
    json.dumps(meta)  # the metadata stays plain JSON


@pytest.mark.parametrize("argv, message", [
    (["--cell", "no_such_cell"], "unknown cell 'no_such_cell'"),
    (["--cell", "panda_posts", "--robot", "ur5e"], "differs from cell 'panda_posts'"),
    (["--cell", "panda_posts", "--box", "tabletop"], "--box tabletop does not apply"),
    ([], "--robot is required"),
])
def test_dataset_cell_flags_are_checked_first(tmp_path, capsys, argv, message):
    from drake_pickplace.cli import main

    out = tmp_path / "d.npz"
    with pytest.raises(SystemExit):
        main(["dataset", *argv, "--pairs", "2", "--out", str(out)])
    assert message in capsys.readouterr().err
    assert not out.exists() and not (tmp_path / "d.npz.parts").exists()
