"""Collision-free arc-length ground truth in a work cell: for pairs of tool centre point positions
in the cell's free space, the shortest collision-free joint path between any grasp configuration
(the hand pointing down, any yaw) at one and any at the other.

Per pair (:meth:`CellArcLengthSolver.solve_pair`):

1. **Branches**: up to ``starts`` collision-free hand-down IK solutions at each end, at least
   :data:`BRANCH_SEPARATION` apart as arm postures (the hand's roll, free in the pair program,
   and 2 pi turns left out: :meth:`CellArcLengthSolver.branch_distance`), from Drake
   ``InverseKinematics`` started at the nominal configuration and random ones; an end with
   none is unreachable and is drawn again.
2. For every pair of branches, the **obstacle-free** pair program (min ||q_a - q_b||^2 with both
   ends on their positions, hand down; SNOPT); where its straight line is collision-free it is
   the path (no collision-free path is shorter near it). Otherwise the start gets a **rough**
   collision-free path: the shorter, each shortcut, of the shortest path through the cell's
   lazy roadmap (:class:`~drake_pickplace.execution.roadmap.LazyRoadmap`, seeded by the
   dataset's seed) and the project's seeded RRT-Connect path (OMPL draws from one process-wide
   generator, which would tie a pair's result to the pairs solved before it in its process).
   The roadmap alone was not enough: the UR5e's joints span 4 pi, and 1,500 uniform nodes left
   its routes long. The starts go
   shortest obstacle-free length first (it bounds the collision-free length near the start),
   while they can still beat the best path. :data:`SHORTENED` rough paths, by turns the shortest
   rough one left and the one of the smallest obstacle-free length left, are then
   **shortened** by one SNOPT program over their knots under Drake's
   ``MinimumDistanceLowerBoundConstraint``, the ends free on their positions
   (:class:`~drake_pickplace.execution.shortest_path.ShortestPathProgram`), then shortcut; where
   SNOPT stops short with the ends free (an end off its position), the ends stay fixed.
3. The shortest path that passes the checks is kept: its ends within 1 mm of the positions with
   the hand down, inside the limits, at most :data:`PATH_KNOTS` knots, and collision-free by the
   cell model's audit (Drake signed distance every 0.01 rad per joint at most). ``arc_length`` is
   its length, ``free_arc_length`` the obstacle-free pair program's best (the same problem
   without the cell; inf where it failed from every start). ``path`` (N, K, n) holds each
   pair's knots, padded by repeating the last (NaN where the pair is unsolved).

The cell's objects are left out (the table and the obstacles alone): they move during a task.
Points are drawn from :func:`cell_box`, the box around the cell's grasps and approaches.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_base.paths import path_length
from drake_pickplace.cells import Cell
from drake_pickplace.ground_truth.dataset import CELL_STARTS, DatasetWriter
from drake_pickplace.tasks import TaskBox

#: Knots of each stored path (a shorter path is padded by repeating its last knot).
PATH_KNOTS = 32
#: Branches of one end are at least this far apart in joint space (rad, Euclidean).
BRANCH_SEPARATION = 0.5
#: How far the box of :func:`cell_box` extends beyond the cell's grasps and approaches (m).
CELL_BOX_MARGIN = 0.15
#: The rough collision-free paths of a pair shortened by SNOPT.
SHORTENED = 2
#: The checks of a stored path's ends: TCP position (m), hand axis from straight down (rad).
END_CHECK = (1e-3, 1e-2)


def cell_box(cell: Cell, height: float | None = None) -> TaskBox:
    """The box a cell's dataset draws its TCP positions from: around its grasps (the objects'
    centres at the picks and places) and the approach tops ``height`` above them (default
    :data:`~drake_pickplace.ik.grasps.APPROACH_HEIGHT`), grown by :data:`CELL_BOX_MARGIN`
    sideways and upwards, no lower than the lowest grasp."""
    from drake_pickplace.ik.grasps import APPROACH_HEIGHT

    height = APPROACH_HEIGHT if height is None else height
    grasps = np.vstack([cell.picks, cell.places])
    lower = grasps.min(axis=0) - [CELL_BOX_MARGIN, CELL_BOX_MARGIN, 0.0]
    upper = grasps.max(axis=0) + [CELL_BOX_MARGIN, CELL_BOX_MARGIN, height + CELL_BOX_MARGIN]
    return TaskBox(f"cell {cell.name}", tuple(map(float, lower)), tuple(map(float, upper)))


def _hand_down_at(robot, q: np.ndarray, x: np.ndarray) -> bool:
    """Whether ``q`` grasps at ``x`` with the hand down within :data:`END_CHECK`."""
    from drake_pickplace.ik.grasps import hand_down_error

    position, angle = hand_down_error(robot, q, x)
    return position <= END_CHECK[0] and angle <= END_CHECK[1]


@dataclass(frozen=True)
class CellPairResult:
    """One pair's result; ``path`` (K, n) from ``q_start`` to ``q_goal`` (NaN where unsolved)."""

    q_start: np.ndarray
    q_goal: np.ndarray
    path: np.ndarray
    arc_length: float
    free_arc_length: float
    success: bool
    status: str
    unreachable: tuple[bool, bool] = (False, False)

    @property
    def reachable(self) -> bool:
        return not any(self.unreachable)


