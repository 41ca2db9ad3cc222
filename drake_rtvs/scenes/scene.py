"""Visual-servoing scenes as data: a YAML file read into typed dataclasses, then into Drake.

    camera: {width: 512, height: 384, fov_y_deg: 73.7}
    initial_pose: {xyz: [x, y, z], rpy_deg: [r, p, y]}   # X_WC, the camera frame in world
    goal_pose:    {xyz: [x, y, z], rpy_deg: [r, p, y]}
    # or, eye-in-hand (instead of initial_pose / goal_pose): the camera on an arm's flange
    robot: {name: panda, q_initial: [...], q_goal: [...], camera: {xyz: [...], rpy_deg: [...]}}
    protocol: {distance_m: [0.3, 2.0], angle_deg: [5, 30]}   # optional: random-start ranges
    objects:
      - {box: [sx, sy, sz], xyz: [...], rpy_deg: [...], texture: image.png}
      - {mesh: model.obj, xyz: [...], rpy_deg: [...], scale: 1.0}

Camera frame as in Drake (+z optical axis, +x right, +y down); rpy is Drake's RollPitchYaw.
Texture and mesh paths are relative to the YAML file; a texture not found there is read from the
shipped textures (``models/scenes/textures/``) by its file name, so a copied shipped scene keeps
its ``../textures/x.png``. In a ``robot`` block, ``camera`` is X_FC,
the camera's pose in the robot's flange (end-effector) frame, and the initial and goal camera
poses are the forward kinematics of ``q_initial`` and ``q_goal``.
"""

import dataclasses
from pathlib import Path

import numpy as np

from drake_base.config import ConfigError, load_typed
from drake_base.packages import MODELS_DIR
from drake_rtvs.se3 import pose_from_xyz_rpy

SCENES_DIR = MODELS_DIR / "scenes"
#: The shipped textures, where a texture missing beside a scene file is looked for.
TEXTURES_DIR = SCENES_DIR / "textures"


def resolve_asset(scene_file: Path, relative: str, texture: bool = False) -> Path:
    """A texture or mesh path of ``scene_file``: relative to its folder, or for a texture not
    found there the shipped texture of that file name (when one exists)."""
    path = (Path(scene_file).parent / relative).resolve()
    if texture and not path.is_file() and (TEXTURES_DIR / Path(relative).name).is_file():
        return TEXTURES_DIR / Path(relative).name
    return path


@dataclasses.dataclass
class CameraConfig:
    width: int = 512
    height: int = 384
    fov_y_deg: float = 73.7
    near: float = 0.05
    far: float = 30.0


@dataclasses.dataclass
class PoseConfig:
    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclasses.dataclass
class ObjectConfig:
    box: list[float] | None = None
    mesh: str | None = None
    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    texture: str | None = None
    rgba: list[float] | None = None
    scale: float = 1.0


@dataclasses.dataclass
class RobotCameraConfig:
    """An eye-in-hand camera: the arm (a name from ``models/robots.yaml``), its start and goal
    configurations (rad) and the camera's pose X_FC in the flange frame."""

    name: str = ""
    q_initial: list[float] = dataclasses.field(default_factory=list)
    q_goal: list[float] = dataclasses.field(default_factory=list)
    camera: PoseConfig = dataclasses.field(default_factory=PoseConfig)


@dataclasses.dataclass
class ProtocolConfig:
    """A scene's own ranges for the random-start protocol (``drake-rtvs protocol``): the start's
    distance from the goal (m) and its rotation from the goal's orientation (degrees)."""

    distance_m: list[float] | None = None
    angle_deg: list[float] | None = None


@dataclasses.dataclass
class SceneConfig:
    camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)
    initial_pose: PoseConfig | None = None
    goal_pose: PoseConfig | None = None
    robot: RobotCameraConfig | None = None
    objects: list[ObjectConfig] = dataclasses.field(default_factory=list)
    description: str = ""
    protocol: ProtocolConfig | None = None


@dataclasses.dataclass
class EyeInHand:
    """The arm of an eye-in-hand scene: robot name, configurations and the camera mount X_FC."""

    robot: str
    q_initial: np.ndarray
    q_goal: np.ndarray
    X_FC: np.ndarray


@dataclasses.dataclass
class Scene:
    """A validated scene: its config, folder (for relative paths) and poses as 4x4 matrices;
    ``arm`` is set for an eye-in-hand scene (the camera rides the arm's flange)."""

    name: str
    path: Path
    config: SceneConfig
    X_WC_initial: np.ndarray
    X_WC_goal: np.ndarray
    arm: EyeInHand | None = None

    @property
    def kind(self) -> str:
        return "free" if self.arm is None else "eye-in-hand"

    def resolve(self, relative: str, texture: bool = False) -> Path:
        """A path of the scene file (see :func:`resolve_asset`)."""
        return resolve_asset(self.path, relative, texture)


#: Shipped scenes by kind: free-flying camera scenes at the top level, eye-in-hand in a folder.
SCENE_KINDS = ("free", "eye-in-hand")
EYE_IN_HAND_DIR = SCENES_DIR / "eye_in_hand"


def _scene_folder(kind: str) -> Path:
    if kind not in SCENE_KINDS:
        raise ValueError(f"unknown scene kind {kind!r}; choose one of {', '.join(SCENE_KINDS)}")
    return SCENES_DIR if kind == "free" else EYE_IN_HAND_DIR


def shipped_scenes(kind: str = "free") -> list[str]:
    """Names of the shipped scenes of ``kind`` ("free" or "eye-in-hand")."""
    return sorted(p.stem for p in _scene_folder(kind).glob("*.yaml"))


