"""Self-contained Meshcat replays of a servo run: the scene, the camera's path and frustum,
and the goal pose."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import MeshcatAnimation, MeshcatVisualizer, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from drake_base.meshcat_replay import frame_points, make_meshcat, write_static_html
from drake_rtvs.scenes.scene import Scene
from drake_rtvs.scenes.scene_builder import add_scene


def frustum_segments(scene: Scene, depth: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """Start and end points (3, 8) of a camera frustum's edges in the camera frame."""
    c = scene.config.camera
    half_h = depth * np.tan(np.deg2rad(c.fov_y_deg) / 2)
    half_w = half_h * c.width / c.height
    corners = np.array([[-half_w, -half_h, depth], [half_w, -half_h, depth],
                        [half_w, half_h, depth], [-half_w, half_h, depth]])
    start = np.vstack([np.zeros((4, 3)), corners])
    end = np.vstack([corners, np.roll(corners, -1, axis=0)])
    return start.T, end.T


def write_run_html(scene: Scene, X_WC: np.ndarray, path, dt: float, frame_rate: float = 20.0):
    meshcat = make_meshcat()
    builder = DiagramBuilder()
    _, scene_graph, _, _ = add_scene(builder, scene)
    MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    diagram.ForcedPublish(context)
    start, end = frustum_segments(scene)
    meshcat.SetLineSegments("goal/frustum", start, end, 3.0, Rgba(0.1, 0.8, 0.2, 1))
    meshcat.SetTransform("goal", RigidTransform(scene.X_WC_goal))
    meshcat.SetLineSegments("camera/frustum", start, end, 3.0, Rgba(0.9, 0.2, 0.1, 1))
    meshcat.SetLine("path", X_WC[:, :3, 3].T.copy(), 2.0, Rgba(0.9, 0.5, 0.1, 1))
    frame_points(meshcat, np.vstack([X_WC[:, :3, 3], scene.X_WC_goal[:3, 3]]), margin=2.0,
                 min_radius=1.0)
    animation = MeshcatAnimation(frame_rate)
    times = np.arange(len(X_WC)) * dt
    for frame, t in enumerate(np.arange(0.0, times[-1] + 1e-9, 1.0 / frame_rate)):
        k = min(int(round(t / dt)), len(X_WC) - 1)
        animation.SetTransform(frame, "camera", RigidTransform(X_WC[k]))
    meshcat.SetAnimation(animation)
    write_static_html(meshcat, path)
