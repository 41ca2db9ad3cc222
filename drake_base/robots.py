"""The one description of a robot arm that every command takes by name.
Robots are data (``models/robots.yaml``): a model file, the frame welded to the world, the
end-effector frame, a nominal configuration and optionally a task-space box. :class:`Robot`
builds the MultibodyPlant, reads the limits from it, and offers fast batched forward kinematics
of the end-effector point.

A user's robots files add their entries to the shipped registry: the files named in
``$DRAKE_PLANNING_ROBOTS`` (several joined by ``os.pathsep``), which the commands'
``--robots-file`` extends (:func:`use_robots_file`; the variable carries it to worker
processes). A relative ``model_url`` (or ``pybullet_model``) in such a file is read from that
file's folder.
"""



import dataclasses
import os
from functools import cache, cached_property
from pathlib import Path

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from drake_base.kinematics import SerialChainKinematics
from drake_base.packages import MODELS_DIR, make_parser

ROBOTS_FILE = MODELS_DIR / "robots.yaml"
#: The environment variable naming a user's robots files (joined by ``os.pathsep``).
ROBOTS_ENV = "DRAKE_PLANNING_ROBOTS"


@dataclasses.dataclass
class TaskBoxConfig:
    """An axis-aligned box of flange positions in world (m): the robot's own task space."""

    lower: list[float] = dataclasses.field(default_factory=list)
    upper: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class GripperConfig:
    """A robot entry's gripper: its model, welded to the end-effector frame at ``xyz`` /
    ``rpy_deg`` (its ``base_frame`` in the flange frame), the tool centre point (between the
    fingertips) in its base frame, and its finger joints' positions open and closed (m)."""

    model_url: str = ""
    base_frame: str = ""
    xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    tcp_xyz: list[float] = dataclasses.field(default_factory=lambda: [0.0, 0.0, 0.0])
    open_positions: list[float] = dataclasses.field(default_factory=list)
    closed_positions: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class RobotConfig:
    """One entry of ``models/robots.yaml``."""

    name: str = ""
    model_url: str = ""
    base_frame: str = ""
    end_effector_frame: str = ""
    nominal_q: list[float] = dataclasses.field(default_factory=list)
    # The model PyBullet loads for its IK baseline: "pybullet_data:<path>" for a model PyBullet
    # ships, else a URL/path like model_url (default: model_url itself).
    pybullet_model: str = ""
    # The robot's task-space box (the ``robot`` box of the commands); default: derived from the
    # arm's reach (drake_pickplace.tasks.reach_box).
    task_box: TaskBoxConfig | None = None
    # The gripper mounted on the end-effector frame in a work cell (none: a bare flange).
    gripper: GripperConfig | None = None


@dataclasses.dataclass
class RobotsFile:
    robots: list[RobotConfig] = dataclasses.field(default_factory=list)


