"""The shipped work cells (``models/cells/``), written by ``drake-pickplace make-cells``.

Four per robot, the arm standing at the origin on a table whose top is z = 0: an open table, two
bins (pick from one, place into the other), a raised platform to place on, and a cluttered
table with posts between the picks and the places. The objects are 4 x 4 x 8 cm boxes. Every
cell is checked before it is written (:func:`check_cell`): each object's grasp and the
pre-grasp 10 cm above it, at the pick and at the place, have a collision-free configuration.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_pickplace.cells import (
    CELLS_DIR,
    CellConfig,
    ObjectConfig,
    PlacementConfig,
    ShapeConfig,
    cell_yaml,
    load_cell,
)

TABLE = ShapeConfig(box=[1.4, 1.6, 0.04], xyz=[0.35, 0.0, -0.02])
OBJECT = [0.04, 0.04, 0.08]


def _objects(picks, places, yaw_pick=0.0, yaw_place=90.0, z_pick=0.0, z_place=0.0):
    h = OBJECT[2] / 2
    return [ObjectConfig(box=list(OBJECT),
                         pick=PlacementConfig([float(x), float(y), z_pick + h], yaw_pick),
                         place=PlacementConfig([float(x2), float(y2), z_place + h], yaw_place))
            for (x, y), (x2, y2) in zip(picks, places)]


def _bin(centre, inner, height=0.12, wall=0.01) -> list[ShapeConfig]:
    """Four walls of a bin standing on the table around ``centre`` (x, y), inner size
    (lx, ly)."""
    (cx, cy), (lx, ly) = centre, inner
    z = height / 2
    return [ShapeConfig(box=[wall, ly + 2 * wall, height], xyz=[cx + s * (lx + wall) / 2, cy, z])
            for s in (-1, 1)] + \
        [ShapeConfig(box=[lx, wall, height], xyz=[cx, cy + s * (ly + wall) / 2, z])
         for s in (-1, 1)]


def _grid(x0, y0, dx, dy, nx, ny):
    return [(x0 + i * dx, y0 + j * dy) for i in range(nx) for j in range(ny)]


def cell_configs(robot: str) -> dict[str, CellConfig]:
    """The four cells of ``robot`` (panda or ur5e), by name."""
    reach = 1.0 if robot == "panda" else 0.95  # (the UR5e's table work sits a little nearer)
    s = reach

    def xy(points):
        return [(s * x, s * y) for x, y in points]

    cells = {}
    # (the Panda hand's collision spheres make it 22 cm wide across its fingers: neighbours
    # stand 15 cm apart along the closing direction)
    picks = xy(_grid(0.4, -0.5, 0.15, 0.15, 2, 3))
    places = xy(_grid(0.4, 0.2, 0.15, 0.15, 2, 3))
    cells["open_table"] = CellConfig(
        robot=robot, description="An open table: six boxes moved from the right to the left.",
        table=TABLE, objects=_objects(picks, places))
    bin_a, bin_b = (s * 0.5, -s * 0.35), (s * 0.5, s * 0.35)
    offsets = (-0.12, 0.0, 0.12)
    cells["two_bins"] = CellConfig(
        robot=robot, description="Two bins 12 cm deep: three boxes from the right bin to the "
                                 "left.",
        table=TABLE, obstacles=_bin(bin_a, (0.36, 0.3)) + _bin(bin_b, (0.36, 0.3)),
        objects=_objects([(bin_a[0] + dx, bin_a[1]) for dx in offsets],
                         [(bin_b[0] + dx, bin_b[1]) for dx in offsets], yaw_place=0.0))
    platform_top = 0.2
    cells["platform"] = CellConfig(
        robot=robot, description="A raised platform (20 cm): four boxes from the table onto it.",
        table=TABLE,
        obstacles=[ShapeConfig(box=[0.4, 0.36, platform_top],
                               xyz=[s * 0.5, s * 0.38, platform_top / 2])],
        objects=_objects(xy(_grid(0.4, -0.5, 0.15, 0.15, 2, 2)),
                         xy(_grid(0.41, 0.3, 0.18, 0.16, 2, 2)), z_place=platform_top))
    posts = [ShapeConfig(cylinder=[0.02, 0.35], xyz=[s * x, s * y, 0.175])
             for x, y in ((0.3, 0.0), (0.45, 0.0), (0.6, 0.0), (0.75, 0.0), (0.38, -0.05),
                          (0.52, 0.05))]
    cells["posts"] = CellConfig(
        robot=robot, description="A cluttered table: six posts (35 cm) between six picks and "
                                 "their places.",
        table=TABLE, obstacles=posts, objects=_objects(picks, places))
    return {f"{robot}_{name}": config for name, config in cells.items()}


def check_cell(cell, model=None) -> list[str]:
    """The problems of ``cell`` (empty when none): an object whose grasp or pre-grasp, at its
    pick or its place, has no collision-free configuration (the other objects where they stand
    before it moves: the earlier ones placed)."""
    from drake_base.robots import get_robot
    from drake_pickplace.cell_collisions import CellCollisionModel
    from drake_pickplace.ik.grasps import APPROACH_HEIGHT, above, grasp_pose, tcp_configuration

    robot = get_robot(cell.robot)
    model = model or CellCollisionModel(cell)
    rng = np.random.default_rng(0)
    seeds = np.vstack([cell.start_q, robot.nominal_q, robot.random_configurations(14, rng)])
    problems = []
    for obj in cell.objects:
        placed = frozenset(range(obj.index))
        for at, X_WO in (("pick", obj.X_W_pick), ("place", obj.X_W_place)):
            X_WT = grasp_pose(X_WO)
            model.set_state(placed, None, absent=obj.index)
            grasp = tcp_configuration(robot, X_WT, seeds, model.collision_free)
            model.set_state(placed, obj.index)
            pre = tcp_configuration(robot, above(X_WT, APPROACH_HEIGHT),
                                    seeds if grasp is None else np.vstack([grasp, seeds]),
                                    model.collision_free)
            for what, q in (("grasp", grasp), ("pre-grasp", pre)):
                if q is None:
                    problems.append(f"object {obj.index}: no collision-free {what} "
                                    f"configuration at its {at}")
    return problems


def write_cells(out_dir: Path | None = None, robots=("panda", "ur5e")) -> list[Path]:
    """Writes every robot's cells into ``out_dir`` (default: the package's ``models/cells``),
    each checked; a cell that fails its check is not written; returns the paths."""
    from drake_base.atomic_io import save_text

    out_dir = Path(out_dir or CELLS_DIR)
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    for robot in robots:
        for name, config in cell_configs(robot).items():
            path = out_dir / f"{name}.yaml"
            text = (f"# {config.description}\n# Generated by `drake-pickplace make-cells`; "
                    "edit that, not this file.\n" + cell_yaml(config))
            save_text(path, text)
            problems = check_cell(load_cell(path))
            if problems:
                path.unlink()
                raise ValueError(f"cell {name}: " + "; ".join(problems))
            written.append(path)
    return written
