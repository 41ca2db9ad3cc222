"""A pick-and-place plan in a work cell: transits by an executor, approaches along the hand's axis,
every segment audited against the cell's collision model.

For each object, in the sequencer's order (the routing on the learned cost between the flange
positions above the picks and places, as :func:`~drake_pickplace.execution.planning.plan_layout`),
the plan has

* a **transit** to the flange position above the pick, by the executor (collision-aware ones keep
  their distance to the table, the obstacles, the standing and the placed objects,
  :data:`~drake_pickplace.execution.executors.COLLISION_AWARE`), the hand held pointing down;
* an **align**: the joint line to the top-down grasp pose :data:`APPROACH_HEIGHT` above the
  object (the fingers closing across its yaw; a parallel gripper grasps the same at yaw + 180 deg,
  the nearer configuration is taken);
* an **approach** straight down the hand's axis to the grasp (IK every :data:`APPROACH_STEP`,
  each seeded from the one before) and the **retreat** back up the same line; the same at the
  place, with the object held (attached to the hand) on the transit and the align between;
* a last transit back to the flange position of the start.

The learned value knows no obstacles: where a collision-aware executor's transit collides (its
dampers held it at an obstacle, and its stall recovery's joint line crossed one) or does not
arrive, that transit is planned instead, by RRT-Connect on the same collision model to the
nearest collision-free IK solution (:mod:`~drake_pickplace.execution.joint_planner`;
``meta["planned_transits"]`` counts them). The planning baselines ``rrt-connect``,
``ompl-rrtconnect`` and ``ompl-aorrtc`` plan every transit. The collision-aware ``oracle`` goes
from each approach's top straight to the next one's (or back to the start) by the shortest
collision-free joint path it finds (:mod:`~drake_pickplace.execution.shortest_path`: the straight
line where it is free, else OMPL's AORRTC path shortened by SNOPT under Drake's
``MinimumDistanceLowerBoundConstraint``), over the approach tops of the target: the reference the
learned executors' arc lengths are measured against. The other executors are baselines
too, whose collisions fail the plan.

While the hand descends to an object, grasps or releases it and rises again, that object is left
out of the model: it rests on its support, in contact with it. Every segment is audited
(:meth:`~drake_pickplace.cell_collisions.CellCollisionModel.audit`) in its object state; a
collision, a missed target or a limit violation fails the plan (``meta["failure"]`` names the
segment), never silently. ``meta["min_clearance_m"]`` is the smallest clearance over the plan and
``meta["segments"]`` each segment's kind, target, joint arc length and clearance.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, replace

import numpy as np

from drake_base.robots import Robot
from drake_base.versions import package_versions
from drake_pickplace.cell_collisions import CellClearance, CellCollisionModel
from drake_pickplace.cells import Cell
from drake_pickplace.execution.executors import (
    CELL_EXECUTORS,
    COLLISION_AWARE,
    OMPL_PLANNERS,
    ORACLE,
    PLANNERS,
    make_executor,
)
from drake_pickplace.execution.legs import (
    ExecutionError,
    ExecutorSettings,
    joint_line,
    path_arc_length,
)
from drake_pickplace.execution.planning import Plan, layout_order
from drake_pickplace.execution.retiming import RetimingError, retime_leg_report
from drake_pickplace.ik.grasps import (
    APPROACH_HEIGHT,
    above,
    grasp_pose,
    tcp_configuration,
    tcp_pose,
    tool_roll_joints,
)
from drake_pickplace.learning.value_functions import NETWORKS
from drake_pickplace.sequencing.sequence import sequence_layout
from drake_pickplace.tasks import Layout

#: The approach line is solved by IK at most this far apart (m).
APPROACH_STEP = 0.01
#: Top-down configurations sought for each grasp yaw
#: (see :meth:`CellPlanner.grasp_configurations`).
GRASP_CANDIDATES = 2
#: A turn about z; a parallel gripper's grasp is the same turned by it.
HALF_TURN = np.diag([-1.0, -1.0, 1.0, 1.0])
#: Where the cell's own learned value (trained on its collision-free arc lengths) is used:
#: nowhere (the robot's obstacle-free networks), for the order, or for the order and metric IK's
#: metric.
CELL_VALUE_USES = ("none", "order", "order-metric")


@dataclass
class Segment:
    """A piece of a cell plan: its ``kind`` (transit, align, approach, retreat), what it goes
    to (``target``), its joint path and the object state it is audited in."""

    kind: str
    target: str
    q: np.ndarray
    placed: frozenset
    held: int | None
    absent: int | None
    min_clearance: float = np.nan
    #: planned by the joint planner: the executor's own transit collided or did not arrive
    planned: bool = False


class CellPlanError(RuntimeError):
    """A cell plan that failed: names the segment and why."""

    def __init__(self, segment: int | None, target: str, reason: str):
        super().__init__(f"segment {segment} ({target}): {reason}")
        self.segment, self.target, self.reason = segment, target, reason


def flange_position(robot: Robot, X_WT: np.ndarray) -> np.ndarray:
    """Where the flange is when the tool centre point is at X_WT."""
    return (X_WT @ np.linalg.inv(robot.X_ET))[:3, 3]


def cell_layout(robot: Robot, cell: Cell) -> Layout:
    """The cell as the sequencer's layout: the flange positions above the picks and places,
    the start's as the depot."""
    def point(X_WO):
        return flange_position(robot, above(grasp_pose(X_WO), APPROACH_HEIGHT))

    return Layout(cell.start_q.copy(), robot.fk(cell.start_q),
                  np.array([point(o.X_W_pick) for o in cell.objects]),
                  np.array([point(o.X_W_place) for o in cell.objects]))