class Robot:
    """A fixed-base arm: its plant, limits, nominal configuration and end-effector kinematics."""

    def __init__(self, config: RobotConfig):
        self.config = config
        self.name = config.name
        plant = MultibodyPlant(time_step=0.0)
        self.add_to_plant(plant)
        plant.Finalize()
        self.plant = plant
        if len(config.nominal_q) != plant.num_positions():
            raise ValueError(f"robot {self.name!r}: nominal_q has {len(config.nominal_q)} "
                             f"entries, the model has {plant.num_positions()} positions")
        self.nominal_q = np.array(config.nominal_q, float)
        self.kinematics = SerialChainKinematics(plant, self.end_effector_frame(plant))

    # --- building -----------------------------------------------------------------------------
    def add_to_plant(self, plant: MultibodyPlant, scene_graph=None,
                     packages: dict[str, str] | None = None):
        """Adds the arm to ``plant`` (welded to the world) and returns its model instance;
        ``packages`` (name -> folder) overrides where packages are read from."""
        parser = make_parser(plant, scene_graph, packages)
        parser.SetAutoRenaming(True)
        url = self.config.model_url
        if url.startswith("package://"):
            (instance,) = parser.AddModels(url=url)
        elif (named := urdf_with_geometry_names(Path(url))) is not None:
            (instance,) = parser.AddModelsFromString(named, "urdf")
        else:
            (instance,) = parser.AddModels(file_name=str(Path(url)))
        base = plant.GetFrameByName(self.config.base_frame, instance)
        plant.WeldFrames(plant.world_frame(), base)
        return instance

    def add_gripper_to_plant(self, plant: MultibodyPlant, scene_graph=None,
                             packages: dict[str, str] | None = None):
        """Adds the robot's gripper (``config.gripper``), welded to the end-effector frame of
        the arm already in ``plant``; returns its model instance."""
        from pydrake.math import RigidTransform, RollPitchYaw

        gripper = self.config.gripper
        if gripper is None:
            raise ValueError(f"robot {self.name!r} has no gripper in its robots.yaml entry")
        parser = make_parser(plant, scene_graph, packages)
        parser.SetAutoRenaming(True)
        url = gripper.model_url
        (instance,) = (parser.AddModels(url=url) if url.startswith("package://")
                       else parser.AddModels(file_name=str(Path(url))))
        X = RigidTransform(RollPitchYaw(np.deg2rad(gripper.rpy_deg)), gripper.xyz)
        plant.WeldFrames(plant.GetFrameByName(self.config.end_effector_frame),
                         plant.GetFrameByName(gripper.base_frame, instance), X)
        return instance

    @property
    def X_ET(self) -> np.ndarray:
        """The tool centre point's pose in the end-effector (flange) frame (4x4): the gripper's
        mount, then ``tcp_xyz`` along its base frame; the identity without a gripper."""
        X = np.eye(4)
        gripper = self.config.gripper
        if gripper is None:
            return X
        from pydrake.math import RollPitchYaw

        X[:3, :3] = RollPitchYaw(np.deg2rad(gripper.rpy_deg)).ToRotationMatrix().matrix()
        X[:3, 3] = np.asarray(gripper.xyz) + X[:3, :3] @ np.asarray(gripper.tcp_xyz)
        return X

    @property
    def model_package(self) -> str | None:
        """The package the model file is read from (``package://NAME/...``), or None."""
        url = self.config.model_url
        return url[len("package://"):].partition("/")[0] if url.startswith("package://") \
            else None

    def add_to_builder(self, builder: DiagramBuilder, time_step: float = 0.0,
                       packages: dict[str, str] | None = None):
        """Adds plant + scene graph with this arm to ``builder``: (plant, scene_graph, instance).

        The plant is left un-finalized so callers can add more (targets, a camera)."""
        plant, scene_graph = AddMultibodyPlantSceneGraph(builder, time_step=time_step)
        instance = self.add_to_plant(plant, scene_graph, packages)
        return plant, scene_graph, instance

    def end_effector_frame(self, plant: MultibodyPlant | None = None):
        plant = self.plant if plant is None else plant
        return plant.GetFrameByName(self.config.end_effector_frame)

    # --- limits -------------------------------------------------------------------------------
    @property
    def num_positions(self) -> int:
        return self.plant.num_positions()

    @cached_property
    def joint_names(self) -> list[str]:
        names = []
        for index in self.plant.GetJointIndices():
            joint = self.plant.get_joint(index)
            if joint.num_positions() == 1:
                names.append(joint.name())
        return names

    @cached_property
    def position_lower(self) -> np.ndarray:
        return np.asarray(self.plant.GetPositionLowerLimits(), float)

    @cached_property
    def position_upper(self) -> np.ndarray:
        return np.asarray(self.plant.GetPositionUpperLimits(), float)

    @cached_property
    def velocity_limit(self) -> np.ndarray:
        """Symmetric joint speed limits (rad/s)."""
        return np.asarray(self.plant.GetVelocityUpperLimits(), float)

    @cached_property
    def acceleration_limit(self) -> np.ndarray:
        """Symmetric joint acceleration limits (rad/s^2), from the model's drake:acceleration."""
        a = np.asarray(self.plant.GetAccelerationUpperLimits(), float)
        if not np.all(np.isfinite(a)):
            raise ValueError(f"robot {self.name!r}: the model gives no acceleration limits")
        return a

    def within_limits(self, q, tol: float = 1e-9) -> bool:
        """True when every configuration in ``q`` ((n,) or (..., n)) is inside the position
        limits, to ``tol`` rad."""
        q = np.asarray(q, float)
        return bool(np.all(q >= self.position_lower - tol)
                    and np.all(q <= self.position_upper + tol))

    def random_configurations(self, count: int, rng: np.random.Generator) -> np.ndarray:
        """Uniform samples inside the joint position limits, (count, n)."""
        return rng.uniform(self.position_lower, self.position_upper, (count, self.num_positions))

    # --- kinematics ---------------------------------------------------------------------------
    def fk(self, q) -> np.ndarray:
        """End-effector point in world for one (n,) or many (B, n) configurations."""
        return self.kinematics.position(q)

    def fk_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """End-effector point and its translational Jacobian (3, n), batched like :meth:`fk`."""
        return self.kinematics.position_and_jacobian(q)

    def describe(self) -> str:
        """A human-readable table of joints and limits."""
        lines = [f"{self.name}: {self.num_positions} joints, end effector "
                 f"{self.config.end_effector_frame!r}, model {self.config.model_url}"]
        lines.append(f"  {'joint':<16}{'lower':>9}{'upper':>9}{'vel':>8}{'acc':>8}{'nominal':>9}")
        for i, name in enumerate(self.joint_names):
            lines.append(
                f"  {name:<16}{self.position_lower[i]:>9.4f}{self.position_upper[i]:>9.4f}"
                f"{self.velocity_limit[i]:>8.3f}{self.acceleration_limit[i]:>8.2f}"
                f"{self.nominal_q[i]:>9.3f}"
            )
        return "\n".join(lines)


