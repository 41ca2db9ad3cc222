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
from drake_base.paths import path_length
from drake_base.versions import package_versions
from drake_rtvs.control.dcem import DcemOptions
from drake_rtvs.control.laws import LawOptions
from drake_rtvs.control.registry import make_law
from drake_rtvs.eye_in_hand import ARM_EVENTS, camera_kinematics
from drake_rtvs.perception.coarse import CARRIED_SUPPORT, MATCH_RATIO
from drake_rtvs.perception.photometric import DIVERGE_REASONS, ServoStatus
from drake_rtvs.scenes.scene import Scene
from drake_rtvs.scenes.scene_builder import (
    SceneRenderer,
    add_scene,
    free_body_positions,
    intrinsics,
)
from drake_rtvs.se3 import pose_error
from drake_rtvs.systems import (
    RECORD_FIELDS,
    ArmKinematics,
    CameraKinematics,
    VisualServoController,
)


@dataclass
class ServoOptions:
    controller: str = "rtvs"
    depth: str = "flow-normalised"
    #: Flow depth over the recent steps, forgotten as the camera moves this fraction of the
    #: scene depth; 0: from the last two images alone (the thesis).
    depth_memory: float = 0.05
    flow: str = "dis"
    #: The images the dense flows compare: "normalised" (smoothed, locally contrast-normalised:
    #: robust to gain, shading, noise and blur) or "grey" (as they are, the thesis).
    flow_input: str = "normalised"
    #: The flow depth of each image computed in a worker thread and used from the next step on
    #: (``LawOptions.depth_in_worker``: off the step's critical path; False: in the step, the
    #: thesis).
    depth_in_worker: bool = True
    #: Grid points whose flow the interaction model cannot explain (residual over this many
    #: times the median) left out of the law (``LawOptions.outlier_factor``; 0: none, the
    #: thesis).
    outlier_factor: float = 3.0
    #: Grid points whose flow to the goal jumped from its prediction by more than this many
    #: times the median jump left out of the law (``LawOptions.consistency_factor``; 0:
    #: none, the thesis).
    consistency_factor: float = 3.0
    dt: float = 0.02  # control period (s); the thesis's loop ran at about 10 Hz (0.1 s)
    max_speed: float = 0.5  # m/s at |v| = 1
    max_rate: float = 0.5  # rad/s at |v| = 1
    max_steps: int = 3000
    noise: float = 0.0  # actuation noise sigma (m/s and rad/s)
    seed: int = 0
    law_kwargs: dict = field(default_factory=dict)
    #: "flow" (dense flow alone, the thesis) or a coarse phase on sparse matches first
    #: (``control.laws.FRONT_ENDS``; "sift-async": in a worker thread, off the loop).
    front_end: str = "sift-async"
    #: Entering the coarse phase without a pose, the camera holds still for up to this many
    #: images, their matches pooled (``LawOptions.coarse_hold_images``).
    coarse_hold_images: int = 8
    #: Lowe's ratio of the coarse phase's feature matches (``LawOptions.match_ratio``).
    match_ratio: float = MATCH_RATIO
    #: The goal's features also detected on blurred copies of it, Gaussians of these sigmas
    #: (px; ``LawOptions.goal_blur_sigmas``; empty: the goal image alone), and SIFT's contrast
    #: threshold in the coarse phase (``LawOptions.contrast_threshold``; half OpenCV's
    #: ``coarse.CONTRAST_THRESHOLD``): a blurred, noisy or dim image keeps its matches.
    goal_blur_sigmas: tuple[float, ...] = (0.75, 1.5)
    contrast_threshold: float = 0.02
    #: An image on which the coarse phase's SIFT finds fewer keypoints is detected again at
    #: half and a quarter of the contrast threshold (``LawOptions.min_keypoints``; 0: once).
    min_keypoints: int = 0
    #: The coarse phase's full-resolution SIFT matching also on the opponent colour channels
    #: (``LawOptions.colour_features``; False: the grey image alone).
    colour_features: bool = True
    #: The coarse pose from a plane's homography where one explains at least this fraction of
    #: the essential matrix's inliers (``LawOptions.planar_fraction``; 0: never).
    planar_fraction: float = 0.0
    #: A new coarse estimate that disagrees with the carried one, where the carried pose
    #: explains at least this fraction of the matches the new one explains, keeps the carried
    #: pose's geometry (``LawOptions.carried_support``; 0: never).
    carried_support: float = CARRIED_SUPPORT
    #: DCEM's applied velocity: the mean's ("mean") or the best sample's ("best", the thesis).
    dcem_velocity: str = "mean"
    #: DCEM in whitened velocity coordinates (``DcemOptions.precondition``); False: the thesis.
    dcem_precondition: bool = True
    #: DCEM's sample-and-train iterations per control step (``DcemOptions.iterations``; 1: the
    #: thesis).
    dcem_iterations: int = 3
    #: Converged once below the threshold and no 10% gain over this many steps (0: at the first
    #: crossing, the thesis).
    settle_steps: int = 30
    #: Converged, too, once the law's median image motion to the goal is below this (px) and
    #: settled: the stopping rule where the photometric error cannot fall (0: photometric
    #: only, the thesis).
    flow_converged_px: float = 0.5
    #: Diverged once neither the photometric error nor the law's image motion has improved by
    #: 10% for this long (s): a stalled run stops, flagged (0: never, the thesis).
    stall_seconds: float = 5.0
    #: Image perturbations of the current image (``perception.perturbations``; the goal image
    #: stays clean), drawn from ``perturb_seed``.
    perturb: tuple[str, ...] = ()
    perturb_seed: int = 0
    #: Calibration errors the controller does not know: its focal length off by this fraction,
    #: its principal point off by this many pixels (direction drawn from ``perturb_seed``).
    focal_error: float = 0.0
    principal_error: float = 0.0
    #: Eye-in-hand: the camera mount X_FC the arm's differential IK uses is off by this
    #: translation (m) and rotation (degrees); the camera itself stays where the scene says.
    hand_eye_error: tuple[float, float] = (0.0, 0.0)
    #: Eye-in-hand: the arm's limits in the step (``eye_in_hand.ArmOptions``; each 0 / False
    #: in the shipped loop): joint centring in the null space at this rate (1/s), velocity
    #: dampers within this distance (rad) of a limit, every twist steered to the nearest
    #: feasible camera velocity.
    arm_centring: float = 0.0
    arm_dampers: float = 0.0
    arm_steering: bool = False
    #: Eye-in-hand: diverged once the arm has been held at a limit (a joint at its position
    #: limit or a near-singular Jacobian) this long (s) while the error grows (0: never).
    limit_stop_seconds: float = 0.5

    def __post_init__(self):
        from drake_rtvs.perception.perturbations import parse_perturbations

        self.perturb = parse_perturbations(self.perturb)
        self.hand_eye_error = tuple(float(x) for x in self.hand_eye_error)
        self.goal_blur_sigmas = tuple(float(x) for x in self.goal_blur_sigmas)
        if not all(x > 0 for x in self.goal_blur_sigmas) or not self.contrast_threshold > 0:
            raise ValueError(f"goal_blur_sigmas must be > 0 px and contrast_threshold > 0, got "
                             f"{self.goal_blur_sigmas} and {self.contrast_threshold}")
        if self.min_keypoints < 0:
            raise ValueError(f"min_keypoints must be >= 0, got {self.min_keypoints}")
        if not 0.0 <= self.planar_fraction <= 1.0:
            raise ValueError(f"planar_fraction must be in [0, 1], got {self.planar_fraction}")
        if not 0.0 <= self.carried_support <= 1.0:
            raise ValueError(f"carried_support must be in [0, 1], got {self.carried_support}")
        if len(self.hand_eye_error) != 2 or min(self.hand_eye_error) < 0:
            raise ValueError(f"hand_eye_error must be (metres, degrees) >= 0, got "
                             f"{self.hand_eye_error}")
        if not self.limit_stop_seconds >= 0:
            raise ValueError(f"limit_stop_seconds must be >= 0, got {self.limit_stop_seconds}")
        self.arm_options()  # (checks the arm's options)

    def arm_options(self):
        """The eye-in-hand differential IK's options for these loop options."""
        from drake_rtvs.eye_in_hand import ArmOptions

        return ArmOptions(centring_gain=self.arm_centring, damper_distance=self.arm_dampers,
                          steering=self.arm_steering)

    @property
    def step_scale(self) -> np.ndarray:
        """The camera motion (m, m, m, rad, rad, rad) of one period at |v| = 1."""
        return np.r_[np.full(3, self.max_speed), np.full(3, self.max_rate)] * self.dt

    def law_options(self) -> LawOptions:
        """The control law's options for these loop options."""
        return LawOptions(depth=self.depth, depth_memory=self.depth_memory, flow=self.flow,
                          flow_input=self.flow_input, outlier_factor=self.outlier_factor,
                          consistency_factor=self.consistency_factor,
                          depth_in_worker=self.depth_in_worker,
                          seed=self.seed, front_end=self.front_end,
                          coarse_hold_images=self.coarse_hold_images,
                          match_ratio=self.match_ratio,
                          goal_blur_sigmas=self.goal_blur_sigmas,
                          contrast_threshold=self.contrast_threshold,
                          min_keypoints=self.min_keypoints,
                          colour_features=self.colour_features,
                          planar_fraction=self.planar_fraction,
                          carried_support=self.carried_support,
                          dcem=DcemOptions(seed=self.seed, apply=self.dcem_velocity,
                                           precondition=self.dcem_precondition,
                                           iterations=self.dcem_iterations))


