"""Builds a scene into a Drake Diagram: anchored textured geometry and an ``RgbdSensor``, rendered
by VTK (EGL, headless). The sensor rides a free-flying camera body, or, in an eye-in-hand scene,
the flange of an arm in the same plant (the arm is rendered too and may enter the view)."""

from __future__ import annotations

import logging
import os
from pathlib import Path

import numpy as np
from pydrake.geometry import (
    Box,
    ClippingRange,
    ColorRenderCamera,
    DepthRange,
    DepthRenderCamera,
    GeometryInstance,
    IllustrationProperties,
    LightParameter,
    MakeRenderEngineVtk,
    Mesh,
    PerceptionProperties,
    RenderCameraCore,
    RenderEngineVtkParams,
    RenderLabel,
    Rgba,
    SceneGraph,
)
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import SpatialInertia
from pydrake.systems.sensors import CameraInfo, RgbdSensor

from drake_base.viewer_assets import write_textured_box
from drake_rtvs.perception.flow import rgb
from drake_rtvs.perception.interaction import Intrinsics
from drake_rtvs.scenes.scene import Scene
from drake_rtvs.se3 import pose_from_xyz_rpy

RENDERER = "rtvs_vtk"
#: Headless by default; set DRAKE_RTVS_RENDER_BACKEND=GLX to render through an X display.
BACKEND_ENV = "DRAKE_RTVS_RENDER_BACKEND"


def _light(direction, intensity: float) -> LightParameter:
    return LightParameter(type="directional", frame="world", intensity=intensity,
                          direction=np.asarray(direction, float))


#: World-fixed lights (not a headlight), so a surface looks the same from every camera pose and
#: brightness constancy, which optical flow relies on, holds; every wall of a room gets light.
WORLD_LIGHTS = [_light([0.4, 0.2, -1.0], 0.7), _light([1.0, -0.5, -0.3], 0.5),
                _light([1.0, 0.6, -0.2], 0.4), _light([-1.0, 0.3, 0.4], 0.3),
                _light([0.2, 0.1, 1.0], 0.4)]


class _SkipBasisuWarning(logging.Filter):
    """Drops VTK's notice that it ignores the Panda glTF's KTX2 (basisu) textures: it falls back
    to the PNG textures the same files carry, once per mesh and render engine."""

    def filter(self, record: logging.LogRecord) -> bool:
        return "KHR_texture_basisu" not in record.getMessage()


logging.getLogger("drake").addFilter(_SkipBasisuWarning())


def camera_info(scene: Scene) -> CameraInfo:
    c = scene.config.camera
    return CameraInfo(c.width, c.height, np.deg2rad(c.fov_y_deg))


def add_scene(builder, scene: Scene, viewer: tuple[Path, dict[str, str]] | None = None,
              lights=None):
    """Adds SceneGraph, a MultibodyPlant with the scene and the camera body (or the arm whose
    flange carries the camera), and the sensor.

    The plant is not simulated (the camera or the arm is moved kinematically): returns
    (plant, scene_graph, camera_body, sensor); its positions are the free camera body's
    (:func:`free_body_positions`) or the arm's joint angles. ``viewer`` (from
    :func:`drake_base.viewer_assets.viewer_models`) builds the scene for Meshcat: each textured
    box is illustrated by a mesh with its image, written into the viewer's folder, and the arm
    is read from the viewer's packages. ``lights`` replace :data:`WORLD_LIGHTS` (the ``light``
    perturbation)."""
    scene_graph = builder.AddNamedSystem("scene_graph", SceneGraph())
    params = RenderEngineVtkParams()
    params.backend = os.environ.get(BACKEND_ENV, "EGL")
    params.lights = WORLD_LIGHTS if lights is None else list(lights)
    scene_graph.AddRenderer(RENDERER, MakeRenderEngineVtk(params))
    plant = MultibodyPlant(0.0)
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    world = plant.world_body()
    for k, obj in enumerate(scene.config.objects):
        X = RigidTransform(pose_from_xyz_rpy(obj.xyz, obj.rpy_deg))
        rgba = Rgba(*(obj.rgba or ([1.0, 1.0, 1.0, 1.0] if obj.texture else [0.8, 0.8, 0.8, 1])))
        shape = Box(*obj.box) if obj.box is not None else Mesh(str(scene.resolve(obj.mesh)),
                                                              obj.scale)
        instance = GeometryInstance(X, shape, f"object_{k}")
        illustration, perception = IllustrationProperties(), PerceptionProperties()
        for props in (illustration, perception):
            props.AddProperty("phong", "diffuse", rgba)
        if obj.texture:
            perception.AddProperty("phong", "diffuse_map",
                                   str(scene.resolve(obj.texture, texture=True)))
        perception.AddProperty("label", "id", RenderLabel(k + 1))
        instance.set_perception_properties(perception)
        if viewer is not None and obj.texture and obj.box is not None:
            # Meshcat draws a Box in its plain colour: the viewer gets the box as a textured mesh.
            mesh = write_textured_box(viewer[0], f"object_{k}", obj.box,
                                      scene.resolve(obj.texture, texture=True),
                                      rgba=obj.rgba or (1, 1, 1, 1))
            plant.RegisterVisualGeometry(world, instance)
            shown = GeometryInstance(X, Mesh(str(mesh)), f"object_{k}_viewer")
            shown.set_illustration_properties(illustration)
            plant.RegisterVisualGeometry(world, shown)
            continue
        instance.set_illustration_properties(illustration)
        plant.RegisterVisualGeometry(world, instance)
    if scene.arm is None:
        camera = plant.AddRigidBody("camera", SpatialInertia.SolidBoxWithMass(0.1, 0.05, 0.05,
                                                                             0.05))
        X_BC = RigidTransform()
    else:
        from drake_base.robots import get_robot

        robot = get_robot(scene.arm.robot)
        robot.add_to_plant(plant, scene_graph, None if viewer is None else viewer[1])
        flange = robot.end_effector_frame(plant)
        camera = flange.body()
        X_BC = flange.GetFixedPoseInBodyFrame() @ RigidTransform(scene.arm.X_FC)
    plant.Finalize()
    c = scene.config.camera
    core = RenderCameraCore(RENDERER, camera_info(scene), ClippingRange(c.near, c.far),
                            RigidTransform())
    sensor = builder.AddNamedSystem("camera_sensor", RgbdSensor(
        plant.GetBodyFrameIdOrThrow(camera.index()), X_BC,
        ColorRenderCamera(core, False), DepthRenderCamera(core, DepthRange(c.near, c.far * 0.99))))
    builder.Connect(scene_graph.get_query_output_port(), sensor.query_object_input_port())
    return plant, scene_graph, camera, sensor


