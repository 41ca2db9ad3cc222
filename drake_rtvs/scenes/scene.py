"""Visual-servoing scenes as data: a YAML file read into typed dataclasses, then into Drake.

    camera: {width: 512, height: 384, fov_y_deg: 73.7}
    initial_pose: {xyz: [x, y, z], rpy_deg: [r, p, y]}   # X_WC, the camera frame in world
    goal_pose:    {xyz: [x, y, z], rpy_deg: [r, p, y]}
    objects:
      - {box: [sx, sy, sz], xyz: [...], rpy_deg: [...], texture: image.png}
      - {mesh: model.obj, xyz: [...], rpy_deg: [...], scale: 1.0}

Camera frame as in Drake (+z optical axis, +x right, +y down); rpy is Drake's RollPitchYaw.
Texture and mesh paths are relative to the YAML file.
"""

import dataclasses
from pathlib import Path

import numpy as np

from drake_base.config import ConfigError, load_typed
from drake_base.packages import MODELS_DIR
from drake_rtvs.se3 import pose_from_xyz_rpy

SCENES_DIR = MODELS_DIR / "scenes"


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
class SceneConfig:
    camera: CameraConfig = dataclasses.field(default_factory=CameraConfig)
    initial_pose: PoseConfig = dataclasses.field(default_factory=PoseConfig)
    goal_pose: PoseConfig = dataclasses.field(default_factory=PoseConfig)
    objects: list[ObjectConfig] = dataclasses.field(default_factory=list)
    description: str = ""


@dataclasses.dataclass
class Scene:
    """A validated scene: its config, folder (for relative paths) and poses as 4x4 matrices."""

    name: str
    path: Path
    config: SceneConfig
    X_WC_initial: np.ndarray
    X_WC_goal: np.ndarray

    def resolve(self, relative: str) -> Path:
        return (self.path.parent / relative).resolve()


def shipped_scenes() -> list[str]:
    return sorted(p.stem for p in SCENES_DIR.glob("*.yaml"))


def _vector(value, size: int, where: str) -> np.ndarray:
    v = np.asarray(value, float)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{where} must be {size} finite numbers, got {value}")
    return v


def load_scene(name_or_path: str) -> Scene:
    """A scene by shipped name (``drake-rtvs scenes``) or YAML path, validated."""
    path = Path(name_or_path)
    if not path.suffix and not path.exists():
        path = SCENES_DIR / f"{name_or_path}.yaml"
        if not path.exists():
            raise ConfigError(f"unknown scene {name_or_path!r}; shipped scenes: "
                              f"{', '.join(shipped_scenes())}, or give a YAML path")
    config = load_typed(SceneConfig, path, "scene file")
    where = f"scene file {str(path)!r}"
    c = config.camera
    if c.width < 8 or c.height < 8 or not 1.0 < c.fov_y_deg < 179.0:
        raise ConfigError(f"{where}: camera needs width, height >= 8 and 1 < fov_y_deg < 179")
    poses = []
    for key in ("initial_pose", "goal_pose"):
        pose = getattr(config, key)
        poses.append(pose_from_xyz_rpy(_vector(pose.xyz, 3, f"{where}: {key}.xyz"),
                                       _vector(pose.rpy_deg, 3, f"{where}: {key}.rpy_deg")))
    if not config.objects:
        raise ConfigError(f"{where}: objects is empty")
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
            if value is not None and not (path.parent / value).is_file():
                raise ConfigError(f"{here}.{key}: file {str(path.parent / value)!r} not found")
    return Scene(path.stem, path, config, poses[0], poses[1])
