"""Ground-truth arc-length datasets: parallel, resumable, distributable, never half-written.

Work is split into chunks of pairs; chunk ``c`` draws its points from the generator seeded with
``(seed, c)``, so the dataset depends on the seed alone, not on the worker count or engine. Each
finished chunk is stored atomically in ``OUT.parts/``; an interrupted run (Ctrl-C, a killed
process, a lost worker) skips the chunks already there. When all are done they are merged into
``OUT`` in one atomic write and the parts folder is removed.

Engines: ``local`` (a process pool over the local cores) and ``dask`` (a ``dask.distributed``
cluster: the scheduler address in ``--scheduler`` or ``$DASK_SCHEDULER_ADDRESS``, else a local
cluster).
"""

from __future__ import annotations

import math
import os
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from drake_base.atomic_io import save_npz
from drake_base.chunked_output import ChunkedOutput, load_chunked
from drake_base.cli_options import option
from drake_base.cli_support import positive_int
from drake_base.parallel import (
    ENGINES,  # noqa: F401 - the engines, importable from here too
)
from drake_base.robots import get_robot, known_robots
from drake_pickplace.cache import CACHE
from drake_pickplace.ground_truth.arc_length import ArcLengthSolver
from drake_pickplace.ik.solvers import SOLVERS
from drake_pickplace.tasks import BOXES, get_box

ARRAYS = ("x_start", "x_goal", "q_start", "q_goal", "arc_length", "success", "status")
#: The default ``starts``: solver starts per pair in free space; in a cell, distinct hand-down
#: IK branches per end (on the open tables, two solves with other IK seeds differ by 15% (Panda)
#: and 19% (UR5e) at the 90th percentile with 4 branches, by 0% with 8;
#: ``benchmarks/cell_label_repeatability.py``, ``results/cell_value/README.md``).
FREE_STARTS, CELL_STARTS = 4, 8


@dataclass(frozen=True)
class DatasetConfig:
    """The settings of an arc-length dataset (the ``dataset`` command's flags)."""

    robot: str = option("", help="a robot from models/robots.yaml (with --cell: the cell's)",
                        choices=known_robots)
    pairs: int = option(1, help="number of start-goal pairs to solve", type=positive_int,
                        cli_required=True)
    box: str = option("seed", help="task-space box the end points are drawn from",
                      choices=lambda: list(BOXES))
    starts: int | None = option(None, help="solver starts per pair (default 4; with --cell: "
                                           "distinct IK branches per end, default 8)",
                                type=positive_int)
    ik_seeds: int = option(128, help="random IK seeds per end point that the starts are drawn "
                                     "from", type=positive_int)
    solver: str = option("snopt", help="nonlinear solver", choices=SOLVERS)
    seed: int = option(0, help="seed of the sampled points and starts")
    chunk_size: int = option(50, help="pairs per resumable unit of work", type=positive_int)
    cell: str | None = option(None, help="a work cell (a shipped cell's name or a YAML file): "
                                         "collision-free arc lengths between hand-down tool "
                                         "centre point positions in its free space, each with "
                                         "its path", metavar="CELL")

    def __post_init__(self) -> None:
        if self.starts is None:
            object.__setattr__(self, "starts", CELL_STARTS if self.cell is not None
                               else FREE_STARTS)

    def validate(self) -> None:
        if self.cell is not None:
            self._validate_cell()
        elif not self.robot:
            raise ValueError("--robot is required (or --cell, whose robot is used)")
        if self.robot and self.robot not in known_robots():
            raise ValueError(f"unknown robot {self.robot!r}; known robots: "
                             f"{', '.join(known_robots())}")
        if self.box not in BOXES:
            raise ValueError(f"unknown box {self.box!r}; known boxes: {', '.join(BOXES)}")
        if self.solver not in SOLVERS:
            raise ValueError(f"unknown solver {self.solver!r}; choose one of {', '.join(SOLVERS)}")
        for name in ("pairs", "starts", "ik_seeds", "chunk_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")

    def _validate_cell(self) -> None:
        from drake_pickplace.cells import load_cell

        cell = load_cell(self.cell)  # names the file and key of a bad cell
        if self.robot and self.robot != cell.robot:
            raise ValueError(f"--robot {self.robot} differs from cell {self.cell!r}'s robot "
                             f"{cell.robot}; leave --robot out with --cell")
        if self.box != "seed":
            raise ValueError(f"--box {self.box} does not apply with --cell: the cell's points "
                             "come from the box around its grasps")
        if self.solver != "snopt":
            raise ValueError(f"--solver {self.solver} does not apply with --cell: its programs "
                             "run on SNOPT")

    @property
    def num_chunks(self) -> int:
        return math.ceil(self.pairs / self.chunk_size)

    def chunk_pairs(self, chunk: int) -> int:
        return min(self.chunk_size, self.pairs - chunk * self.chunk_size)


def _solver_for(config: DatasetConfig, chunk: int) -> ArcLengthSolver:
    key = (config.robot, config.solver, config.starts, config.ik_seeds)
    solver = CACHE.get("arc_length_solvers", key, lambda: ArcLengthSolver(
        get_robot(config.robot), config.solver, config.starts, config.ik_seeds))
    solver.reseed([config.seed, chunk, 1])  # IK seeds, per chunk
    return solver