class CellArcLengthSolver:
    """Collision-free arc lengths in ``cell`` (see the module's docstring); its programs, its
    collision model and its IK program are built once and reused for every pair."""

    def __init__(self, cell: Cell, starts: int = CELL_STARTS, ik_seeds: int = 128, seed: int = 0,
                 knots: int = PATH_KNOTS):
        from pydrake.multibody.inverse_kinematics import InverseKinematics
        from pydrake.solvers import SnoptSolver

        from drake_base.robots import get_robot
        from drake_pickplace.cell_collisions import CellCollisionModel
        from drake_pickplace.execution.shortest_path import END_TOLERANCE, ShortestPathProgram
        from drake_pickplace.ik.grasps import tool_roll_joints

        if starts < 1 or ik_seeds < 1 or knots < 2:
            raise ValueError(f"starts and ik_seeds must be at least 1 and knots at least 2, got "
                             f"{starts}, {ik_seeds} and {knots}")
        self.cell, self.starts, self.ik_seeds, self.knots = cell, starts, ik_seeds, knots
        self.robot = robot = get_robot(cell.robot)
        self.model = CellCollisionModel(cell)
        self.model.set_fixed_only()
        self.shortest = ShortestPathProgram(self.model)
        self._rng = np.random.default_rng(seed)
        self._roadmap_seed, self._roadmaps = 0, {}
        plant, frame, X_ET = robot.plant, robot.end_effector_frame(), robot.X_ET
        tol_p, tol_r = END_TOLERANCE
        self._ik = InverseKinematics(plant, with_joint_limits=True)
        self._position = self._ik.AddPositionConstraint(
            frame, X_ET[:3, 3], plant.world_frame(), np.zeros(3), np.zeros(3))
        self._ik.AddAngleBetweenVectorsConstraint(
            plant.world_frame(), np.array([0.0, 0.0, -1.0]), frame, X_ET[:3, 2], 0.0, tol_r)
        self._tol_p = tol_p
        self._solver = SnoptSolver()
        self._roll = tool_roll_joints(robot)

    def reseed(self, seed, roadmap_seed: int = 0) -> None:
        """Restarts the random IK seeds from ``seed`` (results independent of call order); the
        detours go through the roadmap seeded by ``roadmap_seed`` (built on first use)."""
        self._rng = np.random.default_rng(seed)
        self._roadmap_seed = int(roadmap_seed)

    def roadmap(self):
        """The cell's lazy roadmap of the current roadmap seed (one per seed, kept)."""
        from drake_pickplace.execution.roadmap import LazyRoadmap

        seed = self._roadmap_seed
        if seed not in self._roadmaps:
            self._roadmaps[seed] = LazyRoadmap(self.model, seed=seed)
        return self._roadmaps[seed]

    # --- the ends ---------------------------------------------------------------------------
    def branches(self, x: np.ndarray) -> np.ndarray:
        """Up to ``starts`` collision-free hand-down configurations (K, n) with the TCP at
        ``x``, :data:`BRANCH_SEPARATION` apart (:meth:`branch_distance`): IK from the nominal
        configuration, then from random ones, ``ik_seeds`` in all."""
        robot = self.robot
        x = np.asarray(x, float)
        self._position.evaluator().set_bounds(x - self._tol_p, x + self._tol_p)
        seeds = np.concatenate([robot.nominal_q[None],
                                robot.random_configurations(self.ik_seeds - 1, self._rng)])
        found: list[np.ndarray] = []
        for q0 in seeds:
            result = self._solver.Solve(self._ik.prog(), q0, None)
            if not result.is_success():
                continue
            q = np.clip(result.GetSolution(self._ik.q()), robot.position_lower,
                        robot.position_upper)
            if (all(self.branch_distance(q, f) >= BRANCH_SEPARATION for f in found)
                    and self._at(q, x) and self.model.collision_free(q)):
                found.append(q)
                if len(found) == self.starts:
                    break
        return np.array(found).reshape(-1, robot.num_positions)

    def branch_distance(self, q: np.ndarray, other: np.ndarray) -> float:
        """How far apart two grasp configurations are as branches: the joint distance with
        each joint's 2 pi equivalents taken as one (:func:`nearest_equivalent`) and the joints
        that only roll the hand (:func:`tool_roll_joints`: the grasp's yaw, free at both ends
        of the pair program) left out. Two branches that differ only there would give the
        same label: each a start wasted."""
        from drake_pickplace.ik.joint_space import nearest_equivalent

        robot = self.robot
        gap = nearest_equivalent(q, other, robot.position_lower, robot.position_upper) - other
        return float(np.linalg.norm(gap[~self._roll]))

    def _at(self, q: np.ndarray, x: np.ndarray) -> bool:
        return _hand_down_at(self.robot, q, x)

    # --- one pair ---------------------------------------------------------------------------
    def solve_pair(self, x_start, x_goal) -> CellPairResult:
        """The shortest collision-free joint path found between hand-down grasp configurations
        at ``x_start`` and ``x_goal`` (see the module's docstring)."""
        from drake_pickplace.execution.shortest_path import HandDownEnds
        from drake_pickplace.ik.joint_space import nearest_equivalent

        robot = self.robot
        x_start, x_goal = np.asarray(x_start, float), np.asarray(x_goal, float)
        sa, sb = self.branches(x_start), self.branches(x_goal)
        if len(sa) == 0 or len(sb) == 0:
            return self._failed(np.nan, "Unreachable" + "Start" * (len(sa) == 0)
                                + "Goal" * (len(sb) == 0), (len(sa) == 0, len(sb) == 0))
        # revolute joints are 2 pi periodic: each goal branch as near each start branch as the
        # limits allow (the same pose, so as collision-free)
        sb_near = nearest_equivalent(sb[None, :, :], sa[:, None, :], robot.position_lower,
                                     robot.position_upper)
        distance = np.linalg.norm(sa[:, None, :] - sb_near, axis=2)
        order = np.argsort(distance, axis=None)
        ends, starts = HandDownEnds(robot, x_start, x_goal), []
        for a, b in (np.unravel_index(k, distance.shape) for k in order):
            starts.append((ends, sa[a], sb_near[a, b], self._pair_program(ends, sa[a],
                                                                           sb_near[a, b])))
        lengths = [np.inf if q is None else float(np.linalg.norm(q[1] - q[0]))
                   for *_, q in starts]
        free = min(lengths)
        best: tuple[float, np.ndarray, str] | None = None
        status = "NoPathFound"
        # The obstacle-free length from a start bounds the collision-free one near it: the
        # starts in its order, each only while it can still beat the best path. A start whose
        # obstacle-free line collides gets a rough collision-free path (the roadmap's, shortcut:
        # itself a valid path, an upper bound); the SHORTENED shortest rough paths are then
        # shortened by SNOPT.
        rough: list[tuple[float, int, np.ndarray]] = []
        for k in np.argsort(lengths, kind="stable"):
            if best is not None and lengths[k] >= best[0]:
                break
            path, status_k = self._rough_from(*starts[k])
            if path is None:
                status = status_k
                continue
            length = path_length(path)
            if status_k != "straight":
                rough.append((length, int(k), path))
            if best is None or length < best[0]:
                best = (length, path, status_k)
        by_rough = sorted(rough, key=lambda r: r[:2])
        by_free = sorted(rough, key=lambda r: (lengths[r[1]], r[1]))
        chosen = list({r[1]: r for pair in zip(by_rough, by_free) for r in pair}.values())
        for _, k, path in chosen[:SHORTENED]:
            if best is not None and lengths[k] >= best[0]:
                continue
            shorter, status_k = self._shorten(starts[k][0], path)
            if shorter is not None and path_length(shorter) < best[0]:
                best = (path_length(shorter), shorter, status_k)
        if best is None:
            return self._failed(free, status)
        length, path, status = best
        padded = np.vstack([path, np.repeat(path[-1:], self.knots - len(path), axis=0)])
        return CellPairResult(path[0], path[-1], padded, float(length), float(free), True, status)

    def _failed(self, free: float, status: str, unreachable=(False, False)) -> CellPairResult:
        n = self.robot.num_positions
        return CellPairResult(np.full(n, np.nan), np.full(n, np.nan),
                              np.full((self.knots, n), np.nan), np.nan, float(free), False,
                              status, tuple(bool(u) for u in unreachable))

    def _rough_from(self, ends, q_a: np.ndarray, q_b: np.ndarray, free_q
                    ) -> tuple[np.ndarray | None, str]:
        """(a checked path between ``ends`` from the branches ``q_a``, ``q_b`` or None, what
        happened): the obstacle-free pair program's line (``free_q``: its ends, or None) where
        it is free (``straight``), else the roadmap's path, shortcut (``rough``)."""
        from drake_pickplace.execution.joint_planner import rrt_connect

        robot, model = self.robot, self.model
        x_start, x_goal = ends.x_start, ends.x_goal
        if free_q is not None and self._check(np.array(free_q), x_start, x_goal):
            return np.array(free_q), "straight"
        found = [shortcut(p, model.edge_free) for p in (
            self.roadmap().path(q_a, q_b),
            rrt_connect(q_a, q_b, robot.position_lower, robot.position_upper, model.edge_free,
                        seed=int(self._rng.integers(2**31)))) if p is not None]
        if not found:
            return None, "NoPathFound"
        return self._checked(min(found, key=path_length), ends, "rough")

    def _shorten(self, ends, path: np.ndarray) -> tuple[np.ndarray | None, str]:
        """``path`` shortened by SNOPT with its ends free on their positions (fixed where SNOPT
        stops short with them free), then shortcut and checked."""
        shortened, how = self.shortest.shorten(path, ends)
        if how.startswith("kept"):  # SNOPT stopped short with the ends free: fixed ends
            shortened, fixed = self.shortest.shorten(path)
            how = f"{fixed} (ends fixed; free ends {how})"
        return self._checked(shortcut(shortened, self.model.edge_free), ends, how)

    def _checked(self, path: np.ndarray, ends, how: str) -> tuple[np.ndarray | None, str]:
        if len(path) > self.knots:
            return None, f"TooManyKnots({len(path)})"
        if not self._check(path, ends.x_start, ends.x_goal):
            return None, "CheckFailed"
        return path, how

    def _pair_program(self, ends, q_a: np.ndarray, q_b: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray] | None:
        """min ||q_a - q_b||^2 with both ends hand down on their positions, obstacles ignored;
        None where SNOPT fails."""
        from pydrake.solvers import MathematicalProgram

        robot, n = self.robot, self.robot.num_positions
        prog = MathematicalProgram()
        qa, qb = prog.NewContinuousVariables(n, "qa"), prog.NewContinuousVariables(n, "qb")
        for q, x in ((qa, ends.x_start), (qb, ends.x_goal)):
            prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, q)
            ends.constrain(prog, q, x)
        prog.AddQuadraticCost(2 * np.block([[np.eye(n), -np.eye(n)], [-np.eye(n), np.eye(n)]]),
                              np.zeros(2 * n), np.r_[qa, qb], is_convex=True)
        result = self._solver.Solve(prog, np.r_[q_a, q_b], None)
        if not result.is_success():
            return None
        return result.GetSolution(qa), result.GetSolution(qb)

    def _check(self, path: np.ndarray, x_start, x_goal) -> bool:
        """The stored path's checks: its ends, the limits, the audit."""
        return bool(self._at(path[0], x_start) and self._at(path[-1], x_goal)
                    and self.robot.within_limits(path) and self.model.audit(path).collision_free)


