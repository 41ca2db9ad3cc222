"""Self-contained Meshcat replays of a servo run: the scene with the textures the camera sees,
the camera's path and frustum, and the goal pose; in an eye-in-hand scene the arm, as its own
meshes, moves along the run's joint path too."""

from __future__ import annotations

import numpy as np
from pydrake.geometry import MeshcatAnimation, MeshcatVisualizer, Rgba
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder

from drake_base.meshcat_replay import (
    frame_points,
    freed_on_this_thread,
    make_meshcat,
    write_static_html,
)
from drake_base.viewer_assets import viewer_models
from drake_rtvs.scenes.scene import Scene, scene_bounds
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


def write_run_html(scene: Scene, X_WC: np.ndarray, path, dt: float, frame_rate: float = 20.0,
                   q: np.ndarray | None = None):
    """Writes the replay of camera poses ``X_WC`` (K+1, 4, 4), one every ``dt`` s; an
    eye-in-hand scene needs the joint angles ``q`` (K+1, n) as well."""
    if (scene.arm is None) != (q is None):
        raise ValueError(f"scene {scene.name!r} ({scene.kind}): the replay "
                         + ("takes no q" if scene.arm is None else "needs the run's q"))
    packages = []
    if scene.arm is not None:
        from drake_base.robots import get_robot

        packages = [p for p in [get_robot(scene.arm.robot).model_package] if p]
    with viewer_models(packages) as viewer:
        _write_run_html(scene, X_WC, path, dt, frame_rate, q, viewer)


def over_the_shoulder(X_WC: np.ndarray, X_WC_goal: np.ndarray, bounds=None, back: float = 1.2,
                      up: float = 0.5, ahead: float = 2.0) -> tuple[np.ndarray, np.ndarray]:
    """A viewer pose (eye, target) behind and above the start camera of the path ``X_WC``
    (K+1, 4, 4), looking past the path and the goal pose along the cameras' mean view
    direction, so the replay opens on the scene as the camera sees it. When the path lies
    inside ``bounds`` (a room: :func:`scene_bounds`), the eye stays inside it too."""
    positions = np.vstack([X_WC[:, :3, 3], X_WC_goal[:3, 3]])
    view = X_WC[0, :3, 2] + X_WC_goal[:3, 2]
    view = view / max(np.linalg.norm(view), 1e-9)
    centre = positions.mean(axis=0)
    start = X_WC[0, :3, 3]
    reach = float(np.max(np.linalg.norm(positions - centre, axis=1)))
    eye = start - (back + reach) * view + np.array([0.0, 0.0, up])
    if bounds is not None and np.all((positions > bounds[0]) & (positions < bounds[1])):
        margin = 0.1
        eye = np.clip(eye, bounds[0] + margin, bounds[1] - margin)
    return eye, centre + ahead * view


@freed_on_this_thread
def _write_run_html(scene, X_WC, path, dt, frame_rate, q, viewer) -> None:
    meshcat = make_meshcat()
    builder = DiagramBuilder()
    plant, scene_graph, _, _ = add_scene(builder, scene, viewer)
    if q is not None:
        from pydrake.systems.rendering import MultibodyPositionToGeometryPose

        to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
        builder.Connect(to_pose.get_output_port(),
                        scene_graph.get_source_pose_port(plant.get_source_id()))
        builder.ExportInput(to_pose.get_input_port(), "q")
    visualizer = MeshcatVisualizer.AddToBuilder(builder, scene_graph, meshcat)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    if q is not None:
        diagram.get_input_port(0).FixValue(context, q[0])
    diagram.ForcedPublish(context)
    start, end = frustum_segments(scene)
    meshcat.SetLineSegments("goal/frustum", start, end, 3.0, Rgba(0.1, 0.8, 0.2, 1))
    meshcat.SetTransform("goal", RigidTransform(scene.X_WC_goal))
    meshcat.SetLineSegments("camera/frustum", start, end, 3.0, Rgba(0.9, 0.2, 0.1, 1))
    meshcat.SetLine("path", X_WC[:, :3, 3].T.copy(), 2.0, Rgba(0.9, 0.5, 0.1, 1))
    if q is None:  # over the camera's shoulder: the path, both frusta and what they look at
        eye, target = over_the_shoulder(X_WC, scene.X_WC_goal, scene_bounds(scene))
        meshcat.SetCameraPose(eye, target)
    else:  # the arm's base and the camera's path, seen from behind the arm (the desk in front)
        frame_points(meshcat, np.vstack([X_WC[:, :3, 3], np.zeros((1, 3))]), margin=2.2,
                     min_radius=0.4, direction=(-0.8, -1.0, 0.9))
    times = np.arange(len(X_WC)) * dt
    frames = [min(int(round(t / dt)), len(X_WC) - 1)
              for t in np.arange(0.0, times[-1] + 1e-9, 1.0 / frame_rate)]
    if q is None:
        animation = MeshcatAnimation(frame_rate)
    else:  # the arm's geometry is recorded by the visualizer, the camera added to its recording
        visualizer.StartRecording(set_transforms_while_recording=False)
        for i, k in enumerate(frames):
            context.SetTime(i / frame_rate)
            diagram.get_input_port(0).FixValue(context, q[k])
            diagram.ForcedPublish(context)
        visualizer.StopRecording()
        animation = visualizer.get_mutable_recording()
    for i, k in enumerate(frames):
        animation.SetTransform(animation.frame(i / frame_rate) if q is not None else i, "camera",
                               RigidTransform(X_WC[k]))
    if q is None:
        meshcat.SetAnimation(animation)
    else:
        visualizer.PublishRecording()
    write_static_html(meshcat, path)