def _vector(value, size: int, where: str) -> np.ndarray:
    v = np.asarray(value, float)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{where} must be {size} finite numbers, got {value}")
    return v


def load_scene(name_or_path: str) -> Scene:
    """A scene by shipped name (``drake-rtvs scenes``) or YAML path, validated."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        candidates = [_scene_folder(kind) / f"{name_or_path}.yaml" for kind in SCENE_KINDS]
        path = next((p for p in candidates if p.exists()), None)
        if path is None:
            names = shipped_scenes("free") + shipped_scenes("eye-in-hand")
            raise ConfigError(f"unknown scene {name_or_path!r}; shipped scenes: "
                              f"{', '.join(names)}, or give a YAML path")
    config = load_typed(SceneConfig, path, "scene file")
    where = f"scene file {str(path)!r}"
    c = config.camera
    if c.width < 8 or c.height < 8 or not 1.0 < c.fov_y_deg < 179.0:
        raise ConfigError(f"{where}: camera needs width, height >= 8 and 1 < fov_y_deg < 179")
    has_poses = [config.initial_pose is not None, config.goal_pose is not None]
    arm = None
    if config.robot is not None:
        if any(has_poses):
            raise ConfigError(f"{where}: give either a robot block (eye-in-hand) or "
                              "initial_pose and goal_pose (free camera), not both")
        arm = _eye_in_hand(config.robot, where)
        poses = [camera_pose_of(arm, arm.q_initial), camera_pose_of(arm, arm.q_goal)]
    elif not all(has_poses):
        raise ConfigError(f"{where}: needs initial_pose and goal_pose (a free camera) or a "
                          "robot block (eye-in-hand)")
    else:
        poses = [_pose(getattr(config, key), f"{where}: {key}")
                 for key in ("initial_pose", "goal_pose")]
    if not config.objects:
        raise ConfigError(f"{where}: objects is empty")
    if config.protocol is not None:
        for key in ("distance_m", "angle_deg"):
            value = getattr(config.protocol, key)
            if value is not None:
                low, high = _vector(value, 2, f"{where}: protocol.{key}")
                if not 0 <= low <= high:
                    raise ConfigError(f"{where}: protocol.{key} must be [low, high] with "
                                      f"0 <= low <= high, got {value}")
    for k, obj in enumerate(config.objects):
        here = f"{where}: objects[{k}]"
        if (obj.box is None) == (obj.mesh is None):
            raise ConfigError(f"{here} needs exactly one of box or mesh")
        if obj.box is not None:
            size = _vector(obj.box, 3, f"{here}.box")
            if np.any(size <= 0):
                raise ConfigError(f"{here}.box sizes must be positive")
        _vector(obj.xyz, 3, f"{here}.xyz")
        _vector(obj.rpy_deg, 3, f"{here}.rpy_deg")
        for key in ("texture", "mesh"):
            value = getattr(obj, key)
            if value is not None and not resolve_asset(path, value, key == "texture").is_file():
                raise ConfigError(f"{here}.{key}: file {str(path.parent / value)!r} not found"
                                  + (f" (nor {str(TEXTURES_DIR / Path(value).name)!r})"
                                     if key == "texture" else ""))
    return Scene(path.stem, path, config, poses[0], poses[1], arm)


def _pose(pose: PoseConfig, where: str) -> np.ndarray:
    return pose_from_xyz_rpy(_vector(pose.xyz, 3, f"{where}.xyz"),
                             _vector(pose.rpy_deg, 3, f"{where}.rpy_deg"))


def _eye_in_hand(block: RobotCameraConfig, where: str) -> EyeInHand:
    from drake_base.robots import get_robot, known_robots

    if block.name not in known_robots():
        raise ConfigError(f"{where}: robot.name {block.name!r} is not a known robot "
                          f"({', '.join(known_robots())})")
    robot = get_robot(block.name)
    n = robot.num_positions
    q = {}
    for key in ("q_initial", "q_goal"):
        q[key] = _vector(getattr(block, key), n, f"{where}: robot.{key} ({block.name})")
        if not robot.within_limits(q[key]):
            raise ConfigError(f"{where}: robot.{key} is outside {block.name}'s joint limits "
                              f"[{np.round(robot.position_lower, 3).tolist()}, "
                              f"{np.round(robot.position_upper, 3).tolist()}]")
    return EyeInHand(block.name, q["q_initial"], q["q_goal"],
                     _pose(block.camera, f"{where}: robot.camera"))


def camera_pose_of(arm: EyeInHand, q) -> np.ndarray:
    """X_WC of the eye-in-hand camera at configuration ``q`` (forward kinematics)."""
    from drake_rtvs.eye_in_hand import camera_kinematics

    return camera_kinematics(arm.robot, arm.X_FC).pose(q)


def scene_bounds(scene: Scene) -> tuple[np.ndarray, np.ndarray] | None:
    """The axis-aligned box (lower, upper corners) holding the scene's boxes, or None."""
    corners = []
    for obj in scene.config.objects:
        if obj.box is not None:
            X = pose_from_xyz_rpy(obj.xyz, obj.rpy_deg)
            signs = np.array(np.meshgrid(*[[-0.5, 0.5]] * 3)).reshape(3, -1)
            corners.append((X[:3, :3] @ (signs * np.asarray(obj.box)[:, None])).T + X[:3, 3])
    if not corners:
        return None
    points = np.vstack(corners)
    return points.min(axis=0), points.max(axis=0)