def shortcut(path: np.ndarray, edge_free) -> np.ndarray:
    """``path`` with knots dropped greedily: from each knot on, straight to the farthest later
    one that ``edge_free`` connects (never longer, the ends kept)."""
    path = np.atleast_2d(path)
    out, i = [path[0]], 0
    while i < len(path) - 1:
        j = len(path) - 1
        while j > i + 1 and not edge_free(path[i], path[j]):
            j -= 1
        out.append(path[j])
        i = j
    return np.array(out)


# --- the dataset ------------------------------------------------------------------------------
#: The arrays of a cell's dataset: those of the obstacle-free one, each pair's path and its
#: obstacle-free arc length.
CELL_ARRAYS = ("x_start", "x_goal", "q_start", "q_goal", "arc_length", "success", "status",
               "path", "free_arc_length")


def _cell_solver(config, chunk: int) -> CellArcLengthSolver:
    from drake_pickplace.cache import CACHE
    from drake_pickplace.cells import load_cell

    key = (config.cell, config.starts, config.ik_seeds)
    solver = CACHE.get("cell_arc_length_solvers", key, lambda: CellArcLengthSolver(
        load_cell(config.cell), config.starts, config.ik_seeds))
    solver.reseed([config.seed, chunk, 1], roadmap_seed=config.seed)
    return solver


