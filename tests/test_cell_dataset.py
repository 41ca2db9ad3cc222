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


def test_the_shortest_path_over_a_wall_is_collision_free_and_longer_than_free_space(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.ground_truth.cell_dataset import CellArcLengthSolver, check_paths

    path = tmp_path / "wall.yaml"
    path.write_text(WALL_CELL)
    cell = load_cell(path)
    solver = CellArcLengthSolver(cell, starts=2, ik_seeds=32)
    x_a, x_b = np.array([0.45, -0.2, 0.12]), np.array([0.45, 0.2, 0.12])
    result = solver.solve_pair(x_a, x_b)
    assert result.success, result.status
    # the free-space straight line sweeps the hand through the wall: the path goes over it
    assert result.arc_length > 1.5 * result.free_arc_length
    assert result.path.shape == (solver.knots, 7)
    data = {name: np.asarray(value)[None] for name, value in (
        ("path", result.path), ("x_start", x_a), ("x_goal", x_b), ("q_start", result.q_start),
        ("q_goal", result.q_goal), ("arc_length", result.arc_length),
        ("free_arc_length", result.free_arc_length), ("success", result.success))}
    assert check_paths(cell, data) == []
    # the checks catch a path through the wall and a path that ends elsewhere
    bad = dict(data, path=np.array([[result.q_start] * 16 + [result.q_goal] * 16]))
    assert "collides" in check_paths(cell, bad)[0]
    bad = dict(data, x_goal=(x_b + [0.0, 0.0, 0.01])[None])
    assert "goal is off its position" in check_paths(cell, bad)[0]
    # inside the wall there is no hand-down configuration: the point counts as unreachable
    inside = solver.solve_pair([0.45, 0.0, 0.2], x_b)
    assert not inside.success and inside.unreachable == (True, False)


def test_dataset_command_writes_a_cells_paths(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.cli import main
    from drake_pickplace.ground_truth.cell_dataset import check_paths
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
    assert check_paths(load_cell("panda_posts"), data) == []
    assert np.all(data["arc_length"][data["success"]]
                  >= data["free_arc_length"][data["success"]] - 1e-6)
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


def test_the_lazy_roadmap_goes_around_a_wall_and_depends_on_its_seed_alone(tmp_path):
    from drake_pickplace.cell_collisions import CellCollisionModel
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.roadmap import LazyRoadmap
    from drake_pickplace.ground_truth.cell_dataset import CellArcLengthSolver

    path = tmp_path / "wall.yaml"
    path.write_text(WALL_CELL)
    cell = load_cell(path)
    solver = CellArcLengthSolver(cell, starts=1, ik_seeds=32)
    q_a, q_b = (solver.branches(np.array(x))[0] for x in ([0.45, -0.2, 0.12],
                                                          [0.45, 0.2, 0.12]))
    model = CellCollisionModel(cell)
    model.set_fixed_only()
    assert not model.edge_free(q_a, q_b)
    roadmap = LazyRoadmap(model, nodes=300, seed=3)
    route = roadmap.path(q_a, q_b)
    assert route is not None and len(route) > 2
    np.testing.assert_array_equal(route[[0, -1]], [q_a, q_b])
    assert model.audit(route).collision_free
    # the edges it checked are kept, and change nothing: a fresh roadmap of the same seed
    # answers the same, the reversed query takes the same route back
    assert roadmap._checked
    np.testing.assert_array_equal(LazyRoadmap(model, nodes=300, seed=3).path(q_a, q_b), route)
    np.testing.assert_array_equal(roadmap.path(q_b, q_a), route[::-1])
    # a free straight edge is the path
    np.testing.assert_array_equal(roadmap.path(q_a, q_a + 0.01), [q_a, q_a + 0.01])


@pytest.mark.parametrize("robot_name", ["panda", "ur5e"])
def test_branches_differ_as_arm_postures_not_by_the_hands_roll(robot_name):
    from drake_base.robots import get_robot
    from drake_pickplace.cells import load_cell
    from drake_pickplace.ground_truth.cell_dataset import BRANCH_SEPARATION, CellArcLengthSolver
    from drake_pickplace.ik.grasps import hand_down_error, tool_roll_joints

    robot = get_robot(robot_name)
    roll = tool_roll_joints(robot)
    # the wrist's last joint alone turns the hand about its axis
    assert roll.tolist() == [False] * (robot.num_positions - 1) + [True]
    solver = CellArcLengthSolver(load_cell(f"{robot_name}_open_table"), starts=8, ik_seeds=64)
    x = np.array([0.5, 0.1, 0.15])
    found = solver.branches(x)
    assert len(found) >= 2
    q = found[0]
    # another yaw of the same posture, or a 2 pi turn of a joint, is the same branch
    yawed = q.copy()
    yawed[-1] += 1.2 if yawed[-1] + 1.2 <= robot.position_upper[-1] else -1.2
    assert np.allclose(hand_down_error(robot, yawed, x), hand_down_error(robot, q, x),
                       atol=1e-9)
    assert solver.branch_distance(yawed, q) == 0.0
    turned = q.copy()
    turned[0] += 2 * np.pi if turned[0] + 2 * np.pi <= robot.position_upper[0] else -2 * np.pi
    if robot.within_limits(turned):
        assert solver.branch_distance(turned, q) == pytest.approx(0.0, abs=1e-12)
    # the branches found are that far apart as postures
    for i in range(len(found)):
        for j in range(i):
            assert solver.branch_distance(found[i], found[j]) >= BRANCH_SEPARATION


def test_a_cell_dataset_samples_eight_branches_per_end_unless_told():
    from drake_pickplace.ground_truth.dataset import CELL_STARTS, FREE_STARTS, DatasetConfig

    assert (CELL_STARTS, FREE_STARTS) == (8, 4)
    assert DatasetConfig("panda", 2, cell="panda_open_table").starts == CELL_STARTS
    assert DatasetConfig("panda", 2).starts == FREE_STARTS
    assert DatasetConfig("panda", 2, cell="panda_open_table", starts=3).starts == 3
