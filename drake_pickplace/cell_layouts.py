"""Random layouts in a work cell: objects standing on its free surfaces.

The surfaces are the top faces of the cell's upright boxes (the table, platforms, shelves; a
bin's floor is the table inside it). An object's pick and place are drawn on them, area-weighted,
its yaw uniform; a draw is kept when the object's footprint (with :data:`GAP`) meets no obstacle
and no other object's pick or place, it lies within the arm's horizontal reach, and the hand
reaches it top-down: a grasp :data:`~drake_pickplace.ik.grasps.APPROACH_HEIGHT` above it and the
line down the hand's axis collision-free with every other pick and place standing (either grasp
yaw), and the earlier poses near it keep theirs. Seeded and deterministic.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from drake_pickplace.cells import Cell, CellObject, ObjectConfig, PlacementConfig, pose

#: The gap (m) between an object's footprint and any obstacle's or other object's.
GAP = 0.03
#: The objects' size when the cell has none to copy (m).
DEFAULT_SIZE = (0.04, 0.04, 0.08)
#: Draws per pick or place before the layout counts as impossible.
MAX_DRAWS = 300
#: A new pose re-checks the approaches of the earlier ones this near it (m, horizontally): the
#: hand is wider than the objects.
NEIGHBOUR_RADIUS = 0.3
#: Objects lie between these fractions of the arm's horizontal reach from its base axis (nearer
#: the arm folds over its base, farther it stretches out: both near-singular top-down).
REACH_FRACTIONS = (0.4, 0.85)


@dataclasses.dataclass(frozen=True)
class Surface:
    """A free surface: the top face of an upright box, centre ``xyz``, z up, turned by ``yaw``
    about z, half extents ``half`` (x, y) in its own frame."""

    xyz: np.ndarray
    yaw: float
    half: np.ndarray

    @property
    def area(self) -> float:
        return float(4 * self.half[0] * self.half[1])


def surfaces(cell: Cell) -> list[Surface]:
    """The cell's surfaces: the top faces of its upright boxes."""
    out = []
    for shape in cell.fixed:
        R = shape.X_WS[:3, :3]
        if shape.kind != "box" or abs(R[2, 2] - 1.0) > 1e-9:
            continue
        size = np.asarray(shape.size)
        top = shape.X_WS[:3, 3] + np.array([0.0, 0.0, size[2] / 2])
        out.append(Surface(top, float(np.arctan2(R[1, 0], R[0, 0])), size[:2] / 2))
    return out


def aabb(shape) -> tuple[np.ndarray, np.ndarray]:
    """The world-aligned bounding box (lower, upper) of a cell shape."""
    size = np.asarray(shape.size, float)
    half = size / 2 if shape.kind == "box" else np.array([size[0], size[0], size[1] / 2])
    extent = np.abs(shape.X_WS[:3, :3]) @ half
    return shape.X_WS[:3, 3] - extent, shape.X_WS[:3, 3] + extent


def horizontal_reach(robot, samples: int = 2000) -> float:
    """The 95th percentile of the flange's horizontal distance from the base axis over uniform
    configurations (seeded)."""
    p = robot.fk(robot.random_configurations(samples, np.random.default_rng(0)))
    return float(np.percentile(np.hypot(p[:, 0], p[:, 1]), 95))