def generate_cell_chunk(config, chunk: int) -> dict[str, np.ndarray]:
    """Solves chunk ``chunk`` of a cell's dataset (a
    :class:`~drake_pickplace.ground_truth.dataset.DatasetConfig` with ``cell``): its pairs of
    reachable points, with unreachable draws counted and the solving time (ms)."""
    import time

    solver = _cell_solver(config, chunk)
    box = cell_box(solver.cell)
    rng = np.random.default_rng([config.seed, chunk, 0])
    n = solver.robot.num_positions
    rows: dict[str, list] = {name: [] for name in CELL_ARRAYS}
    unreachable = sampled = 0
    start = time.perf_counter()
    while len(rows["x_start"]) < config.chunk_pairs(chunk):
        x_i, x_j = box.sample(2, rng)
        sampled += 2
        result = solver.solve_pair(x_i, x_j)
        if not result.reachable:
            unreachable += sum(result.unreachable)
            continue
        for name, value in (("x_start", x_i), ("x_goal", x_j), ("q_start", result.q_start),
                            ("q_goal", result.q_goal), ("arc_length", result.arc_length),
                            ("success", result.success), ("status", result.status),
                            ("path", result.path), ("free_arc_length", result.free_arc_length)):
            rows[name].append(value)
    out = {name: np.asarray(values) for name, values in rows.items()}
    out["q_start"] = out["q_start"].reshape(-1, n)
    out["q_goal"] = out["q_goal"].reshape(-1, n)
    out["path"] = out["path"].reshape(-1, solver.knots, n)
    out["status"] = out["status"].astype("U96")
    out["sampled_points"] = np.array(sampled)
    out["unreachable_points"] = np.array(unreachable)
    out["solve_ms"] = np.array(int(round(1e3 * (time.perf_counter() - start))))
    return out


