"""The problems: the task-space boxes targets are drawn from and the pick-and-place layouts
(the objects file, its validation, random layouts for benchmarks).

The objects file (YAML; ``drake-pickplace layout`` writes random ones)::

    start_q: [...]        # optional; default: the robot's nominal configuration
    depot: [x, y, z]      # optional; default: the flange position at start_q
    objects:
      - {pick: [x, y, z], place: [x, y, z]}

Boxes: ``seed`` (the method's), ``tabletop`` and ``robot``, each robot's own: its registry
entry's ``task_box``, or a box derived from its reach (:func:`reach_box`).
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

#: The name of each robot's own box (its registry entry's ``task_box`` or :func:`reach_box`).
ROBOT_BOX = "robot"
#: Every box by name; ``robot`` stands for each robot's own (:func:`get_box` with the robot).
BOXES = {box.name: box for box in (SEED_BOX, TABLETOP_BOX)} | {ROBOT_BOX: None}

#: The share of a derived box's sampled points that must be reachable.
REACH_BOX_REACHABLE = 0.97


def get_box(name: str, robot: "Robot | str | None" = None) -> TaskBox:
    """The box ``name``; ``robot`` (a Robot or its name) is needed for the ``robot`` box."""
    if name not in BOXES:
        raise ValueError(f"unknown box {name!r}; known boxes: {', '.join(BOXES)}")
    if name != ROBOT_BOX:
        return BOXES[name]
    if robot is None:
        raise ValueError(f"the {ROBOT_BOX!r} box is each robot's own: name the robot")
    from drake_base.robots import get_robot

    return robot_box(get_robot(robot) if isinstance(robot, str) else robot)


def robot_box(robot: Robot) -> TaskBox:
    """``robot``'s own box: the registry's ``task_box``, else :func:`reach_box`."""
    box = robot.config.task_box
    if box is not None:
        return TaskBox(ROBOT_BOX, tuple(map(float, box.lower)), tuple(map(float, box.upper)))
    return reach_box(robot)


def reach_box(robot: Robot, samples: int = 4000, probes: int = 200) -> TaskBox:
    """A box derived from the arm's reach, shaped like the method's seed box (on both sides of
    the arm, wider than deep): around the shoulder height (the median flange height over
    uniform configurations) and scaled by the reach R (the 95th percentile of the flange's
    distance from the shoulder), x in +-0.9 R, y in +-0.35 R, z from -0.2 R to +0.55 R about
    the shoulder (at least 0.05 R above the base); shrunk about its centre by 10% at a time until
    :data:`REACH_BOX_REACHABLE` of ``probes`` sampled points have an IK solution. Deterministic
    (seeded), cached per robot model."""
    key = (robot.name, repr(robot.config), samples, probes)
    if key not in _REACH_BOXES:
        _REACH_BOXES[key] = _reach_box(robot, samples, probes)
    return _REACH_BOXES[key]


_REACH_BOXES: dict[tuple, TaskBox] = {}


def _reach_box(robot: Robot, samples: int, probes: int) -> TaskBox:
    rng = np.random.default_rng(0)
    p = robot.fk(robot.random_configurations(samples, rng))
    shoulder = np.array([0.0, 0.0, float(np.median(p[:, 2]))])  # the base is the world origin
    reach = float(np.percentile(np.linalg.norm(p - shoulder, axis=1), 95))
    lower = shoulder + reach * np.array([-0.9, -0.35, -0.2])
    upper = shoulder + reach * np.array([0.9, 0.35, 0.55])
    lower[2] = max(lower[2], 0.05 * reach)
    centre = (lower + upper) / 2
    for _ in range(8):
        box = TaskBox(ROBOT_BOX, tuple(map(float, lower)), tuple(map(float, upper)))
        if reachable(robot, box.sample(probes, rng), rng=rng).mean() >= REACH_BOX_REACHABLE:
            break
        lower, upper = centre + 0.9 * (lower - centre), centre + 0.9 * (upper - centre)
    return TaskBox(ROBOT_BOX, tuple(round(float(v), 4) for v in lower),
                   tuple(round(float(v), 4) for v in upper))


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
    points, drawn = [], 0
    while len(points) < 2 * num_objects:
        if drawn >= 100 * (2 * num_objects) and len(points) < drawn // 1000 + 1:
            raise ValueError(f"the {box.name} box {list(box.lower)} - {list(box.upper)} m is out "
                             f"of {robot.name}'s reach ({len(points)} of {drawn} sampled points "
                             "reachable): choose another box (--box robot: the robot's own)")
        candidates = box.sample(2 * num_objects, rng)
        drawn += len(candidates)
        points += list(candidates[reachable(robot, candidates, rng=rng)])
    points = np.array(points[: 2 * num_objects])
    return make_layout(robot, points[:num_objects], points[num_objects:], check_reach=False)
