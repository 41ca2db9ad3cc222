"""Work cells as data: a robot with its gripper, a table, obstacles and the objects to move.

A cell file (YAML, read with the project's typed loader; errors name the file and the key)::

    robot: panda                  # a robots.yaml entry; its gripper comes with the entry
    description: "..."
    table: {box: [1.4, 1.6, 0.04], xyz: [0.35, 0.0, -0.02]}        # the top at z = 0
    obstacles:
      - {box: [lx, ly, lz], xyz: [x, y, z], rpy_deg: [r, p, y]}
      - {cylinder: [radius, length], xyz: [x, y, z], rpy_deg: [r, p, y]}
    objects:
      - {box: [0.04, 0.04, 0.08], pick: {xyz: [x, y, z], yaw_deg: 0},
         place: {xyz: [x, y, z], yaw_deg: 90}}
    start_q: [...]                # optional; default: the robot's nominal configuration

An object's ``xyz`` is its centre at the pick and at the place; the grasp is top-down at the
centre, the hand pointing down (-z), its fingers closing across the object's yaw. The shipped
cells (``models/cells/``, ``drake-pickplace cells``) are written by ``drake-pickplace
make-cells``.
"""


from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drake_base.config import ConfigError, load_typed
from drake_base.packages import MODELS_DIR

CELLS_DIR = MODELS_DIR / "cells"


@dataclass
class ShapeConfig:
    """A box (``box: [lx, ly, lz]``) or a cylinder (``cylinder: [radius, length]``, along its
    z axis) at ``xyz`` (its centre) turned by ``rpy_deg``."""

    box: list[float] | None = None
    cylinder: list[float] | None = None
    xyz: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])
    rpy_deg: list[float] = field(default_factory=lambda: [0.0, 0.0, 0.0])


@dataclass
class PlacementConfig:
    xyz: list[float] = field(default_factory=list)
    yaw_deg: float = 0.0


@dataclass
class ObjectConfig:
    box: list[float] = field(default_factory=list)
    pick: PlacementConfig = field(default_factory=PlacementConfig)
    place: PlacementConfig = field(default_factory=PlacementConfig)


@dataclass
class CellConfig:
    robot: str = ""
    description: str = ""
    table: ShapeConfig | None = None
    obstacles: list[ShapeConfig] = field(default_factory=list)
    objects: list[ObjectConfig] = field(default_factory=list)
    start_q: list[float] | None = None


@dataclass(frozen=True)
class Shape:
    """A validated primitive: ``kind`` "box" (``size`` lx, ly, lz) or "cylinder" (radius,
    length), its pose X_WS (4x4)."""

    name: str
    kind: str
    size: tuple[float, ...]
    X_WS: np.ndarray

    def drake_shape(self):
        from pydrake.geometry import Box, Cylinder

        return Box(*self.size) if self.kind == "box" else Cylinder(*self.size)


@dataclass(frozen=True)
class CellObject:
    """An object: its box size and its poses (centre, yaw about z) at the pick and the
    place."""

    index: int
    size: tuple[float, float, float]
    X_W_pick: np.ndarray
    X_W_place: np.ndarray

    def shape(self, at: str) -> Shape:
        """The object as a :class:`Shape` standing at ``at`` ("pick" or "place")."""
        X = self.X_W_pick if at == "pick" else self.X_W_place
        return Shape(f"object_{self.index}_{at}", "box", self.size, X)


@dataclass(frozen=True)
class Cell:
    """A validated work cell (see the module's docstring)."""

    name: str
    path: Path
    config: CellConfig
    robot: str
    fixed: tuple[Shape, ...]  # the table and the obstacles
    objects: tuple[CellObject, ...]
    start_q: np.ndarray
    #: the cell a random layout of this one was drawn in (its table and obstacles), or "" (own)
    drawn_from: str = ""

    @property
    def value_cell(self) -> str:
        """The cell whose own learned value serves this one: the one it was drawn in (the
        ground truth leaves the objects out), else itself."""
        return self.drawn_from or self.name

    @property
    def picks(self) -> np.ndarray:
        return np.array([o.X_W_pick[:3, 3] for o in self.objects]).reshape(-1, 3)

    @property
    def places(self) -> np.ndarray:
        return np.array([o.X_W_place[:3, 3] for o in self.objects]).reshape(-1, 3)


def pose(xyz, rpy_deg) -> np.ndarray:
    from pydrake.math import RigidTransform, RollPitchYaw

    return RigidTransform(RollPitchYaw(np.deg2rad(rpy_deg)), np.asarray(xyz, float)).GetAsMatrix4()


def _vector(value, size: int, where: str, positive: bool = False) -> np.ndarray:
    v = np.asarray(value, float) if value is not None else np.zeros(0)
    if v.shape != (size,) or not np.all(np.isfinite(v)):
        raise ConfigError(f"{where} must be {size} finite numbers, got {value}")
    if positive and not np.all(v > 0):
        raise ConfigError(f"{where} must be positive, got {value}")
    return v