class CellPlanner:
    """Plans ``cell`` with ``executor`` (see the module docstring); one collision model and one
    executor, reused for every plan of the cell."""

    def __init__(self, cell: Cell, executor: str = "metric-ik",
                 settings: ExecutorSettings | None = None, model: CellCollisionModel | None = None,
                 cell_value: str = "none"):
        from drake_base.robots import get_robot

        if cell_value not in CELL_VALUE_USES:
            raise ValueError(f"unknown cell_value {cell_value!r}; choose one of "
                             f"{', '.join(CELL_VALUE_USES)}")
        self.cell, self.executor, self.cell_value = cell, executor, cell_value
        self.robot = get_robot(cell.robot)
        # a cell's transits keep the hand pointing down (the grasps are top-down)
        self.settings = replace(settings or ExecutorSettings(), keep_pointing_down=True)
        self.model = model or CellCollisionModel(cell)
        if executor not in CELL_EXECUTORS:
            raise ValueError(f"unknown executor {executor!r}; choose one of "
                             f"{', '.join(CELL_EXECUTORS)}")
        self.collision_aware = executor in (*COLLISION_AWARE, *PLANNERS, ORACLE)
        self.clearance = CellClearance(self.model)
        self._shortest = None
        if executor == ORACLE:
            from drake_pickplace.execution.shortest_path import ShortestPathProgram

            self._shortest = ShortestPathProgram(self.model)
        metric = self.cell_cost("delan") if cell_value == "order-metric" else None
        self._roll_mask = tool_roll_joints(self.robot)
        self._run = None if executor in (*PLANNERS, ORACLE) else make_executor(
            self.robot, executor, self.settings, metric_cost=metric, clearance=self.clearance)

    @property
    def steps(self) -> bool:
        """Whether the executor moves by its own step (its transits planned only where that
        fails), not by a planner's path."""
        return self._run is not None

    def cell_cost(self, kind: str):
        """The cell's own learned cost ``kind`` at flange positions (the hand pointing down)."""
        from drake_pickplace.learning.value_functions import (
            ShiftedCost,
            flange_to_tcp_shift,
            get_cell_cost,
        )

        return ShiftedCost(get_cell_cost(self.cell, kind), flange_to_tcp_shift(self.robot))

    def grasp_configurations(self, X_WO: np.ndarray, q_near: np.ndarray, height: float,
                             candidates: int | None = GRASP_CANDIDATES) -> list[np.ndarray]:
        """Configurations with the hand top-down on X_WO, ``height`` above it, at either of
        the gripper's two symmetric yaws, collision-free in the model's current state: IK from
        ``q_near``, the nominal configuration and the flange position's IK solutions, nearest
        ``q_near`` first, until ``candidates`` distinct ones are found a yaw (None: from every
        seed); nearest ``q_near`` first. Each is its joints' 2 pi equivalent nearest ``q_near``
        within the limits (:func:`nearest_equivalent`): the same pose, without a joint's
        needless turn (a shoulder turned by 2 pi sweeps the arm through the table)."""
        from drake_pickplace.ik.joint_space import nearest_equivalent
        from drake_pickplace.ik.solutions import ik_solutions_for

        robot = self.robot
        lower, upper = robot.position_lower, robot.position_upper
        X_top = above(grasp_pose(X_WO), height)
        solutions = ik_solutions_for(robot, flange_position(robot, X_top), self.settings)
        solutions = nearest_equivalent(np.reshape(solutions, (-1, len(q_near))), q_near,
                                       lower, upper)
        solutions = sorted(solutions, key=lambda s: float(np.linalg.norm(s - q_near)))
        seeds = [q_near, robot.nominal_q, *solutions]
        found: list[np.ndarray] = []
        for X in (X_WO, X_WO @ HALF_TURN):
            count = 0
            for seed in seeds:
                q = tcp_configuration(robot, above(grasp_pose(X), height), seed[None],
                                      self.model.collision_free)
                if q is not None:
                    q = nearest_equivalent(q, q_near, lower, upper)
                if q is not None and all(np.linalg.norm(q - f) > 1e-3 for f in found):
                    found.append(q)
                    count += 1
                    if count == candidates:
                        break
        return sorted(found, key=lambda q: float(np.linalg.norm(q - q_near)))

    def axis_line(self, q_top: np.ndarray) -> np.ndarray | None:
        """The joint path from ``q_top`` (the hand top-down :data:`APPROACH_HEIGHT` above a
        grasp) straight down the hand's axis to the grasp; None where IK fails."""
        X_top = tcp_pose(self.robot, q_top)
        count = int(np.ceil(APPROACH_HEIGHT / APPROACH_STEP))
        path = [q_top]
        for i in range(1, count + 1):
            X = X_top.copy()
            X[2, 3] -= APPROACH_HEIGHT * i / count
            q = tcp_configuration(self.robot, X, path[-1][None])
            if q is None:
                return None
            path.append(q)
        return np.array(path)

    def plan(self, sequencer: str = "delan", order: list[int] | None = None) -> Plan:
        """The cell's plan: ``status`` arrived, or failed with ``meta["failure"]`` (the
        segment, its target and why; the plan then holds the start alone)."""
        robot, cell, settings = self.robot, self.cell, self.settings
        layout = cell_layout(robot, cell)
        start = time.perf_counter()
        if order is None and self.cell_value != "none" and sequencer in NETWORKS:
            order = sequence_layout(layout, self.cell_cost(sequencer))["order"]
        elif order is None:
            order = layout_order(robot, layout, sequencer)
        meta = {"robot": robot.name, "cell": cell.name, "cell_file": str(cell.path),
                "sequencer": sequencer, "executor": self.executor,
                "cell_value": self.cell_value,
                "collision_aware": self.collision_aware, "settings": asdict(settings),
                "sequence_time_s": time.perf_counter() - start,
                "approach_height_m": APPROACH_HEIGHT}
        segments: list[Segment] = []
        #: the executor's step durations (s) over the last plan, where it steps
        self.step_times: list[float] = []
        start = time.perf_counter()
        try:
            self._execute(layout, order, segments)
            meta["execute_time_s"] = time.perf_counter() - start
            meta["planned_transits"] = sum(s.planned for s in segments)
            if self.step_times:
                ms = 1e3 * np.asarray(self.step_times)
                meta["step_ms"] = {"median": float(np.median(ms)),
                                   "p99": float(np.percentile(ms, 99)), "max": float(ms.max()),
                                   "steps": len(ms)}
            plan = self._assemble(segments, order, meta)
        except (CellPlanError, ExecutionError, RetimingError) as e:
            k = getattr(e, "segment", None)
            k = len(segments) if k is None else k
            target = getattr(e, "target", segments[-1].target if segments else "")
            meta.update({"status": "failed", "failure": {
                "leg": k, "target": target, "reason": getattr(e, "reason", str(e))},
                "arc_length_rad": 0.0, "duration_s": 0.0, "versions": package_versions(),
                "segments": [_describe(s) for s in segments]})
            return Plan(cell.start_q[None].copy(), np.zeros(1), np.zeros((0, 3)),
                        np.zeros(0, int), list(order), 0.0, meta)
        return plan

    def _execute(self, layout: Layout, order: list[int], segments: list[Segment]) -> None:
        """Appends the plan's segments, executing each transit in its object state."""
        cell = self.cell
        q = cell.start_q.copy()
        placed: frozenset = frozenset()
        for k in order:
            obj = cell.objects[k]
            for where, X_WO, flange in (("pick", obj.X_W_pick, layout.picks[k]),
                                        ("place", obj.X_W_place, layout.places[k])):
                held = k if where == "place" else None
                target = f"object {k} {where}"
                if self._shortest is not None:
                    q_top, line = self._oracle_transit(q, X_WO, placed, held, k, target,
                                                       segments)
                    q = q_top
                else:
                    q = self._transit(q, flange, target, placed, held, segments,
                                      lambda q, X_WO=X_WO: self.grasp_configurations(
                                          X_WO, q, APPROACH_HEIGHT))
                    q_top, line = self._approach_line(X_WO, q, placed, held, k,
                                                      len(segments), target)
                    q = self._roll_along_transit(segments, q_top)
                self._add(segments, self._connect("align", target, q, q_top, placed, held))
                self._add(segments, Segment("approach", target, line, placed, None, k))
                self._add(segments, Segment("retreat", target, line[::-1].copy(), placed, None,
                                            k))
                q = line[0]
                if where == "place":
                    placed = placed | {k}
        if self._shortest is not None:
            self.model.set_state(placed, None)
            path = self._shortest_path(q, cell.start_q)
            if path is None:
                raise CellPlanError(len(segments), "start", "no collision-free path back")
            self._add(segments, Segment("transit", "start", path, placed, None, None))
        else:
            self._transit(q, layout.depot, "start", placed, None, segments,
                          lambda q: [cell.start_q])

    def _roll_along_transit(self, segments: list[Segment], q_top: np.ndarray) -> np.ndarray:
        """Turns the hand's roll that the align to ``q_top`` would make on the spot (the roll
        joints' part of it, :func:`tool_roll_joints`) along the transit just added instead, in
        proportion to its arc length: the tool centre point's path is unchanged, and the joint
        arc length is at most the transit's and the roll's together (the hand turns while it
        moves, as an arm does). Kept only where the turned transit stays inside the joint
        limits and passes the audit; returns where the plan now is."""
        last = segments[-1]
        q = last.q[-1]
        delta = np.where(self._roll_mask, q_top - q, 0.0)
        steps = np.linalg.norm(np.diff(last.q, axis=0), axis=1)
        if last.kind != "transit" or steps.sum() <= 0 or not np.any(np.abs(delta) > 1e-9):
            return q
        turned = last.q + (np.r_[0.0, np.cumsum(steps)] / steps.sum())[:, None] * delta
        if not self.robot.within_limits(turned):
            return q
        self.model.set_state(last.placed, last.held, last.absent)
        audit = self.model.audit(turned)
        if not audit.collision_free:
            return q
        segments[-1] = replace(last, q=turned, min_clearance=audit.min_clearance)
        return turned[-1]

    def _oracle_transit(self, q: np.ndarray, X_WO: np.ndarray, placed: frozenset,
                        held: int | None, k: int, target: str, segments: list[Segment]
                        ) -> tuple[np.ndarray, np.ndarray]:
        """The oracle's transit from ``q`` to the approach of X_WO (among the approaches the
        other executors choose from, :meth:`approach_lines`) with the shortest transit and way
        down and back up; returns that approach's (q_top, line)."""
        states = ((placed, held), (placed, None, k))
        lines = (self.approach_lines(X_WO, q, *states)
                 or self.approach_lines(X_WO, q, *states, candidates=None))
        if not lines:
            raise CellPlanError(len(segments), target, "no collision-free top-down approach "
                                f"({APPROACH_HEIGHT} m down the hand's axis, either grasp yaw)")
        self.model.set_state(placed, held)
        # the nearest tops first: a straight transit no farther tops can beat ends the search
        lines.sort(key=lambda pair: float(np.linalg.norm(pair[0] - q))
                   + 2 * path_arc_length([pair[1]]))
        best = None
        for q_top, line in lines:
            down = 2 * path_arc_length([line])
            if best is not None and np.linalg.norm(q_top - q) + down >= best[0]:
                continue
            path = self._shortest_path(q, q_top)
            if path is None:
                continue
            cost = path_arc_length([path]) + down
            if best is None or cost < best[0]:
                best = (cost, path, q_top, line)
        if best is None:
            raise CellPlanError(len(segments), target, "the joint planner found no "
                                "collision-free path to any approach")
        self._add(segments, Segment("transit", target, best[1], placed, held, None))
        return best[2], best[3]

    def _shortest_path(self, q: np.ndarray, goal: np.ndarray) -> np.ndarray | None:
        """The oracle's path from ``q`` to ``goal`` in the model's current state (the straight
        line, or AORRTC's path, else the joint planner's, shortened), discretised; None if none
        is found."""
        from drake_pickplace.execution.joint_planner import rrt_connect
        from drake_pickplace.execution.ompl_planner import ompl_plan

        robot = self.robot
        path = ompl_plan("aorrtc", q, [goal], robot.position_lower, robot.position_upper,
                         self.model.collision_free)
        if path is None:
            path = rrt_connect(q, goal, robot.position_lower, robot.position_upper,
                               self.model.edge_free, seed=self.settings.seed)
        if path is None:
            return None
        if len(path) > 2:  # (a straight line is already the shortest)
            path, _ = self._shortest.shorten(path)
        return self.validated(path)

    def validated(self, path: np.ndarray) -> np.ndarray | None:
        """The planned joint path ``path`` discretised as it will be audited; a straight piece
        the audit would find inside the padding between the planner's own checks (they sample
        other points of the piece) is planned again under the audit's own check, piece by
        piece; None where that fails. A planner's path therefore passes the audit."""
        from drake_pickplace.execution.joint_planner import rrt_connect
        from drake_pickplace.execution.shortest_path import REPAIR_ITERATIONS

        model, robot = self.model, self.robot

        def audited_free(a: np.ndarray, b: np.ndarray) -> bool:  # the audit's points, exactly
            return model.path_collision_free(discretised(np.array([a, b])))

        free = [audited_free(a, b) for a, b in zip(path[:-1], path[1:])]
        if all(free):
            return discretised(path)
        knots = [path[0]]
        for a, b, ok in zip(path[:-1], path[1:], free):
            piece = np.array([a, b]) if ok else rrt_connect(
                a, b, robot.position_lower, robot.position_upper, audited_free,
                seed=self.settings.seed, max_iterations=REPAIR_ITERATIONS)
            if piece is None:
                return None
            knots += list(piece[1:])
        return discretised(np.array(knots))

    def _transit(self, q: np.ndarray, flange: np.ndarray, target: str, placed: frozenset,
                 held: int | None, segments: list[Segment],
                 goals: Callable[[np.ndarray], list[np.ndarray]]) -> np.ndarray:
        """The executor's transit to ``flange``; for a collision-aware executor whose transit
        collides or does not arrive, the joint planner's path to the first it connects of
        ``goals(q)`` (the top-down configurations above the target, nearest first) instead."""
        self.model.set_state(placed, held)
        if self._run is None:  # a planning baseline
            path = (self._ompl_path(q, goals(q)[:3]) if self.executor in OMPL_PLANNERS
                    else self._planned_path(q, goals(q)[:3]))
            if path is None:
                raise CellPlanError(len(segments), target, "the joint planner found no "
                                    "collision-free path")
            self._add(segments, Segment("transit", target, path, placed, held, None,
                                        planned=True))
            return path[-1]
        try:
            legs = self._run(q, flange[None])
            (leg,) = legs
            self.step_times += getattr(legs, "step_times", [])
            segment = Segment("transit", target, np.asarray(leg), placed, held, None)
            failure = None
        except ExecutionError as e:
            segment, failure = None, str(e).split(": ", 1)[-1]
        if segment is not None:
            try:
                self._add(segments, segment)
                return segment.q[-1]
            except CellPlanError as e:
                failure = e.reason
        if not self.collision_aware:
            raise CellPlanError(len(segments), target, failure)
        self.model.set_state(placed, held)
        path = self._planned_path(q, goals(q)[:3])
        if path is None:
            raise CellPlanError(len(segments), target, f"{failure}; the joint planner found "
                                "no collision-free path either")
        self._add(segments, Segment("transit", target, path, placed, held, None, planned=True))
        return path[-1]

    def approach_lines(self, X_WO: np.ndarray, q_near: np.ndarray, top_state: tuple,
                       line_state: tuple, candidates: int | None = GRASP_CANDIDATES
                       ) -> list[tuple[np.ndarray, np.ndarray]]:
        """The top-down approaches of X_WO: (q_top, the line down the hand's axis) for each
        of :meth:`grasp_configurations` (``candidates``, from ``q_near``) collision-free with
        the model in ``top_state`` whose line is collision-free in ``line_state`` (both
        ``set_state`` arguments)."""
        self.model.set_state(*top_state)
        tops = self.grasp_configurations(X_WO, q_near, APPROACH_HEIGHT, candidates)
        self.model.set_state(*line_state)
        lines = []
        for q_top in tops:
            line = self.axis_line(q_top)
            if line is not None and self.model.audit(line).collision_free:
                lines.append((q_top, line))
        return lines

    def _approach_line(self, X_WO: np.ndarray, q: np.ndarray, placed: frozenset,
                       held: int | None, k: int, segment: int, target: str
                       ) -> tuple[np.ndarray, np.ndarray]:
        """(q_top, the line down the hand's axis) among the approaches of X_WO whose top is
        collision-free with the object ``held`` and whose line is without object ``k``: the
        one with the shortest align from ``q`` and way down and back up (from the first
        candidates a yaw, else from every IK seed)."""
        states = ((placed, held), (placed, None, k))
        lines = (self.approach_lines(X_WO, q, *states)
                 or self.approach_lines(X_WO, q, *states, candidates=None))
        if not lines:
            raise CellPlanError(segment, target, "no collision-free top-down approach "
                                f"({APPROACH_HEIGHT} m down the hand's axis, either grasp yaw)")
        # the align to it and the way down and back up
        return min(lines, key=lambda pair: float(np.linalg.norm(pair[0] - q))
                   + 2 * path_arc_length([pair[1]]))

    def _connect(self, kind: str, target: str, q_a: np.ndarray, q_b: np.ndarray,
                 placed: frozenset, held: int | None) -> Segment:
        """The joint line from ``q_a`` to ``q_b`` where it is collision-free, else the joint
        planner's path (``planned``)."""
        self.model.set_state(placed, held)
        if self.model.edge_free(q_a, q_b):
            return Segment(kind, target, joint_line(q_a, q_b), placed, held, None)
        path = self._planned_path(q_a, [q_b])
        if path is None:
            raise CellPlanError(None, target, f"no collision-free path for the {kind}")
        return Segment(kind, target, path, placed, held, None, planned=True)

    def _ompl_path(self, q: np.ndarray, goals) -> np.ndarray | None:
        """The executor's OMPL planner from ``q`` to any of ``goals``, simplified, its straight
        pieces discretised; None if it connects none."""
        from drake_pickplace.execution.ompl_planner import ompl_plan

        robot = self.robot
        if not goals:
            return None
        path = ompl_plan(OMPL_PLANNERS[self.executor], q, goals, robot.position_lower,
                         robot.position_upper, self.model.collision_free)
        return None if path is None else self.validated(path)

    def _planned_path(self, q: np.ndarray, goals) -> np.ndarray | None:
        """The joint planner's path from ``q`` to the first of ``goals`` it connects, its
        straight pieces discretised; None if it connects none."""
        from drake_pickplace.execution.joint_planner import rrt_connect

        robot = self.robot
        for goal in goals:
            path = rrt_connect(q, goal, robot.position_lower, robot.position_upper,
                               self.model.edge_free, seed=self.settings.seed)
            if path is not None and (path := self.validated(path)) is not None:
                return path
        return None

    def _add(self, segments: list[Segment], segment: Segment) -> None:
        """Audits ``segment`` in its object state and appends it; a collision, or a segment
        that does not start where the one before ends, raises."""
        start = segments[-1].q[-1] if segments else self.cell.start_q
        if np.max(np.abs(segment.q[0] - start)) > 1e-6:
            raise CellPlanError(len(segments), segment.target, f"the {segment.kind} does not "
                                "start where the plan is (a discontinuous path)")
        self.model.set_state(segment.placed, segment.held, segment.absent)
        audit = self.model.audit(segment.q)
        segment.min_clearance = audit.min_clearance
        if not audit.collision_free:
            padding = float(self.model.checker.GetPaddingMatrix().max())
            inside = (f", inside the {1e3 * padding:.0f} mm padding"
                      if audit.min_clearance >= 0 else "")
            raise CellPlanError(len(segments), segment.target, f"collision on the "
                                f"{segment.kind} (clearance {1e3 * audit.min_clearance:.1f} mm"
                                f"{inside})")
        segments.append(segment)

    def _assemble(self, segments: list[Segment], order: list[int], meta: dict) -> Plan:
        robot = self.robot
        qs, ts, index, t0, retried = [self.cell.start_q[None]], [np.zeros(1)], [], 0.0, []
        targets = []
        for k, segment in enumerate(segments):
            if len(segment.q) > 1 and np.max(np.abs(np.diff(segment.q, axis=0))) > 1e-9:
                t, q, report = retime_leg_report(robot, segment.q)
                if report["failed_tries"]:
                    retried.append({"leg": k, **report})
                qs.append(q[1:])
                ts.append(t0 + t[1:])
                t0 += t[-1]
            if segment.kind == "approach" or (segment.kind == "transit"
                                              and segment.target == "start"):
                targets.append(tcp_pose(robot, segment.q[-1])[:3, 3])
                index.append(sum(len(a) for a in qs) - 1)
        q_all, t_all = np.vstack(qs), np.concatenate(ts)
        if not robot.within_limits(q_all):
            raise CellPlanError(len(segments) - 1, "plan", "leaves the joint position limits")
        arc = path_arc_length([s.q for s in segments])
        meta.update({"status": "arrived", "failure": None, "arc_length_rad": arc,
                     "duration_s": float(t_all[-1]),
                     "min_clearance_m": float(min(s.min_clearance for s in segments)),
                     "segments": [_describe(s) for s in segments],
                     "retiming": {"retried_legs": retried}, "versions": package_versions()})
        return Plan(q_all, t_all, np.array(targets), np.array(index), list(order), arc, meta)


def discretised(path: np.ndarray) -> np.ndarray:
    """The piecewise-linear joint path ``path`` with its straight pieces sampled as
    :func:`~drake_pickplace.execution.legs.joint_line` samples a line."""
    return np.vstack([joint_line(a, b)[:-1] for a, b in zip(path[:-1], path[1:])]
                     + [path[-1:]])


def _describe(segment: Segment) -> dict:
    return {"kind": segment.kind, "target": segment.target,
            "arc_length_rad": path_arc_length([segment.q]),
            "min_clearance_m": None if np.isnan(segment.min_clearance)
            else float(segment.min_clearance), "planned": segment.planned}