@dataclass(kw_only=True)
class ServoRun:
    X_WC: np.ndarray  # (K+1, 4, 4)
    photometric_error: np.ndarray  # (K+1,)
    velocity: np.ndarray  # (K, 6)
    t_control: np.ndarray  # (K,)
    t_flow: np.ndarray  # (K,)
    loss: np.ndarray  # (K,) the law's flow loss per step (Fig. 3.4)
    status: str
    final_translation_error: float
    final_rotation_error_deg: float
    initial_translation_error: float
    initial_rotation_error_deg: float
    wall_time: float
    meta: dict
    q: np.ndarray | None = None  # (K+1, n) the arm's joint angles (eye-in-hand scenes)
    #: (K,) the seconds a worker thread took over the latest flow-depth job each step had
    #: collected (repeated on coarse-phase steps that collect none; 0 where the depth was
    #: computed in the step): the work beside the loop that must fit the period.
    t_worker: np.ndarray | None = None

    @property
    def steps(self) -> int:
        return len(self.velocity)

    @property
    def trajectory_length(self) -> float:
        return path_length(self.X_WC[:, :3, 3])

    def save(self, path) -> None:
        extra = {} if self.q is None else {"q": self.q}
        if self.t_worker is not None:
            extra["t_worker"] = self.t_worker
        save_npz(path, X_WC=self.X_WC, photometric_error=self.photometric_error,
                 velocity=self.velocity, t_control=self.t_control, t_flow=self.t_flow,
                 loss=self.loss, status=np.array(self.status), meta=np.array(json.dumps(self.meta)),
                 **extra)


