"""Plans in a work cell: the velocity dampers, the joint planner, audited cell plans, the CLI."""

import json
import warnings

import numpy as np
import pytest

from drake_pickplace.execution.clearance import SAFETY_DISTANCE, damper_rows
from drake_pickplace.execution.joint_planner import rrt_connect

#: One object carried past a 30 cm post standing between its pick and its place.
POST_CELL = """robot: panda
table: {box: [1.4, 1.6, 0.04], xyz: [0.35, 0, -0.02]}
obstacles:
  - {box: [0.1, 0.1, 0.3], xyz: [0.5, 0.0, 0.15]}
objects:
  - box: [0.04, 0.04, 0.08]
    pick: {xyz: [0.45, -0.3, 0.04]}
    place: {xyz: [0.45, 0.3, 0.04], yaw_deg: 90}
"""


def test_damper_rows_keep_the_nearest_pairs_and_pad_the_rest():
    phi = np.array([0.08, 0.002, 0.03])
    J = np.arange(6.0).reshape(3, 2)
    A, b = damper_rows(phi, J, dt=0.1, max_rows=4, gain=0.5, safety=0.005)
    assert A.shape == (4, 2) and b.shape == (4,)
    np.testing.assert_allclose(A[:3], 0.1 * J[[1, 2, 0]])  # nearest first
    np.testing.assert_allclose(b[:3], -0.5 * (phi[[1, 2, 0]] - 0.005))
    assert b[0] > 0  # inside the safety distance: the step must move away
    assert np.all(A[3] == 0) and b[3] == -np.inf
    A, b = damper_rows(phi, J, dt=0.1, max_rows=2)
    np.testing.assert_allclose(A, 0.1 * J[[1, 2]])
    with pytest.raises(ValueError, match="one row per distance"):
        damper_rows(phi, J[:2], dt=0.1)


def test_collision_aware_metric_ik_step_keeps_its_distance_from_a_floor():
    from drake_base.robots import get_robot
    from drake_pickplace.execution.metric_ik import MetricIkOptions, MetricIkStep, run_leg

    robot = get_robot("panda")
    q0 = robot.nominal_q.copy()
    x0 = robot.fk(q0)
    floor = x0[2] - 0.15
    goal = x0 + np.array([0.1, 0.05, -0.3])  # 15 cm below the floor

    class Floor:
        max_rows = 4

        def __call__(self, q):
            p, J = robot.fk_jacobian(q)
            return np.array([p[2] - floor]), J[2:3]

        def collision_free(self, q):
            return robot.fk(q)[2] >= floor

    def identity(x, x_goal):
        return np.eye(3)

    options = MetricIkOptions(max_steps=300)
    free = run_leg(MetricIkStep(robot, options), identity, q0, goal)
    guarded = run_leg(MetricIkStep(robot, options, Floor()), identity, q0, goal)
    assert free.reached and robot.fk(free.q)[:, 2].min() < floor - 0.1  # it would go through
    heights = robot.fk(guarded.q)[:, 2]
    assert not guarded.reached
    assert heights.min() > floor + SAFETY_DISTANCE - 2e-3  # held at the safety distance
    assert heights[-1] < floor + SAFETY_DISTANCE + 5e-3  # ... and as near it as that allows


def _wall_edge_free(a, b, samples: int = 50) -> bool:
    """A 2-D toy world: a wall at x = 0.5 for |y| < 0.6."""
    s = np.linspace(0.0, 1.0, samples)[:, None]
    points = (1 - s) * a + s * b
    return not np.any((np.abs(points[:, 0] - 0.5) < 0.05) & (np.abs(points[:, 1]) < 0.6))


def test_joint_planner_goes_around_a_wall_deterministically():
    lower, upper = np.array([-1.0, -1.0]), np.array([2.0, 1.0])
    start, goal = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    path = rrt_connect(start, goal, lower, upper, _wall_edge_free, seed=3)
    assert path is not None
    np.testing.assert_array_equal(path[0], start)
    np.testing.assert_array_equal(path[-1], goal)
    assert all(_wall_edge_free(a, b) for a, b in zip(path[:-1], path[1:]))
    assert np.all(np.abs(path[1:-1, 1]) >= 0.55)  # over the end of the wall
    np.testing.assert_array_equal(path, rrt_connect(start, goal, lower, upper,
                                                    _wall_edge_free, seed=3))
    # shortcut: no longer than twice the detour over the wall's end
    assert np.sum(np.linalg.norm(np.diff(path, axis=0), axis=1)) < 2 * 2 * np.hypot(0.5, 0.6)
    boxed = rrt_connect(start, goal, np.array([-1.0, -0.5]), np.array([2.0, 0.5]),
                        _wall_edge_free, max_iterations=200)
    assert boxed is None  # the wall closes the box: no path