class CellLayouts:
    """Draws random layouts of ``cell`` (see the module docstring); one collision model and one
    planner's grasp search, reused for every layout."""

    def __init__(self, cell: Cell, planner=None):
        from drake_pickplace.execution.cell_planning import CellPlanner

        self.cell = cell
        self.planner = planner or CellPlanner(cell, "jac-ik")  # (only its grasp search is used)
        self.surfaces = [s for s in surfaces(cell) if s.area > 0]
        if not self.surfaces:
            raise ValueError(f"cell {cell.name!r}: no upright box to stand objects on")
        self.boxes = [aabb(s) for s in cell.fixed]
        self.reach = horizontal_reach(self.planner.robot)
        self.size = cell.objects[0].size if cell.objects else DEFAULT_SIZE

    def layout(self, count: int, seed: int) -> Cell:
        """The cell with ``count`` random objects instead of its own (named
        ``<cell>_<count>_<seed>``); raises ValueError where they do not fit."""
        if count < 1:
            raise ValueError(f"count: need at least one object, got {count}")
        rng = np.random.default_rng(seed)
        poses: list[np.ndarray] = []  # every pick and place drawn so far
        objects, configs = [], []
        for k in range(count):
            pick = self._draw(rng, poses, f"object {k}'s pick")
            poses.append(pick)
            place = self._draw(rng, poses, f"object {k}'s place")
            poses.append(place)
            objects.append(CellObject(k, tuple(self.size), pick, place))
            configs.append(ObjectConfig(list(self.size), _placement(pick), _placement(place)))
        config = dataclasses.replace(self.cell.config, objects=configs,
                                     description=f"{self.cell.config.description} "
                                                 f"({count} random objects, seed {seed})")
        return dataclasses.replace(self.cell, name=f"{self.cell.name}_{count}_{seed}",
                                   drawn_from=self.cell.value_cell,
                                   config=config, objects=tuple(objects))

    def _draw(self, rng: np.random.Generator, poses: list[np.ndarray], what: str) -> np.ndarray:
        areas = np.array([s.area for s in self.surfaces])
        radius = float(np.hypot(*self.size[:2])) / 2
        for _ in range(MAX_DRAWS):
            surface = self.surfaces[rng.choice(len(areas), p=areas / areas.sum())]
            inner = surface.half - radius - GAP
            if np.any(inner <= 0):
                continue
            local = rng.uniform(-inner, inner)
            c, s = np.cos(surface.yaw), np.sin(surface.yaw)
            xy = surface.xyz[:2] + np.array([c * local[0] - s * local[1],
                                             s * local[0] + c * local[1]])
            distance = float(np.hypot(*xy))
            if not (REACH_FRACTIONS[0] * self.reach <= distance <= REACH_FRACTIONS[1] * self.reach):
                continue
            X = pose([xy[0], xy[1], surface.xyz[2] + self.size[2] / 2],
                     [0.0, 0.0, float(rng.uniform(-180.0, 180.0))])
            if self._footprint_free(X, radius, poses) and self._graspable(X, poses):
                return X
        raise ValueError(f"cell {self.cell.name!r}: found no free, reachable spot for {what} "
                         f"in {MAX_DRAWS} draws (too many objects for its surfaces?)")

    def _footprint_free(self, X: np.ndarray, radius: float, poses: list[np.ndarray]) -> bool:
        centre, half = X[:3, 3], np.array([radius, radius, self.size[2] / 2])
        lower, upper = centre - half - GAP, centre + half + GAP
        lower[2] = centre[2] - half[2] + 1e-6  # (standing on its surface is not a contact)
        for box_lower, box_upper in self.boxes:
            if np.all(lower < box_upper) and np.all(upper > box_lower):
                return False
        return all(np.hypot(*(p[:2, 3] - centre[:2])) >= 2 * radius + GAP for p in poses)

    def _graspable(self, X: np.ndarray, poses: list[np.ndarray]) -> bool:
        """Whether the hand reaches X top-down (an approach down its axis, the others
        standing), and every earlier pose within :data:`NEIGHBOUR_RADIUS` still does with X's
        object there too."""
        if not self._approachable(X, poses):
            return False
        for i, P in enumerate(poses):
            if np.hypot(*(P[:2, 3] - X[:2, 3])) <= NEIGHBOUR_RADIUS:
                if not self._approachable(P, [*poses[:i], *poses[i + 1:], X]):
                    return False
        return True

    def _approachable(self, X: np.ndarray, others: list[np.ndarray]) -> bool:
        planner, model = self.planner, self.planner.model
        standing = tuple(CellObject(i, tuple(self.size), p, p) for i, p in enumerate(others))
        model.cell = dataclasses.replace(self.cell, objects=standing)
        everyone = (frozenset(), None)
        return bool(planner.approach_lines(X, self.cell.start_q, everyone, everyone)
                    or planner.approach_lines(X, self.cell.start_q, everyone, everyone,
                                              candidates=None))


def _placement(X: np.ndarray) -> PlacementConfig:
    yaw = float(np.degrees(np.arctan2(X[1, 0], X[0, 0])))
    return PlacementConfig([float(v) for v in X[:3, 3]], round(yaw, 6))