def generate_chunk(config: DatasetConfig, chunk: int) -> dict[str, np.ndarray]:
    """Solves chunk ``chunk``: its pairs of reachable points, with unreachable draws counted."""
    solver = _solver_for(config, chunk)
    box = get_box(config.box, config.robot)
    rng = np.random.default_rng([config.seed, chunk, 0])
    n = solver.robot.num_positions
    rows: dict[str, list] = {name: [] for name in ARRAYS}
    unreachable = sampled = 0
    target = config.chunk_pairs(chunk)
    while len(rows["x_start"]) < target:
        x_i, x_j = box.sample(2, rng)
        sampled += 2
        neighbour = _nearest_solved(rows, x_i, x_j)
        result = solver.solve_pair(x_i, x_j, neighbour)
        if not result.reachable:
            unreachable += sum(result.unreachable)
            continue
        for name, value in (("x_start", x_i), ("x_goal", x_j), ("q_start", result.q_start),
                            ("q_goal", result.q_goal), ("arc_length", result.arc_length),
                            ("success", result.success), ("status", result.status)):
            rows[name].append(value)
    out = {name: np.asarray(values) for name, values in rows.items()}
    out["q_start"] = out["q_start"].reshape(-1, n)
    out["q_goal"] = out["q_goal"].reshape(-1, n)
    out["status"] = out["status"].astype("U32")
    out["sampled_points"] = np.array(sampled)
    out["unreachable_points"] = np.array(unreachable)
    return out


def _nearest_solved(rows, x_i, x_j):
    """End configurations of the solved pair nearest to (x_i, x_j), as extra IK seeds."""
    if not rows["x_start"]:
        return None
    ok = np.asarray(rows["success"])
    if not ok.any():
        return None
    d = (np.linalg.norm(np.asarray(rows["x_start"])[ok] - x_i, axis=1)
         + np.linalg.norm(np.asarray(rows["x_goal"])[ok] - x_j, axis=1))
    k = int(np.argmin(d))
    return np.asarray(rows["q_start"])[ok][k], np.asarray(rows["q_goal"])[ok][k]


def _run_chunk(config: DatasetConfig, chunk: int, path: str) -> int:
    save_npz(path, **generate_chunk(config, chunk))
    return config.chunk_pairs(chunk)


class DatasetWriter(ChunkedOutput):
    """Runs the chunks of ``config`` not yet in ``OUT.parts/`` and merges them into ``OUT``
    (a cell's dataset, ``config.cell`` set, is
    :class:`~drake_pickplace.ground_truth.cell_dataset.CellDatasetWriter`'s)."""

    def __init__(self, config: DatasetConfig, out):
        if config.cell is not None and not self.writes_cells:
            raise ValueError(f"cell {config.cell!r}: a cell's dataset is written by "
                             "drake_pickplace.ground_truth.cell_dataset.CellDatasetWriter")
        super().__init__(config, out)

    #: whether this writer writes a cell's dataset
    writes_cells = False
    config: DatasetConfig
    #: the settings' dataclass (the command line builds it from its flags)
    config_type = DatasetConfig
    arrays = ARRAYS
    counts = ("sampled_points", "unreachable_points")
    unit = "pair"

    @property
    def desc(self) -> str:
        return f"{self.config.robot} arc lengths"

    def summary(self) -> list[str]:
        """Lines describing the written dataset."""
        return list(summarize(*load_dataset(self.out)))

    def chunk_job(self, chunk: int):
        return _run_chunk, (self.config, chunk, str(self.chunk_path(chunk)))

    def chunk_units(self, chunk: int) -> int:
        return self.config.chunk_pairs(chunk)

    def describe(self, data: dict[str, np.ndarray], counts: dict[str, int]) -> dict:
        box = get_box(self.config.box, self.config.robot)
        return dict(formulation="pair program min ||q_a - q_b||^2 (equivalent to eq. 4.1)",
                    frame=get_robot(self.config.robot).config.end_effector_frame,
                    box_bounds=[list(box.lower), list(box.upper)], **counts,
                    solved_pairs=int(data["success"].sum()))


def load_dataset(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and metadata of a dataset written by :class:`DatasetWriter`."""
    return load_chunked(path, ("x_start", "x_goal", "arc_length"), "dataset")


def load_datasets(paths: Iterable[str | os.PathLike]) -> tuple[dict[str, np.ndarray], list[dict]]:
    """Several datasets of one robot, box and cell (or none), rows concatenated in the given
    order."""
    paths = list(paths)
    loaded = [load_dataset(path) for path in paths]
    metas = [meta for _, meta in loaded]
    for key in ("robot", "box", "cell"):
        if len({meta.get(key) for meta in metas}) > 1:
            raise ValueError(f"datasets {[str(p) for p in paths]} differ in {key}: "
                             f"{[meta.get(key) for meta in metas]}")
    names = set.intersection(*(set(data) for data, _ in loaded))
    return {name: np.concatenate([data[name] for data, _ in loaded]) for name in names}, metas


def summarize(data: dict[str, np.ndarray], meta: dict) -> Iterable[str]:
    ok = data["success"].astype(bool)
    yield (f"{meta['robot']}: {len(ok)} pairs, {ok.sum()} solved ({100 * ok.mean():.2f}%), "
           f"mean arc length {np.nanmean(data['arc_length'][ok]):.4f} rad; "
           f"{meta['unreachable_points']} of {meta['sampled_points']} sampled points unreachable")

