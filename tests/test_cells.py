"""Work cells: the cell files, the gripper on the flange, the collision model and its audit."""

import numpy as np
import pytest

from drake_base.config import ConfigError
from drake_pickplace.cell_collisions import AUDIT_STEP, CellCollisionModel, densify
from drake_pickplace.cells import load_cell, shipped_cells
from drake_pickplace.ik.grasps import above, grasp_pose, tcp_configuration, tcp_pose

CELL = """robot: panda
table: {box: [1.4, 1.6, 0.04], xyz: [0.35, 0, -0.02]}
obstacles:
  - {box: [0.1, 0.1, 0.3], xyz: [0.5, 0.0, 0.15]}
objects:
  - box: [0.04, 0.04, 0.08]
    pick: {xyz: [0.45, -0.3, 0.04]}
    place: {xyz: [0.45, 0.3, 0.04], yaw_deg: 90}
"""


def _write(tmp_path, text, name="cell.yaml"):
    path = tmp_path / name
    path.write_text(text)
    return path


def test_shipped_cells_load_four_per_robot():
    names = shipped_cells()
    for robot in ("panda", "ur5e"):
        mine = [n for n in names if load_cell(n).robot == robot]
        assert len(mine) >= 4
    cell = load_cell("panda_two_bins")
    assert cell.fixed[0].name == "table" and len(cell.fixed) == 9 and len(cell.objects) == 3


@pytest.mark.parametrize("old, new, message", [
    ("robot: panda", "robot: kuka", "robot 'kuka' is not a known robot"),
    ("box: [0.1, 0.1, 0.3]", "cylinder: [0.1, 0.3], box: [0.1, 0.1, 0.3]", "exactly one of"),
    ("box: [0.1, 0.1, 0.3]", "box: [0.1, -0.1, 0.3]", r"obstacles\[0\].box must be positive"),
    ("pick: {xyz: [0.45, -0.3, 0.04]}", "pick: {xyz: [0.45, -0.3]}",
     r"objects\[0\].pick.xyz"),
    ("objects:", "start_q: [0, 0, 0]\nobjects:", "start_q must be 7"),
    ("obstacles:", "obstacle:", "obstacle"),
])
def test_cell_file_errors_name_the_file_and_the_key(tmp_path, old, new, message):
    path = _write(tmp_path, CELL.replace(old, new))
    with pytest.raises(ConfigError, match=message) as info:
        load_cell(path)
    assert str(path) in str(info.value)


@pytest.fixture(scope="module")
def cell_file(tmp_path_factory):
    return _write(tmp_path_factory.mktemp("cell"), CELL)


def test_the_tool_centre_point_reaches_a_top_down_grasp(panda, cell_file):
    """The TCP (between the fingertips) is where IK puts the grasp pose; the hand points
    down."""
    cell = load_cell(cell_file)
    obj = cell.objects[0]
    X_WT = grasp_pose(obj.X_W_pick)
    q = tcp_configuration(panda, X_WT, np.atleast_2d(panda.nominal_q))
    X = tcp_pose(panda, q)
    np.testing.assert_allclose(X[:3, 3], obj.X_W_pick[:3, 3], atol=2e-4)
    np.testing.assert_allclose(X[:3, 2], [0, 0, -1], atol=2e-3)


def test_the_collision_model_sees_the_table_the_obstacles_the_hand_and_the_load(panda,
                                                                               cell_file):
    cell = load_cell(cell_file)
    model = CellCollisionModel(cell)
    assert model.collision_free(cell.start_q)
    obj = cell.objects[0]
    X_WT = grasp_pose(obj.X_W_pick)
    model.set_state(frozenset(), None, absent=0)
    grasp = tcp_configuration(panda, X_WT, np.atleast_2d(panda.nominal_q), model.collision_free)
    assert grasp is not None
    # the hand 1 cm lower puts the fingertips into the table
    low = tcp_configuration(panda, above(X_WT, -0.03), np.atleast_2d(grasp))
    assert low is not None and not model.collision_free(low)
    # held, the object is attached: lifted 10 cm it is free; at the grasp it touches the table
    model.set_state(frozenset(), 0)
    lifted = tcp_configuration(panda, above(X_WT, 0.1), np.atleast_2d(grasp))
    assert model.collision_free(lifted) and not model.collision_free(grasp)
    # standing at its pick (not held), the object is in the way of a hand sent into it
    model.set_state(frozenset(), None)
    assert not model.collision_free(grasp)
    # the obstacle: the TCP at its top face's centre
    X_post = grasp_pose(np.eye(4))
    X_post[:3, 3] = [0.5, 0.0, 0.25]
    into = tcp_configuration(panda, X_post, np.atleast_2d(grasp))
    assert into is not None and not model.collision_free(into)
    assert model.clearance(lifted) > 0 > model.clearance(into)


def test_an_audit_finds_the_collision_on_a_path_and_its_clearance(panda, cell_file):
    cell = load_cell(cell_file)
    model = CellCollisionModel(cell)
    free = cell.start_q
    q_low = free.copy()
    q_low[1] += 1.2  # shoulder down: the arm into the table
    audit = model.audit(np.array([free, q_low]))
    assert not audit.collision_free and audit.first_collision > 0
    assert audit.checked >= int(np.max(np.abs(q_low - free)) / AUDIT_STEP)
    fine = model.audit(np.array([free, free + 0.05]))
    assert fine.collision_free and fine.min_clearance > 0


def test_densify_bounds_the_joint_step():
    path = np.array([[0.0, 0.0], [0.1, -0.05], [0.1, 0.2]])
    dense = densify(path, 0.01)
    assert np.max(np.abs(np.diff(dense, axis=0))) <= 0.01 + 1e-12
    np.testing.assert_allclose(dense[[0, -1]], path[[0, -1]])


@pytest.mark.parametrize("name", ["panda_posts", "ur5e_two_bins"])
def test_shipped_cells_pass_their_check(name):
    from drake_pickplace.make_cells import check_cell

    assert check_cell(load_cell(name)) == []