@pytest.mark.parametrize("planner", ["rrtconnect", "aorrtc"])
def test_ompl_planners_go_around_the_wall_and_take_a_free_line_straight(planner):
    from drake_pickplace.execution.ompl_planner import ompl_plan

    def point_free(q):
        return not (abs(q[0] - 0.5) < 0.05 and abs(q[1]) < 0.6)

    lower, upper = np.array([-1.0, -1.0]), np.array([2.0, 1.0])
    start, goal = np.array([0.0, 0.0]), np.array([1.0, 0.0])
    path = ompl_plan(planner, start, [goal], lower, upper, point_free, max_checks=20_000)
    assert path is not None
    np.testing.assert_allclose(path[[0, -1]], [start, goal])
    assert all(_wall_edge_free(a, b) for a, b in zip(path[:-1], path[1:]))
    above = np.array([0.0, 0.8])  # the straight motion is free: the line itself
    np.testing.assert_allclose(ompl_plan(planner, above, [above + [1.0, 0.0]], lower, upper,
                                         point_free), [above, above + [1.0, 0.0]])
    with pytest.raises(ValueError, match="unknown OMPL planner"):
        ompl_plan("prm", start, [goal], lower, upper, point_free)


@pytest.mark.slow
def test_cell_plan_carries_an_object_past_a_post_without_collision(tmp_path):
    from drake_pickplace.cell_collisions import CellCollisionModel
    from drake_pickplace.cli import main
    from drake_pickplace.execution.cell_planning import APPROACH_HEIGHT

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    out = tmp_path / "plan.npz"
    assert main(["plan", "--cell", str(path), "--executor", "metric-ik", "--out",
                 str(out)]) == 0
    with np.load(out) as f:
        q, targets, index = f["q"], f["targets"], f["target_index"]
        meta = json.loads(str(f["meta"]))
    assert meta["status"] == "arrived" and meta["collision_aware"]
    assert meta["min_clearance_m"] > 0
    assert all(s["min_clearance_m"] > 0 for s in meta["segments"])
    kinds = [s["kind"] for s in meta["segments"]]
    assert kinds.count("approach") == 2 and kinds.count("retreat") == 2
    # the tool centre point reaches the object's centre at the pick and at the place
    from drake_base.robots import get_robot
    from drake_pickplace.cell_collisions import densify
    from drake_pickplace.cells import load_cell
    from drake_pickplace.ik.grasps import tcp_pose

    cell = load_cell(path)
    robot = get_robot("panda")
    reached = np.array([tcp_pose(robot, q[i])[:3, 3] for i in index])
    np.testing.assert_allclose(reached[:2], [cell.picks[0], cell.places[0]], atol=1e-3)
    np.testing.assert_allclose(targets[:2], reached[:2], atol=1e-9)
    # audited again here, on the retimed samples: while the object is carried clear of the
    # table, the hand and the object never touch the post or the table
    model = CellCollisionModel(cell)
    model.set_state(frozenset(), 0)
    carried = densify(q[index[0]:index[1] + 1], 0.01)
    lifted = [c for c in carried if tcp_pose(robot, c)[2, 3] > cell.picks[0][2] + 0.02]
    assert len(lifted) > 10
    assert all(model.collision_free(c) for c in lifted)
    assert max(tcp_pose(robot, c)[2, 3] for c in lifted) >= APPROACH_HEIGHT
    # the replay's objects: at the pick, carried by the hand, left at the place
    from types import SimpleNamespace

    from drake_pickplace.reports.cell_replay import object_poses

    with np.load(out) as f:
        saved = SimpleNamespace(q=f["q"], target_index=f["target_index"], order=f["order"])
    poses = object_poses(cell, saved)
    np.testing.assert_allclose(poses[0][0], cell.objects[0].X_W_pick)
    np.testing.assert_allclose(poses[-1][0], cell.objects[0].X_W_place)
    middle = (index[0] + index[1]) // 2
    np.testing.assert_allclose(poses[middle][0][:3, 3], tcp_pose(robot, q[middle])[:3, 3],
                               atol=2e-3)