class SceneRenderer:
    """Renders a scene from any camera pose (or arm configuration), the Diagram and its Context
    built once: ``render(X_WC)`` in a free-camera scene, ``render(q=q)`` eye-in-hand."""

    def __init__(self, scene: Scene):
        from pydrake.systems.framework import DiagramBuilder

        self.scene = scene
        builder = DiagramBuilder()
        self._plant, scene_graph, camera, self._sensor = add_scene(builder, scene)
        self._diagram = builder.Build()
        self._context = self._diagram.CreateDefaultContext()
        self._pose_port = scene_graph.get_source_pose_port(self._plant.get_source_id())
        self._sg_context = scene_graph.GetMyMutableContextFromRoot(self._context)
        self._sensor_context = self._sensor.GetMyContextFromRoot(self._context)
        self._plant_context = self._plant.CreateDefaultContext()  # (not in the diagram)
        self._camera_frame = self._plant.GetBodyFrameIdOrThrow(camera.index())

    def render(self, X_WC: np.ndarray | None = None, *,
               q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The RGB image (H, W, 3) and depth (m, (H, W)) from camera pose ``X_WC`` (free camera)
        or joint angles ``q`` (eye-in-hand)."""
        self._place(X_WC, q)
        depth = self._sensor.depth_image_32F_output_port().Eval(self._sensor_context)
        return self._color(), np.array(depth.data)[..., 0]

    def image(self, X_WC: np.ndarray | None = None, *, q: np.ndarray | None = None
              ) -> np.ndarray:
        """The RGB image alone (no depth rendered), as :meth:`render`."""
        self._place(X_WC, q)
        return self._color()

    def _color(self) -> np.ndarray:
        return rgb(self._sensor.color_image_output_port().Eval(self._sensor_context).data)

    def _place(self, X_WC, q) -> None:
        from pydrake.geometry import FramePoseVector

        scene = self.scene
        if (scene.arm is None) != (q is None) or (q is None) == (X_WC is None):
            raise ValueError(f"scene {scene.name!r} ({scene.kind}): rendering takes "
                             + ("the camera pose X_WC" if scene.arm is None
                                else "the joint angles q"))
        if q is None:
            poses = FramePoseVector()
            poses.set_value(self._camera_frame, RigidTransform(np.asarray(X_WC, float)))
        else:
            self._plant.SetPositions(self._plant_context, np.asarray(q, float))
            poses = self._plant.get_geometry_pose_output_port().Eval(self._plant_context)
        self._pose_port.FixValue(self._sg_context, poses)


def intrinsics(scene: Scene) -> Intrinsics:
    c = scene.config.camera
    return Intrinsics.from_camera_info(camera_info(scene), c.near, c.far)


def free_body_positions(X_WC: np.ndarray) -> np.ndarray:
    """The free camera body's plant positions [qw, qx, qy, qz, x, y, z] for pose X_WC."""
    q = RigidTransform(X_WC).rotation().ToQuaternion()
    return np.array([q.w(), q.x(), q.y(), q.z(), *X_WC[:3, 3]])
