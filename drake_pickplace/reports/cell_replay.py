"""Self-contained Meshcat replays of a cell plan: the arm and its hand as their own meshes
(offline), the table and the obstacles, the objects standing at their picks, moving with the hand
from their grasp to their place and staying there."""

from __future__ import annotations

import numpy as np

from drake_base.meshcat_replay import freed_on_this_thread
from drake_base.robots import get_robot
from drake_pickplace.cells import Cell
from drake_pickplace.ik.grasps import tcp_pose


def held_objects(plan, rows: int) -> list[int | None]:
    """The object in the hand at each plan row (None: none): from the row where the hand
    reaches its pick to the row where it reaches its place."""
    held: list[int | None] = [None] * rows
    index = np.asarray(plan.target_index, int)
    for i, k in enumerate(plan.order):
        for row in range(int(index[2 * i]), int(index[2 * i + 1])):
            held[row] = k
    return held


def object_poses(cell: Cell, plan) -> list[list[np.ndarray]]:
    """Each plan row's object poses X_WO (one list per row, the cell's object order): at the
    pick until the hand grasps it, moving with the tool centre point (rigidly, as grasped) until
    the hand reaches its place, there after."""
    robot = get_robot(cell.robot)
    rows = len(plan.q)
    poses = [[o.X_W_pick for o in cell.objects] for _ in range(rows)]
    index = np.asarray(plan.target_index, int)
    for i, k in enumerate(plan.order):
        obj = cell.objects[k]
        grasp, release = int(index[2 * i]), int(index[2 * i + 1])
        X_OT = np.linalg.inv(obj.X_W_pick) @ tcp_pose(robot, plan.q[grasp])
        X_TO = np.linalg.inv(X_OT)
        for row in range(grasp, rows):
            poses[row][k] = (tcp_pose(robot, plan.q[row]) @ X_TO if row < release
                             else obj.X_W_place)
    return poses


def write_cell_plan_html(cell: Cell, plan, path, frame_rate: float = 30.0) -> None:
    """A self-contained HTML replay of ``plan`` in ``cell`` (collision shapes a hidden layer,
    ``collision`` in the viewer's controls)."""
    from drake_base.viewer_assets import viewer_models

    robot = get_robot(cell.robot)
    with viewer_models([robot.model_package] if robot.model_package else []) as (_, packages):
        _write(cell, robot, plan, path, frame_rate, packages)


@freed_on_this_thread
def _write(cell: Cell, robot, plan, path, frame_rate: float, packages) -> None:
    from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Role
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    from drake_base.meshcat_replay import (
        frame_points,
        make_meshcat,
        record_frames,
        resample,
        write_static_html,
    )
    from drake_pickplace.cell_scene import add_cell_to_plant, set_cell_state

    meshcat = make_meshcat()
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=0.0)
    parts = add_cell_to_plant(cell, plant, scene_graph, packages)
    plant.Finalize()
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                   MeshcatVisualizerParams(delete_on_initialization_event=False))
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(
        role=Role.kProximity, prefix="collision", visible_by_default=False,
        default_color=Rgba(0.85, 0.55, 0.2, 0.5), delete_on_initialization_event=False))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    gripper = robot.config.gripper
    opened = np.asarray(gripper.open_positions, float)
    closed = np.asarray(gripper.closed_positions, float)
    held = held_objects(plan, len(plan.q))
    poses = object_poses(cell, plan)
    frame_points(meshcat, np.vstack([robot.fk(plan.q), cell.picks, cell.places,
                                     np.zeros((1, 3))]))

    def set_frame(ctx, row: int) -> None:
        k = held[row]  # the fingers open, or closed on the held object (each half its width)
        fingers = opened if k is None else np.clip(
            cell.objects[k].size[1] / 2, np.minimum(opened, closed), np.maximum(opened, closed))
        set_cell_state(cell, plant, plant_context, parts, plan.q[row], fingers, poses[row])

    record_frames(meshcat, diagram, context,
                  resample(plan.t, np.arange(len(plan.q)), frame_rate), set_frame)
    write_static_html(meshcat, path)