def urdf_with_geometry_names(path: Path) -> str | None:
    """The URDF at ``path`` with a name for every unnamed (or, within its link, repeated)
    ``<visual>`` and ``<collision>`` (``LINK_visual_K``, ``LINK_collision_K``) and its relative
    mesh files made absolute, or None when the file needs none of that (or is no URDF).
    Drake names unnamed geometry after its shape (``ROBOT::Cylinder``), which can clash in a
    viewer's scene; given names never do."""
    import xml.etree.ElementTree as ET

    if path.suffix.lower() != ".urdf":
        return None
    ET.register_namespace("drake", "http://drake.mit.edu")  # keeps drake:acceleration as is
    try:
        root = ET.parse(path).getroot()
    except ET.ParseError:  # e.g. an undeclared drake: prefix: Drake reads it as it is
        return None
    renamed = False
    for link in root.iter("link"):
        for role in ("visual", "collision"):
            seen: set[str] = set()
            for k, element in enumerate(link.findall(role)):
                name = element.get("name")
                if not name or name in seen:
                    element.set("name", f"{link.get('name')}_{role}_{k}")
                    renamed = True
                seen.add(element.get("name"))
    if not renamed:
        return None
    for mesh in root.iter("mesh"):
        filename = mesh.get("filename", "")
        if filename and "://" not in filename and not Path(filename).is_absolute():
            mesh.set("filename", str((path.parent / filename).resolve()))
    return ET.tostring(root, encoding="unicode")


def user_robots_files() -> list[Path]:
    """The user's robots files named in ``$DRAKE_PLANNING_ROBOTS``, in order."""
    value = os.environ.get(ROBOTS_ENV, "")
    return [Path(part).expanduser().resolve() for part in value.split(os.pathsep) if part]