def test_a_baseline_that_collides_fails_its_plan(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    plan = CellPlanner(load_cell(path), "jac-ik").plan()
    assert plan.status == "failed"
    assert "collision on the transit" in plan.meta["failure"]["reason"]
    assert plan.meta["failure"]["target"] == "object 0 place"
    assert "collision" in plan.describe_status()


@pytest.mark.parametrize("executor", ["rrt-connect", "ompl-rrtconnect", "ompl-aorrtc"])
def test_planning_baselines_carry_the_object_past_the_post(tmp_path, executor, monkeypatch):
    """... each query ended by its budget, in work: AORRTC once looped here without a check
    until its 10-minute backstop."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution import ompl_planner
    from drake_pickplace.execution.cell_planning import CellPlanner

    monkeypatch.setattr(ompl_planner, "BACKSTOP_S", 120.0)  # (its queries take 0-5 s here)
    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        plan = CellPlanner(load_cell(path), executor).plan()
    assert not [w for w in caught if "backstop" in str(w.message)]
    assert plan.status == "arrived", plan.meta["failure"]
    assert plan.meta["min_clearance_m"] > 0
    transits = [s for s in plan.meta["segments"] if s["kind"] == "transit"]
    assert len(transits) == 3 and all(s["planned"] for s in transits)


def test_resample_keeps_the_ends_at_equal_arc_length():
    from drake_pickplace.execution.shortest_path import resample

    path = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 2.0]])
    points = resample(path, 7)
    np.testing.assert_allclose(points[[0, -1]], path[[0, -1]])
    np.testing.assert_allclose(np.linalg.norm(np.diff(points, axis=0), axis=1), 0.5)
    np.testing.assert_allclose(resample(path[:1].repeat(2, 0), 3), np.zeros((3, 2)))


def test_the_oracle_carries_past_the_post_shorter_than_the_joint_planner(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    cell = load_cell(path)
    oracle = CellPlanner(cell, "oracle").plan()
    assert oracle.status == "arrived", oracle.meta["failure"]
    assert oracle.meta["collision_aware"] and oracle.meta["min_clearance_m"] > 0
    aligns = [s for s in oracle.meta["segments"] if s["kind"] == "align"]
    assert all(s["arc_length_rad"] == 0 for s in aligns)  # its transits end on the approach
    planned = CellPlanner(cell, "rrt-connect").plan()
    assert oracle.arc_length < planned.arc_length


@pytest.mark.parametrize("argv, message", [
    (["--cell", "panda_open_table", "--robot", "ur5e"], "is panda's"),
    (["--objects", "x.yaml"], "--robot: required with --objects"),
    (["--cell", "no_such_cell"], "unknown cell 'no_such_cell'"),
])
def test_plan_cell_flags_are_checked_first(tmp_path, capsys, argv, message):
    from drake_pickplace.cli import main

    with pytest.raises(SystemExit) as error:
        main(["plan", *argv, "--out", str(tmp_path / "p.npz")])
    assert error.value.code == 2
    assert message in capsys.readouterr().err
    assert not (tmp_path / "p.npz").exists()


def test_random_cell_layouts_stand_free_and_reachable(tmp_path):
    from drake_pickplace.cell_layouts import GAP, CellLayouts, aabb, surfaces
    from drake_pickplace.cells import load_cell

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    cell = load_cell(path)
    assert [s.xyz[2] for s in surfaces(cell)] == pytest.approx([0.0, 0.3])  # table, post top
    layouts = CellLayouts(cell)
    a, b = layouts.layout(3, 5), layouts.layout(3, 5)
    np.testing.assert_array_equal(a.picks, b.picks)  # seeded
    assert a.name == "post_3_5" and len(a.objects) == 3 and len(a.config.objects) == 3
    poses = [X for o in a.objects for X in (o.X_W_pick, o.X_W_place)]
    lower, upper = aabb(cell.fixed[1])  # the post
    for i, X in enumerate(poses):
        centre = X[:3, 3]
        assert centre[2] == pytest.approx(0.04) or centre[2] == pytest.approx(0.34)
        inside = np.all(centre[:2] > lower[:2] - GAP) and np.all(centre[:2] < upper[:2] + GAP)
        assert not inside or centre[2] > upper[2]  # on the post's top, never in it
        for Y in poses[i + 1:]:
            assert np.hypot(*(X[:2, 3] - Y[:2, 3])) > 0.05
    small = POST_CELL.replace("{box: [1.4, 1.6, 0.04], xyz: [0.35, 0, -0.02]}",
                              "{box: [0.2, 0.2, 0.04], xyz: [0.5, -0.3, -0.02]}")
    path.write_text(small)
    with pytest.raises(ValueError, match="found no free, reachable spot"):
        CellLayouts(load_cell(path)).layout(6, 0)


def test_cell_benchmark_tables(tmp_path):
    from drake_pickplace.cli import main

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    out = tmp_path / "bench"
    assert main(["benchmark", "--cells", str(path), "--layouts", "1", "--sizes", "1",
                 "--executors", "jac-ik", "ompl-rrtconnect", "metric-ik", "--workers", "1",
                 "--out-dir", str(out)]) == 0
    import csv

    with open(out / "cells_runs.csv") as f:
        runs = {r["executor"]: r for r in csv.DictReader(f)}
    assert list(runs) == ["jac-ik", "ompl-rrtconnect", "metric-ik"]
    # one object: to its pick, to its place, back to the start
    planner_row = runs["ompl-rrtconnect"]
    assert planner_row["legs"] == "3" and planner_row["legs_own_step"] == "nan"
    assert runs["metric-ik"]["status"] == "arrived" and runs["metric-ik"]["legs"] == "3"
    own = int(runs["metric-ik"]["legs_own_step"])
    assert 0 <= own <= 3
    summary = (out / "cells_summary.md").read_text()
    assert "| post | ompl-rrtconnect | 1 | 1 | 100.0 | 0 |" in summary
    share = f"{100 * own / 3:.1f}"
    metric_row = next(line for line in summary.splitlines() if "| metric-ik |" in line)
    assert f"| {share} |" in metric_row  # legs by its own step
    assert (out / "cells_arrival.png").stat().st_size > 0
    assert not (out / "cell_benchmark.parts").exists()


@pytest.mark.slow
def test_cell_diagram_steers_around_the_post_without_collision(tmp_path):
    from pydrake.systems.analysis import Simulator

    from drake_pickplace import build_cell_metric_ik_diagram, load_cell
    from drake_pickplace.cell_collisions import CellCollisionModel
    from drake_pickplace.execution.cell_planning import CellPlanner, cell_layout

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    cell = load_cell(path)
    planner = CellPlanner(cell, "metric-ik")
    layout = cell_layout(planner.robot, cell)
    q0 = planner.grasp_configurations(cell.objects[0].X_W_pick, cell.start_q, 0.1)[0]
    goal = layout.places[0]  # above the place, the post between
    diagram = build_cell_metric_ik_diagram(cell, goal, q0=q0)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    simulator.AdvanceTo(8.0)
    q_end = diagram.GetOutputPort("q").Eval(context)
    controller = diagram.GetSubsystemByName("controller")
    leg = controller.leg(controller.GetMyContextFromRoot(context))
    path_q = np.array(leg.path)
    model = CellCollisionModel(cell)
    audit = model.audit(path_q)
    assert audit.collision_free and audit.min_clearance > 0
    start_gap = np.linalg.norm(planner.robot.fk(q0) - goal)
    assert np.linalg.norm(planner.robot.fk(q_end) - goal) < 0.5 * start_gap


def test_cell_benchmark_runs_layout_by_layout_across_cells_and_sizes():
    from drake_pickplace.reports.cell_benchmark import job_order

    order = job_order(["a", "b", "c"], (4, 20), 3)
    assert len(order) == len(set(order)) == 18
    first = order[:6]  # every cell at every size before any second layout
    assert {(c, s) for c, s, _ in first} == {(c, s) for c in "abc" for s in (4, 20)}
    assert {k for *_, k in first} == {0}
    assert [k for *_, k in order] == sorted(k for *_, k in order)


def test_a_planned_path_is_checked_at_the_audits_own_points(tmp_path):
    """A planner checks its edges at its own samples; the audit samples others. A piece the
    audit would find inside the padding is planned again under the audit's check, so every
    planned path the planner returns passes the audit."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner, discretised

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    cell = load_cell(path)
    planner = CellPlanner(cell, "rrt-connect")
    obj = cell.objects[0]
    q_a = planner.grasp_configurations(obj.X_W_pick, cell.start_q, 0.1)[0]
    q_b = planner.grasp_configurations(obj.X_W_place, q_a, 0.1)[0]
    planner.model.set_state(frozenset(), None)
    through_the_post = np.array([q_a, q_b])
    assert not planner.model.audit(discretised(through_the_post)).collision_free
    around = planner.validated(through_the_post)
    assert around is not None and len(around) > len(discretised(through_the_post))
    np.testing.assert_array_equal(around[0], q_a)
    np.testing.assert_array_equal(around[-1], q_b)
    assert planner.model.audit(around).collision_free
    free = np.array([q_a, q_a + 0.02])  # a free piece comes back as discretised, unchanged
    np.testing.assert_array_equal(planner.validated(free), discretised(free))


def test_grasp_configurations_take_the_joint_turn_nearest_the_arm():
    """The UR5e's joints turn through 4 pi: a top-down configuration is returned as its 2 pi
    equivalent nearest the configuration it is sought from (a shoulder 2 pi off would sweep
    the arm through the table to reach the same pose)."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner
    from drake_pickplace.ik.grasps import tcp_pose
    from drake_pickplace.ik.joint_space import nearest_equivalent

    cell = load_cell("ur5e_open_table")
    planner = CellPlanner(cell, "rrt-connect")
    robot, q_near = planner.robot, cell.start_q
    planner.model.set_state(frozenset(), None)
    obj = cell.objects[0]
    tops = planner.grasp_configurations(obj.X_W_pick, q_near, 0.1, None)
    assert len(tops) >= 4
    for q in tops:
        near = nearest_equivalent(q, q_near, robot.position_lower, robot.position_upper)
        np.testing.assert_allclose(q, near)
        assert planner.model.collision_free(q)
        np.testing.assert_allclose(tcp_pose(robot, q)[2, 3], obj.X_W_pick[2, 3] + 0.1,
                                   atol=1e-3)
    assert len({tuple(np.round(q, 3)) for q in tops}) == len(tops)  # distinct poses


def test_the_hands_roll_turns_along_the_transit_not_on_the_spot(tmp_path):
    """The align's roll (the last joint's turn to the grasp's yaw) is spread over the transit
    before it: the tool centre point's path stays the same and the joint arc is shorter than
    the transit and the turn one after the other."""
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner, Segment
    from drake_pickplace.execution.legs import joint_line, path_arc_length
    from drake_pickplace.ik.grasps import tcp_pose

    path = tmp_path / "post.yaml"
    path.write_text(POST_CELL)
    cell = load_cell(path)
    planner = CellPlanner(cell, "metric-ik")
    robot = planner.robot
    obj = cell.objects[0]
    q_a = planner.grasp_configurations(obj.X_W_pick, cell.start_q, 0.1)[0]
    q_b = q_a.copy()
    q_b[1] -= 0.3  # a short free move of the shoulder
    transit = joint_line(q_a, q_b)
    q_top = q_b.copy()
    q_top[-1] += 0.8  # the grasp's yaw: the Panda's last joint rolls the hand
    segments = [Segment("transit", "object 0 pick", transit, frozenset(), None, None)]
    end = planner._roll_along_transit(segments, q_top)
    np.testing.assert_allclose(end, q_top, atol=1e-12)
    turned = segments[0].q
    np.testing.assert_array_equal(turned[0], q_a)
    for q, q_turned in zip(transit, turned):  # the same tool centre point path
        np.testing.assert_allclose(tcp_pose(robot, q_turned)[:3, 3], tcp_pose(robot, q)[:3, 3],
                                   atol=1e-9)
    separately = path_arc_length([transit]) + 0.8
    assert path_arc_length([turned]) < 0.9 * separately
    # A roll outside the joint's limits is left to the align
    q_far = q_b.copy()
    q_far[-1] = robot.position_upper[-1] + 0.5
    segments = [Segment("transit", "object 0 pick", transit, frozenset(), None, None)]
    np.testing.assert_array_equal(planner._roll_along_transit(segments, q_far), q_b)
    np.testing.assert_array_equal(segments[0].q, transit)