def render_goal(scene: Scene) -> tuple[np.ndarray, np.ndarray]:
    """The goal image (RGB) and depth rendered at the goal pose."""
    if scene.arm is not None:
        return render_at(scene, q=scene.arm.q_goal)
    return render_at(scene, scene.X_WC_goal)


def render_at(scene: Scene, X_WC: np.ndarray | None = None, *,
              q: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
    """The RGB image and depth (m) the camera sees from pose ``X_WC`` (a free-camera scene) or
    with the arm at joint angles ``q`` (an eye-in-hand scene: the arm is in the picture). To
    render many views of one scene, keep a :class:`SceneRenderer`."""
    return SceneRenderer(scene).render(X_WC, q=q)


def build_servo_diagram(scene: Scene, options: ServoOptions, goal_image: np.ndarray,
                        goal_depth: np.ndarray | None = None):
    """The servo loop as a Diagram with named subsystems (``scene_graph``,
    ``camera_sensor``, ``camera_kinematics`` (a :class:`CameraKinematics`, or in an eye-in-hand
    scene the :class:`ArmKinematics` carrying the camera), ``controller``, ``noise`` when
    ``options.noise > 0``, and the logs ``pose_log``, ``twist_log``, ``step_log``, and
    ``q_log`` eye-in-hand) and the exported outputs ``X_WC``, ``twist`` and ``status`` (and
    ``q``, ``arm_events`` eye-in-hand); reach parts with ``GetSubsystemByName``."""
    from pydrake.common import RandomDistribution
    from pydrake.systems.primitives import RandomSource
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose

    from drake_rtvs.perception.perturbations import (
        ImagePerturbation,
        hand_eye_error,
        miscalibrated,
        moved_lights,
    )
    from drake_rtvs.scenes.scene_builder import WORLD_LIGHTS

    builder = DiagramBuilder()
    lights = moved_lights(WORLD_LIGHTS, options.perturb_seed) if "light" in options.perturb \
        else None
    plant, scene_graph, _, sensor = add_scene(builder, scene, lights=lights)
    if scene.arm is None:
        kinematics = builder.AddNamedSystem("camera_kinematics", CameraKinematics(
            X_WC0=scene.X_WC_initial, dt=options.dt, noise_sigma=options.noise))
    else:
        X_FC = hand_eye_error(scene.arm.X_FC, *options.hand_eye_error, options.perturb_seed)
        kinematics = builder.AddNamedSystem("camera_kinematics", ArmKinematics(
            camera=camera_kinematics(scene.arm.robot, X_FC), q0=scene.arm.q_initial,
            dt=options.dt, noise_sigma=options.noise, options=options.arm_options()))
    if options.noise > 0:
        noise = builder.AddNamedSystem("noise", RandomSource(RandomDistribution.kGaussian, 6,
                                                              options.dt))
        builder.Connect(noise.get_output_port(), kinematics.GetInputPort("noise"))
    to_pose = builder.AddNamedSystem("camera_pose", MultibodyPositionToGeometryPose(plant))
    builder.Connect(kinematics.GetOutputPort("positions"), to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(plant.get_source_id()))
    c = scene.config.camera
    step_scale = options.step_scale
    kwargs = dict(options.law_kwargs)
    if options.controller == "photovs" and goal_depth is not None:
        kwargs.setdefault("goal_depth", float(np.median(goal_depth[np.isfinite(goal_depth)])))
    believed = miscalibrated(intrinsics(scene), options.focal_error, options.principal_error,
                             options.perturb_seed)
    law = make_law(options.controller, believed, goal_image, step_scale,
                   options.law_options(), **kwargs)
    image_names = [n for n in options.perturb if n != "light"]
    perturbation = ImagePerturbation(image_names, options.perturb_seed, c.width, c.height) \
        if image_names else None
    controller = builder.AddNamedSystem("controller", VisualServoController(
        law=law, goal_image=goal_image, dt=options.dt, velocity_scale=step_scale / options.dt,
        max_steps=options.max_steps, width=c.width, height=c.height,
        settle_steps=options.settle_steps, perturbation=perturbation,
        flow_converged_px=options.flow_converged_px,
        stall_steps=int(round(options.stall_seconds / options.dt)),
        limit_stop_steps=int(round(options.limit_stop_seconds / options.dt))))
    builder.Connect(sensor.color_image_output_port(), controller.GetInputPort("color_image"))
    if scene.arm is not None:
        builder.Connect(kinematics.GetOutputPort("margins"), controller.GetInputPort("arm_margins"))
    builder.Connect(sensor.depth_image_32F_output_port(), controller.GetInputPort("depth_image"))
    builder.Connect(controller.GetOutputPort("twist"), kinematics.GetInputPort("twist"))
    logs = [("pose_log", kinematics.GetOutputPort("X_WC")),
            ("twist_log", controller.GetOutputPort("twist")),
            ("step_log", controller.GetOutputPort("step_record"))]
    if scene.arm is not None:
        logs.append(("q_log", kinematics.GetOutputPort("q")))
    for name, port in logs:
        log = builder.AddNamedSystem(name, VectorLogSink(port.size(), publish_period=options.dt))
        builder.Connect(port, log.get_input_port())
    builder.ExportOutput(kinematics.GetOutputPort("X_WC"), "X_WC")
    builder.ExportOutput(controller.GetOutputPort("twist"), "twist")
    builder.ExportOutput(controller.GetOutputPort("status"), "status")
    if scene.arm is not None:
        builder.ExportOutput(kinematics.GetOutputPort("q"), "q")
        builder.ExportOutput(kinematics.GetOutputPort("events"), "arm_events")
    return builder.Build()


def run_servo(scene: Scene, options: ServoOptions | None = None, progress=None) -> ServoRun:
    """Servos the camera of ``scene`` from its initial pose toward the goal image.

    ``progress(step, photometric_error)`` is called after every control step."""
    from pydrake.common import RandomGenerator

    options = options or ServoOptions()
    start = time.perf_counter()
    goal_image, goal_depth = render_goal(scene)
    diagram = build_servo_diagram(scene, options, goal_image, goal_depth)
    controller = diagram.GetSubsystemByName("controller")
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if options.noise > 0:
        noise = diagram.GetSubsystemByName("noise")
        noise.SetRandomContext(noise.GetMyMutableContextFromRoot(context),
                               RandomGenerator(options.seed))
    step_field = RECORD_FIELDS.index("step")
    error_field = RECORD_FIELDS.index("photometric_error")
    seen = [0]

    def monitor(root_context):
        own = controller.GetMyContextFromRoot(root_context)
        record = controller.GetOutputPort("step_record").Eval(own)
        if progress is not None and record[step_field] > seen[0]:
            seen[0] = int(record[step_field])
            progress(seen[0], float(record[error_field]))
        status = controller.status(own)
        if status != ServoStatus.RUNNING:
            return EventStatus.ReachedTermination(controller, status.label)
        return EventStatus.DidNothing()

    simulator.set_monitor(monitor)
    simulator.Initialize()
    simulator.AdvanceTo(options.dt * (options.max_steps + 3))

    def logged(name):
        return diagram.GetSubsystemByName(name).FindLog(context).data().T

    # The logs publish every period after the controller's tick (the terminating tick ends the
    # simulation before its publish, so the last record is read from the context): one row a step.
    own = controller.GetMyContextFromRoot(context)
    last = controller.GetOutputPort("step_record").Eval(own)
    records = np.vstack([logged("step_log"), last[None]])
    twists = np.vstack([logged("twist_log"), controller.GetOutputPort("twist").Eval(own)[None]])
    steps = records[:, step_field]
    rows = np.flatnonzero((steps >= 1) & (np.diff(np.r_[0.0, steps]) > 0))
    records, twists = records[rows], twists[rows]
    running = records[:, RECORD_FIELDS.index("status")] == ServoStatus.RUNNING
    status = controller.status(own)
    if status == ServoStatus.RUNNING:  # the simulation ended first (it runs a few spare periods)
        status = ServoStatus.BUDGET
    K = int(running.sum())
    # The pose log publishes at k dt, between the camera's mid-period moves: X_k, k = 0..K.
    X = logged("pose_log").reshape(-1, 4, 4)[: K + 1]
    if scene.arm is not None:  # the true camera (the arm's model may hold a hand-eye error)
        true_camera = camera_kinematics(scene.arm.robot, scene.arm.X_FC)
        X = np.array([true_camera.pose(qk) for qk in logged("q_log")[: K + 1]])
    final_t, final_r = pose_error(X[-1], scene.X_WC_goal)
    init_t, init_r = pose_error(X[0], scene.X_WC_goal)
    reason = DIVERGE_REASONS[int(last[RECORD_FIELDS.index("stop_reason")])]
    meta = {"scene": scene.name, "kind": scene.kind, "options": asdict(options),
            "stop_reason": reason or (status.label if status != ServoStatus.DIVERGED else ""),
            "versions": package_versions(),
            "final_translation_error_m": final_t, "final_rotation_error_deg": final_r}
    q = None
    if scene.arm is None:
        meta["goal_positions"] = free_body_positions(scene.X_WC_goal).tolist()
    else:
        q = logged("q_log")[: K + 1]
        robot = camera_kinematics(scene.arm.robot, scene.arm.X_FC).robot
        arm = diagram.GetSubsystemByName("camera_kinematics")
        events = arm.GetOutputPort("events").Eval(arm.GetMyContextFromRoot(context))
        meta.update(robot=scene.arm.robot, goal_positions=scene.arm.q_goal.tolist(),
                    arm_events=dict(zip(ARM_EVENTS, map(int, events[:-1]))),
                    min_singular_value=float(events[-1]),
                    within_joint_limits=robot.within_limits(q))

    def column(name, count):
        return records[:count, RECORD_FIELDS.index(name)]

    return ServoRun(
        X_WC=X, photometric_error=column("photometric_error", K + 1),
        velocity=twists[:K].reshape(-1, 6), t_control=column("t_control", K),
        t_flow=column("t_flow", K), t_worker=column("t_worker", K), loss=column("loss", K),
        status=status.label,
        final_translation_error=final_t, final_rotation_error_deg=final_r,
        initial_translation_error=init_t, initial_rotation_error_deg=init_r,
        wall_time=time.perf_counter() - start, meta=meta, q=q)
