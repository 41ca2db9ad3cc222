"""Ground truth of the configuration-aware cost-to-go V(q, x) and its minimiser q*(q, x).

    V(q, x) = min_{q'} ||q - q'||  s.t.  FK(q') = x,  lower <= q' <= upper,

the exact obstacle-free shortest joint arc length from ``q`` to any configuration that puts the
flange at ``x`` (the straight joint line to q* stays in the limit box). Per target, the distinct
IK solutions of :class:`~drake_pickplace.ik.solutions.IkSolutions` and their 2 pi
equivalents are the candidates; each configuration paired with that target starts from its
``refine_starts`` nearest candidates (and from q itself moved onto x) one small Drake program
(n variables, the quadratic cost ||q' - q||^2 updated in place, one re-targeted
``PositionConstraint``, the bounds; SNOPT) and keeps the best of the refined and the unrefined
candidates.

Datasets: configurations "the executors actually meet", half uniform in the limit box and half
IK solutions of other box points perturbed by a little noise (where an arm stands after a leg).
Work is split into chunks; chunk ``c`` draws from the generator seeded with ``(seed, c)``, is
stored atomically in ``OUT.parts/``, skipped on a rerun and refused under other settings; the
finished chunks are merged into ``OUT`` in one atomic write (:class:`~drake_base.chunked_output.
ChunkedOutput`, as for the arc-length datasets: the same engines, ``local`` or ``dask``).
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
from drake_base.robots import Robot, get_robot, known_robots
from drake_pickplace.cache import CACHE
from drake_pickplace.ik.refine import CostToGoSolver
from drake_pickplace.tasks import BOXES, get_box

ARRAYS = ("q", "x", "value", "q_star", "success", "near_ik")
#: Standard deviation (rad) of the noise on the IK solutions used as "met" configurations.
PERTURBATION = 0.1


@dataclass(frozen=True)
class CostToGoConfig:
    """The settings of a cost-to-go dataset (the ``cost-to-go-dataset`` command's flags)."""

    robot: str = option(help="a robot from models/robots.yaml", choices=known_robots)
    samples: int = option(help="number of (configuration, target) samples", type=positive_int)
    box: str = option("seed", help="task-space box the targets are drawn from",
                      choices=lambda: list(BOXES))
    seed: int = option(0, help="seed of the targets, configurations and IK starts")
    configurations_per_target: int = option(16, help="configurations paired with each target",
                                            type=positive_int)
    ik_starts: int = option(24, help="IK starts per target whose solutions are the candidates",
                            type=positive_int)
    refine_starts: int = option(2, help="nearest candidates each sample's program starts from",
                                type=positive_int)
    chunk_size: int = option(256, help="samples per resumable unit of work", type=positive_int)

    def validate(self) -> None:
        if self.robot not in known_robots():
            raise ValueError(f"unknown robot {self.robot!r}; known robots: "
                             f"{', '.join(known_robots())}")
        if self.box not in BOXES:
            raise ValueError(f"unknown box {self.box!r}; known boxes: {', '.join(BOXES)}")
        for name in ("samples", "configurations_per_target", "ik_starts", "refine_starts",
                     "chunk_size"):
            if getattr(self, name) < 1:
                raise ValueError(f"{name} must be at least 1, got {getattr(self, name)}")

    @property
    def num_chunks(self) -> int:
        return math.ceil(self.samples / self.chunk_size)

    def chunk_samples(self, chunk: int) -> int:
        return min(self.chunk_size, self.samples - chunk * self.chunk_size)


def met_configurations(robot: Robot, count: int, others: list[np.ndarray],
                       rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """``count`` configurations: half uniform, half solutions from ``others`` (IK solution sets
    of other targets) plus N(0, PERTURBATION) noise, clipped to the limits; (q, near_ik)."""
    near = rng.random(count) < 0.5 if others else np.zeros(count, bool)
    q = robot.random_configurations(count, rng)
    for k in np.flatnonzero(near):
        pool = others[rng.integers(len(others))]
        q[k] = pool[rng.integers(len(pool))] + rng.normal(0.0, PERTURBATION, q.shape[1])
    return np.clip(q, robot.position_lower, robot.position_upper), near


def generate_chunk(config: CostToGoConfig, chunk: int) -> dict[str, np.ndarray]:
    """Chunk ``chunk``: its (q, x) samples with V, q* and success; unreachable draws counted."""
    key = (config.robot, config.ik_starts, config.refine_starts)
    solver = CACHE.get("refiners", key, lambda: CostToGoSolver(
        get_robot(config.robot), config.ik_starts, config.refine_starts))
    solver.ik.reseed([config.seed, chunk, 1])
    robot = solver.robot
    rng = np.random.default_rng([config.seed, chunk, 0])
    box = get_box(config.box, config.robot)
    total = config.chunk_samples(chunk)
    targets, candidate_sets, unreachable = [], [], 0
    while len(targets) * config.configurations_per_target < total:
        x = box.sample(1, rng)[0]
        candidates = solver.candidates(x)
        if len(candidates) == 0:
            unreachable += 1
            continue
        targets.append(x)
        candidate_sets.append(candidates)
    rows: dict[str, list] = {name: [] for name in ARRAYS}
    for t, (x, candidates) in enumerate(zip(targets, candidate_sets)):
        count = min(config.configurations_per_target,
                    total - t * config.configurations_per_target)
        others = candidate_sets[:t] + candidate_sets[t + 1:]
        qs, near = met_configurations(robot, count, others, rng)
        for q, near_ik in zip(qs, near):
            value, q_star, ok = solver.solve(q, x, candidates)
            for name, item in zip(ARRAYS, (q, x, value, q_star, ok, near_ik)):
                rows[name].append(item)
    out = {name: np.asarray(values) for name, values in rows.items()}
    out["sampled_targets"] = np.array(len(targets) + unreachable)
    out["unreachable_targets"] = np.array(unreachable)
    return out


def _run_chunk(config: CostToGoConfig, chunk: int, path: str) -> int:
    save_npz(path, **generate_chunk(config, chunk))
    return config.chunk_samples(chunk)


class CostToGoWriter(ChunkedOutput):
    """Runs the chunks of ``config`` not yet in ``OUT.parts/`` and merges them into ``OUT``."""

    config: CostToGoConfig
    #: the settings' dataclass (the command line builds it from its flags)
    config_type = CostToGoConfig
    arrays = ARRAYS
    counts = ("sampled_targets", "unreachable_targets")
    unit = "sample"

    @property
    def desc(self) -> str:
        return f"{self.config.robot} cost-to-go chunks"

    def summary(self) -> list[str]:
        """Lines describing the written dataset."""
        return list(summarize(*load_cost_to_go_dataset(self.out)))

    def chunk_job(self, chunk: int):
        return _run_chunk, (self.config, chunk, str(self.chunk_path(chunk)))

    def chunk_units(self, chunk: int) -> int:
        return self.config.chunk_samples(chunk)

    def describe(self, data: dict[str, np.ndarray], counts: dict[str, int]) -> dict:
        box = get_box(self.config.box, self.config.robot)
        return dict(formulation="V(q, x) = min ||q - q'|| s.t. FK(q') = x, joint limits",
                    frame=get_robot(self.config.robot).config.end_effector_frame,
                    box_bounds=[list(box.lower), list(box.upper)], **counts,
                    solved=int(data["success"].sum()))


def load_cost_to_go_dataset(path: str | os.PathLike) -> tuple[dict[str, np.ndarray], dict]:
    """Arrays and metadata of a dataset written by :class:`CostToGoWriter`."""
    return load_chunked(path, ARRAYS, "cost-to-go dataset")


def summarize(data: dict[str, np.ndarray], meta: dict) -> Iterable[str]:
    ok = data["success"].astype(bool)
    yield (f"{meta['robot']}: {len(ok)} samples, {ok.sum()} solved, mean V "
            f"{np.mean(data['value'][ok]):.4f} rad; {meta['unreachable_targets']} of "
            f"{meta['sampled_targets']} sampled targets unreachable")

