"""One visual-servoing run: scene + camera + renderer + controller under a Simulator."""

from __future__ import annotations

import json
import time
from dataclasses import asdict, dataclass, field

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import VectorLogSink

from drake_base.atomic_io import save_npz
from drake_base.versions import package_versions
from drake_rtvs.control.baselines import HorizonMpcLaw, MpcNnLaw, PhotometricLaw
from drake_rtvs.control.laws import DfvsLaw, LawOptions, RtvsLaw
from drake_rtvs.scenes.scene import Scene
from drake_rtvs.scenes.scene_builder import add_scene, free_body_positions, intrinsics
from drake_rtvs.se3 import pose_error
from drake_rtvs.systems import CameraKinematics, VisualServoController

CONTROLLERS = {"rtvs": RtvsLaw, "dfvs": DfvsLaw, "deepmpcvs": HorizonMpcLaw,
               "mpcnn": MpcNnLaw, "photovs": PhotometricLaw}


@dataclass
class ServoOptions:
    controller: str = "rtvs"
    depth: str = "flow-normalised"
    flow: str = "dis"
    dt: float = 0.1  # control period (s)
    max_speed: float = 0.5  # m/s at |v| = 1
    max_rate: float = 0.5  # rad/s at |v| = 1
    max_steps: int = 1500
    noise: float = 0.0  # actuation noise sigma (m/s and rad/s)
    seed: int = 0
    law_kwargs: dict = field(default_factory=dict)


@dataclass
class ServoRun:
    X_WC: np.ndarray  # (K+1, 4, 4)
    photometric_error: np.ndarray  # (K+1,)
    velocity: np.ndarray  # (K, 6)
    t_control: np.ndarray  # (K,)
    t_flow: np.ndarray  # (K,)
    status: str
    final_translation_error: float
    final_rotation_error_deg: float
    initial_translation_error: float
    initial_rotation_error_deg: float
    wall_time: float
    meta: dict

    @property
    def steps(self) -> int:
        return len(self.velocity)

    @property
    def trajectory_length(self) -> float:
        return float(np.sum(np.linalg.norm(np.diff(self.X_WC[:, :3, 3], axis=0), axis=1)))

    def save(self, path) -> None:
        save_npz(path, X_WC=self.X_WC, photometric_error=self.photometric_error,
                 velocity=self.velocity, t_control=self.t_control, t_flow=self.t_flow,
                 status=np.array(self.status), meta=np.array(json.dumps(self.meta)))


def make_law(name: str, *args, **kwargs):
    if name not in CONTROLLERS:
        raise ValueError(f"unknown controller {name!r}; choose one of {', '.join(CONTROLLERS)}")
    return CONTROLLERS[name](*args, **kwargs)


def render_goal(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The goal image (RGB) and depth rendered at the goal pose."""
    return render_at(scene, scene.X_WC_goal)


def render_at(scene: Scene, X_WC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The RGB image and depth (m) the camera sees from pose ``X_WC``."""
    builder = DiagramBuilder()
    plant, scene_graph, _, sensor = add_scene(builder, scene)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sg_context = scene_graph.GetMyMutableContextFromRoot(context)
    scene_graph.get_source_pose_port(plant.get_source_id())
    from pydrake.geometry import FramePoseVector
    from pydrake.math import RigidTransform

    poses = FramePoseVector()
    poses.set_value(plant.GetBodyFrameIdOrThrow(plant.GetBodyByName("camera").index()),
                    RigidTransform(X_WC))
    scene_graph.get_source_pose_port(plant.get_source_id()).FixValue(sg_context, poses)
    s_context = sensor.GetMyContextFromRoot(context)
    color = np.array(sensor.color_image_output_port().Eval(s_context).data)[..., :3]
    depth = np.array(sensor.depth_image_32F_output_port().Eval(s_context).data)[..., 0]
    return color, depth


def build_servo_diagram(scene: Scene, options: ServoOptions, goal_image: np.ndarray,
                        goal_depth: np.ndarray | None = None):
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    builder = DiagramBuilder()
    plant, scene_graph, _, sensor = add_scene(builder, scene)
    kinematics = builder.AddSystem(CameraKinematics(scene.X_WC_initial, options.dt,
                                                    options.noise, options.seed))
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
    builder.Connect(kinematics.GetOutputPort("positions"), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    c = scene.config.camera
    step_scale = np.r_[np.full(3, options.max_speed), np.full(3, options.max_rate)] * options.dt
    kwargs = dict(options.law_kwargs)
    if options.controller == "photovs" and goal_depth is not None:
        kwargs.setdefault("goal_depth", float(np.median(goal_depth[np.isfinite(goal_depth)])))
    law = make_law(options.controller, intrinsics(scene), goal_image, step_scale,
                   LawOptions(depth=options.depth, flow=options.flow, seed=options.seed),
                   **kwargs)
    controller = builder.AddSystem(VisualServoController(
        law, goal_image, options.dt, step_scale / options.dt, options.max_steps, c.width,
        c.height))
    builder.Connect(sensor.color_image_output_port(), controller.GetInputPort("color_image"))
    builder.Connect(sensor.depth_image_32F_output_port(), controller.GetInputPort("depth_image"))
    builder.Connect(controller.GetOutputPort("twist"), kinematics.GetInputPort("twist"))
    pose_log = builder.AddSystem(VectorLogSink(16, publish_period=options.dt))
    builder.Connect(kinematics.GetOutputPort("X_WC"), pose_log.get_input_port())
    diagram = builder.Build()
    return diagram, {"controller": controller, "kinematics": kinematics, "law": law,
                     "pose_log": pose_log,
                     "plant": plant, "scene_graph": scene_graph, "sensor": sensor}


def run_servo(scene: Scene, options: ServoOptions | None = None, progress=None) -> ServoRun:
    options = options or ServoOptions()
    start = time.perf_counter()
    goal_image, goal_depth = render_goal(scene)
    diagram, parts = build_servo_diagram(scene, options, goal_image, goal_depth)
    controller = parts["controller"]
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    seen = [0]

    def monitor(root_context):
        n = len(controller.log["photometric_error"])
        if progress is not None and n > seen[0]:
            seen[0] = n
            progress(n, controller.log["photometric_error"][-1])
        if controller.status is not None:
            return EventStatus.ReachedTermination(controller, controller.status)
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(options.dt * (options.max_steps + 3))
    log = controller.log
    K = len(log["velocity"])
    # The pose log publishes at k dt, between the camera's mid-period moves: X_k, k = 0..K.
    samples = parts["pose_log"].FindLog(context).data().T.reshape(-1, 4, 4)
    X = samples[: K + 1]
    errors = np.array(log["photometric_error"][: K + 1])
    final_t, final_r = pose_error(X[-1], scene.X_WC_goal)
    init_t, init_r = pose_error(X[0], scene.X_WC_goal)
    meta = {"scene": scene.name, "options": asdict(options), "versions": package_versions(),
            "goal_positions": free_body_positions(scene.X_WC_goal).tolist()}
    return ServoRun(X, errors, np.array(log["velocity"]).reshape(-1, 6),
                    np.array(log["t_control"]), np.array(log["t_flow"]),
                    controller.status or "budget", final_t, final_r, init_t, init_r,
                    time.perf_counter() - start, meta)