def _shape(config: ShapeConfig, name: str, where: str) -> Shape:
    if (config.box is None) == (config.cylinder is None):
        raise ConfigError(f"{where}: give exactly one of box: [lx, ly, lz] or "
                          "cylinder: [radius, length]")
    if config.box is not None:
        kind, size = "box", _vector(config.box, 3, f"{where}.box", positive=True)
    else:
        kind, size = "cylinder", _vector(config.cylinder, 2, f"{where}.cylinder", positive=True)
    X = pose(_vector(config.xyz, 3, f"{where}.xyz"), _vector(config.rpy_deg, 3,
                                                              f"{where}.rpy_deg"))
    return Shape(name, kind, tuple(map(float, size)), X)


def _placement(config: PlacementConfig, where: str) -> np.ndarray:
    return pose(_vector(config.xyz, 3, f"{where}.xyz"), [0.0, 0.0, float(config.yaw_deg)])


def load_cell(name_or_path: str | Path) -> Cell:
    """A shipped cell by name or a cell file by path, validated (errors name the file and the
    key)."""
    from drake_base.robots import get_robot, known_robots

    path = Path(name_or_path)
    if not path.suffix:
        path = CELLS_DIR / f"{name_or_path}.yaml"
        if not path.is_file():
            raise ConfigError(f"unknown cell {str(name_or_path)!r}; shipped cells: "
                              f"{', '.join(shipped_cells())}, or give a YAML path")
    config = load_typed(CellConfig, path, "cell file")
    where = f"cell file {str(path)!r}"
    if config.robot not in known_robots():
        raise ConfigError(f"{where}: robot {config.robot!r} is not a known robot "
                          f"({', '.join(known_robots())})")
    robot = get_robot(config.robot)
    if robot.config.gripper is None:
        raise ConfigError(f"{where}: robot {config.robot!r} has no gripper in robots.yaml")
    fixed = []
    if config.table is not None:
        fixed.append(_shape(config.table, "table", f"{where}: table"))
    fixed += [_shape(o, f"obstacle_{k}", f"{where}: obstacles[{k}]")
              for k, o in enumerate(config.obstacles)]
    if not config.objects:
        raise ConfigError(f"{where}: objects is empty; a cell moves at least one object")
    objects = []
    for k, o in enumerate(config.objects):
        at = f"{where}: objects[{k}]"
        size = _vector(o.box, 3, f"{at}.box", positive=True)
        objects.append(CellObject(k, tuple(map(float, size)), _placement(o.pick, f"{at}.pick"),
                                  _placement(o.place, f"{at}.place")))
    if config.start_q is None:
        start_q = robot.nominal_q.copy()
    else:
        start_q = _vector(config.start_q, robot.num_positions, f"{where}: start_q")
        if not robot.within_limits(start_q):
            raise ConfigError(f"{where}: start_q is outside {config.robot}'s joint limits")
    return Cell(path.stem, path, config, config.robot, tuple(fixed), tuple(objects), start_q)


def shipped_cells(robot: str | None = None) -> list[str]:
    """The shipped cells' names (of ``robot``'s, or every one)."""
    names = sorted(p.stem for p in CELLS_DIR.glob("*.yaml")) if CELLS_DIR.is_dir() else []
    if robot is None:
        return names
    return [n for n in names if load_cell(n).robot == robot]


def cell_yaml(config: CellConfig) -> str:
    """The YAML text of ``config``, one shape or object per line."""

    def numbers(values) -> str:
        return "[" + ", ".join(f"{float(v):.4g}" for v in values) + "]"

    def shape(s: ShapeConfig) -> str:
        kind = f"box: {numbers(s.box)}" if s.box is not None \
            else f"cylinder: {numbers(s.cylinder)}"
        rpy = f", rpy_deg: {numbers(s.rpy_deg)}" if any(s.rpy_deg) else ""
        return f"{{{kind}, xyz: {numbers(s.xyz)}{rpy}}}"

    lines = [f"robot: {config.robot}", f"description: {config.description!r}"]
    if config.table is not None:
        lines.append(f"table: {shape(config.table)}")
    lines.append("obstacles:" + ("" if config.obstacles else " []"))
    lines += [f"  - {shape(o)}" for o in config.obstacles]
    lines.append("objects:")
    for o in config.objects:
        lines.append(f"  - {{box: {numbers(o.box)}, "
                     f"pick: {{xyz: {numbers(o.pick.xyz)}, yaw_deg: {o.pick.yaw_deg:g}}}, "
                     f"place: {{xyz: {numbers(o.place.xyz)}, yaw_deg: {o.place.yaw_deg:g}}}}}")
    if config.start_q is not None:
        lines.append(f"start_q: {numbers(config.start_q)}")
    return "\n".join(lines) + "\n"