def use_robots_file(path: str | os.PathLike) -> None:
    """Adds the robots file ``path`` to this process's registry (and its workers', through
    ``$DRAKE_PLANNING_ROBOTS``); a missing or invalid file fails here, naming it."""
    path = Path(path).expanduser().resolve()
    _read_robots_file(path)  # fails early, naming the file
    files = user_robots_files()
    if path not in files:
        os.environ[ROBOTS_ENV] = os.pathsep.join(str(p) for p in [*files, path])


def _resolve_relative(url: str, folder: Path) -> str:
    if not url or "://" in url or ":" in url.split("/")[0] or Path(url).is_absolute():
        return url  # package:// URLs, pybullet_data:..., absolute paths
    return str((folder / url).resolve())


def _read_robots_file(path: Path) -> list[RobotConfig]:
    if not path.is_file():
        raise FileNotFoundError(f"robots file {str(path)!r} does not exist (from --robots-file "
                                f"or ${ROBOTS_ENV})")
    try:
        data = yaml_load_typed(schema=RobotsFile, filename=str(path))
    except RuntimeError as e:
        raise ValueError(f"robots file {str(path)!r}: {e}") from None
    configs = []
    for k, config in enumerate(data.robots):
        where = f"robots file {str(path)!r}: robots[{k}]"
        for key in ("name", "model_url", "base_frame", "end_effector_frame"):
            if not getattr(config, key):
                raise ValueError(f"{where}: {key} is missing")
        if config.task_box is not None:
            box = config.task_box
            if len(box.lower) != 3 or len(box.upper) != 3 or any(
                    lo >= hi for lo, hi in zip(box.lower, box.upper)):
                raise ValueError(f"{where} ({config.name}): task_box needs lower and upper, "
                                 f"3 numbers each, lower < upper")
        config.model_url = _resolve_relative(config.model_url, path.parent)
        config.pybullet_model = _resolve_relative(config.pybullet_model, path.parent)
        if "://" not in config.model_url and not Path(config.model_url).is_file():
            raise ValueError(f"{where} ({config.name}): model_url {config.model_url!r} "
                             f"does not exist")
        configs.append(config)
    return configs


@cache
def _configs_of(files: tuple[tuple[Path, float], ...]) -> dict[str, tuple[RobotConfig, Path]]:
    out: dict[str, tuple[RobotConfig, Path]] = {}
    for path, _ in files:
        for config in _read_robots_file(path):
            if config.name in out:
                raise ValueError(f"robot {config.name!r} is defined twice: in "
                                 f"{str(out[config.name][1])!r} and {str(path)!r}")
            out[config.name] = (config, path)
    return out


def load_robot_configs(path: Path | None = None) -> dict[str, RobotConfig]:
    """The registry: the entries of ``path``, or by default of the shipped
    ``models/robots.yaml`` and the user's robots files (:func:`user_robots_files`)."""
    paths = [Path(path)] if path is not None else [ROBOTS_FILE, *user_robots_files()]
    key = tuple((p, p.stat().st_mtime if p.is_file() else -1.0) for p in paths)
    return {name: dataclasses.replace(config) for name, (config, _) in _configs_of(key).items()}


def known_robots() -> list[str]:
    return sorted(load_robot_configs())


@cache
def _robot_of(name: str, key: str) -> Robot:
    return Robot(load_robot_configs()[name])


def get_robot(name: str) -> Robot:
    """The robot called ``name`` (cached per entry); a clear error lists the known names
    otherwise."""
    configs = load_robot_configs()
    if name not in configs:
        raise ValueError(f"unknown robot {name!r}; known robots: {', '.join(sorted(configs))}"
                         f" (add one with --robots-file FILE or ${ROBOTS_ENV})")
    return _robot_of(name, repr(configs[name]))