def _run_cell_chunk(config, chunk: int, file: str) -> int:
    from drake_base.atomic_io import save_npz

    save_npz(file, **generate_cell_chunk(config, chunk))
    return config.chunk_pairs(chunk)


def detour_summary(data: dict[str, np.ndarray]) -> dict:
    """How far the collision-free arc lengths of the solved pairs lie above the obstacle-free
    ones: the ratio's median, mean, 90th percentile and maximum, the share of pairs more than
    1% above."""
    free = data["free_arc_length"]
    ok = data["success"].astype(bool) & np.isfinite(free) & (free > 0)
    ratio = data["arc_length"][ok] / free[ok]
    if not len(ratio):
        return {"pairs": 0}
    return {"pairs": int(len(ratio)), "median": float(np.median(ratio)),
            "mean": float(np.mean(ratio)), "p90": float(np.percentile(ratio, 90)),
            "max": float(ratio.max()), "share_above_1pct": float(np.mean(ratio > 1.01))}


class CellDatasetWriter(DatasetWriter):
    """A cell's dataset (``dataset --cell``): the chunks of :func:`generate_cell_chunk`, merged
    with the cell, its box, the detours (:func:`detour_summary`) and the pairs solved per second
    per core in the metadata. :meth:`for_config` is the ``dataset`` command's writer: this one
    with ``config.cell``, else the free-space one."""

    arrays = CELL_ARRAYS
    writes_cells = True

    @classmethod
    def for_config(cls, config, out) -> DatasetWriter:
        if config.cell is None:
            return DatasetWriter(config, out)
        from dataclasses import replace

        from drake_pickplace.cells import load_cell

        config.validate()  # before the cell is read for its robot
        return cls(replace(config, robot=load_cell(config.cell).robot), out)
    counts = ("sampled_points", "unreachable_points", "solve_ms")

    @property
    def desc(self) -> str:
        return f"{self.config.cell} collision-free arc lengths"

    def chunk_job(self, chunk: int):
        return _run_cell_chunk, (self.config, chunk, str(self.chunk_path(chunk)))

    def describe(self, data: dict[str, np.ndarray], counts: dict[str, int]) -> dict:
        from drake_pickplace.cells import load_cell

        cell = load_cell(self.config.cell)
        box = cell_box(cell)
        pairs = len(data["success"])
        return dict(formulation="shortest collision-free joint path between hand-down grasp "
                                "configurations (ends free), SNOPT under "
                                "MinimumDistanceLowerBoundConstraint",
                    frame="tool centre point", cell=cell.name, cell_file=str(cell.path),
                    box=box.name, box_bounds=[list(box.lower), list(box.upper)],
                    path_knots=PATH_KNOTS,
                    objects="left out: the table and the obstacles alone", **counts,
                    solved_pairs=int(data["success"].sum()), detour=detour_summary(data),
                    pairs_per_s_per_core=(pairs / (counts["solve_ms"] / 1e3)
                                          if counts["solve_ms"] else None))

    def summary(self) -> list[str]:
        from drake_pickplace.ground_truth.dataset import load_dataset

        data, meta = load_dataset(self.out)
        ok = data["success"].astype(bool)
        d = meta["detour"]
        lines = [f"{meta['cell']} ({meta['robot']}): {len(ok)} pairs, {ok.sum()} solved "
                 f"({100 * ok.mean():.1f}%); {meta['unreachable_points']} of "
                 f"{meta['sampled_points']} sampled points had no collision-free hand-down "
                 "configuration"]
        if d["pairs"]:
            lines.append(f"collision-free / obstacle-free arc length: median {d['median']:.3f}, "
                         f"mean {d['mean']:.3f}, 90th percentile {d['p90']:.3f}, max "
                         f"{d['max']:.2f}; {100 * d['share_above_1pct']:.0f}% of pairs more "
                         "than 1% longer")
        if meta.get("pairs_per_s_per_core"):
            lines.append(f"{meta['pairs_per_s_per_core']:.3f} pairs/s per core")
        return lines


