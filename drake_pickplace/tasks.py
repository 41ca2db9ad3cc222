"""The problems: the task-space boxes targets are drawn from and the pick-and-place layouts
(the objects file, its validation, random layouts for benchmarks).

The objects file (YAML)::

    start_q: [...]        # optional; default: the robot's nominal configuration
    depot: [x, y, z]      # optional; default: the flange position at start_q
    objects:
      - {pick: [x, y, z], place: [x, y, z]}
"""

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from drake_base.atomic_io import save_text
from drake_base.config import ConfigError, load_typed
from drake_base.robots import Robot
from drake_pickplace.ik.seeds import reachable


@dataclass(frozen=True)
class TaskBox:
    """An axis-aligned box of end-effector positions (world frame, metres)."""

    name: str
    lower: tuple[float, float, float]
    upper: tuple[float, float, float]

    def sample(self, count: int, rng: np.random.Generator) -> np.ndarray:
        return rng.uniform(self.lower, self.upper, (count, 3))


#: The method's box (thesis section 4.2.3): objects on both sides of the robot.
SEED_BOX = TaskBox("seed", (-0.8, -0.3, 0.2), (0.8, 0.3, 0.8))
#: A table top in front of the robot, within reach of both arms.
TABLETOP_BOX = TaskBox("tabletop", (0.3, -0.3, 0.1), (0.65, 0.3, 0.4))

BOXES = {box.name: box for box in (SEED_BOX, TABLETOP_BOX)}


def get_box(name: str) -> TaskBox:
    if name not in BOXES:
        raise ValueError(f"unknown box {name!r}; known boxes: {', '.join(BOXES)}")
    return BOXES[name]


@dataclasses.dataclass
class ObjectSpec:
    pick: list[float] = dataclasses.field(default_factory=list)
    place: list[float] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class LayoutFile:
    start_q: list[float] | None = None
    depot: list[float] | None = None
    objects: list[ObjectSpec] = dataclasses.field(default_factory=list)


@dataclasses.dataclass
class Layout:
    """A validated task: where the arm starts and what it must move where."""

    start_q: np.ndarray
    depot: np.ndarray
    picks: np.ndarray  # (M, 3)
    places: np.ndarray  # (M, 3)

    @property
    def num_objects(self) -> int:
        return len(self.picks)

    def to_yaml(self) -> str:
        def fmt(v):
            return "[" + ", ".join(f"{x:.6f}" for x in v) + "]"

        lines = [f"start_q: {fmt(self.start_q)}", f"depot: {fmt(self.depot)}", "objects:"]
        lines += [f"  - {{pick: {fmt(p)}, place: {fmt(q)}}}" for p, q in zip(self.picks,
                                                                           self.places)]
        return "\n".join(lines) + "\n"

    def save(self, path) -> None:
        save_text(path, self.to_yaml())


def _point(value, where: str) -> np.ndarray:
    p = np.asarray(value, float)
    if p.shape != (3,):
        raise ConfigError(f"{where} must be [x, y, z], got {value}")
    if not np.all(np.isfinite(p)):
        raise ConfigError(f"{where} holds a non-finite number: {value}")
    return p


def make_layout(robot: Robot, picks, places, start_q=None, depot=None, where: str = "layout",
                check_reach: bool = True) -> Layout:
    """Validates a layout: shapes, finite numbers, limits and reachability, naming the object."""
    if len(picks) == 0:
        raise ConfigError(f"{where}: no objects")
    q = robot.nominal_q.copy() if start_q is None else np.asarray(start_q, float)
    if q.shape != (robot.num_positions,) or not np.all(np.isfinite(q)):
        raise ConfigError(f"{where}: start_q must be {robot.num_positions} finite numbers")
    if np.any(q < robot.position_lower) or np.any(q > robot.position_upper):
        raise ConfigError(f"{where}: start_q is outside {robot.name}'s joint limits")
    depot = robot.fk(q) if depot is None else _point(depot, f"{where}: depot")
    picks = np.array([_point(p, f"{where}: object {k} pick") for k, p in enumerate(picks)])
    places = np.array([_point(p, f"{where}: object {k} place") for k, p in enumerate(places)])
    if check_reach:
        names = ["depot"] + [f"object {k} {kind}" for kind in ("pick", "place")
                             for k in range(len(picks))]
        ok = reachable(robot, np.vstack([depot[None], picks, places]))
        if not ok.all():
            bad = [n for n, good in zip(names, ok) if not good]
            raise ConfigError(f"{where}: unreachable for {robot.name}: {', '.join(bad)}")
    return Layout(q, depot, picks, places)


def load_layout(path, robot: Robot) -> Layout:
    data = load_typed(LayoutFile, path, "objects file")
    return make_layout(robot, [o.pick for o in data.objects], [o.place for o in data.objects],
                       data.start_q, data.depot, where=f"objects file {str(Path(path))!r}")


def random_layout(robot: Robot, num_objects: int, box: TaskBox, rng: np.random.Generator
                  ) -> Layout:
    """``num_objects`` random reachable picks and places in ``box``, from the nominal pose."""
    points = []
    while len(points) < 2 * num_objects:
        candidates = box.sample(2 * num_objects, rng)
        points += list(candidates[reachable(robot, candidates, rng=rng)])
    points = np.array(points[: 2 * num_objects])
    return make_layout(robot, points[:num_objects], points[num_objects:], check_reach=False)
