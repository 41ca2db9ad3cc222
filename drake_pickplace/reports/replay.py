"""Self-contained Meshcat replays of a pick-and-place plan (the arm, its targets, the path)."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import MeshcatVisualizer, MeshcatVisualizerParams, Rgba, Role, Sphere
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from drake_base.meshcat_replay import (
    frame_points,
    freed_on_this_thread,
    make_meshcat,
    record_frames,
    resample,
    write_static_html,
)
from drake_base.robots import Robot
from drake_base.viewer_assets import viewer_models


def write_plan_html(robot: Robot, plan, path, frame_rate: float = 30.0) -> None:
    """A self-contained HTML replay of ``plan``: the arm as its own meshes (offline; its
    collision shapes a hidden layer, ``collision`` in the viewer's controls), the targets
    (picks yellow, places green, depot red) and the flange path, framed in view."""
    with viewer_models([robot.model_package] if robot.model_package else []) as (_, packages):
        _write_plan_html(robot, plan, path, frame_rate, packages)


@freed_on_this_thread
def _write_plan_html(robot: Robot, plan, path, frame_rate: float, packages) -> None:
    meshcat = make_meshcat()
    builder = DiagramBuilder()
    plant, scene_graph, _ = robot.add_to_builder(builder, packages=packages)
    plant.Finalize()
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat,
                                   MeshcatVisualizerParams(delete_on_initialization_event=False))
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat, MeshcatVisualizerParams(
        role=Role.kProximity, prefix="collision", visible_by_default=False,
        default_color=Rgba(0.85, 0.55, 0.2, 0.5), delete_on_initialization_event=False))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    n_targets = len(plan.targets)
    for k, x in enumerate(plan.targets):
        kind = "depot" if k == n_targets - 1 else ("pick" if k % 2 == 0 else "place")
        color = {"pick": Rgba(0.95, 0.75, 0.1, 0.9), "place": Rgba(0.1, 0.75, 0.3, 0.9),
                 "depot": Rgba(0.9, 0.1, 0.1, 0.9)}[kind]
        meshcat.SetObject(f"targets/{k:03d}_{kind}", Sphere(0.02), color)
        meshcat.SetTransform(f"targets/{k:03d}_{kind}", RigidTransform(np.asarray(x)))
    flange = robot.fk(plan.q)
    meshcat.SetLine("path", flange.T, 2.0, Rgba(0.2, 0.4, 0.9, 1.0))
    frame_points(meshcat, np.vstack([flange, plan.targets, np.zeros((1, 3))]))  # and the base

    def set_frame(ctx, q):
        plant.SetPositions(plant_context, q)

    record_frames(meshcat, diagram, context, resample(plan.t, plan.q, frame_rate), set_frame)
    write_static_html(meshcat, path)