def check_paths(cell: Cell, data: dict[str, np.ndarray]) -> list[str]:
    """Checks each solved pair's stored path in a fresh collision model of ``cell``: audited
    collision-free (every 0.01 rad per joint at most), inside the limits, its ends at the pair's
    positions within 1 mm with the hand down and at ``q_start`` / ``q_goal``, its length the
    stored ``arc_length``; one line per failed pair (empty: all pass)."""
    from drake_pickplace.cell_collisions import CellCollisionModel

    model = CellCollisionModel(cell)
    model.set_fixed_only()
    failures = []
    for k in np.flatnonzero(data["success"]):
        path = data["path"][k]
        why = []
        if not model.audit(path).collision_free:
            why.append("collides")
        if not model.robot.within_limits(path):
            why.append("leaves the joint limits")
        for end, q, x in (("start", path[0], data["x_start"][k]),
                          ("goal", path[-1], data["x_goal"][k])):
            if not _hand_down_at(model.robot, q, x):
                why.append(f"its {end} is off its position or the hand is not down")
        if not (np.allclose(path[0], data["q_start"][k])
                and np.allclose(path[-1], data["q_goal"][k])):
            why.append("its ends are not q_start and q_goal")
        if not np.isclose(path_length(path), data["arc_length"][k], rtol=1e-9):
            why.append(f"its length {path_length(path):.6f} is not arc_length "
                       f"{data['arc_length'][k]:.6f}")
        if why:
            failures.append(f"pair {k}: {', '.join(why)}")
    return failures
