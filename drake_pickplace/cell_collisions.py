"""The collision model of a work cell, in Drake: one ``SceneGraphCollisionChecker``.

The checker's plant holds the arm, its gripper welded to the flange (its fingers open), the table
and the obstacles; self-collisions count, adjacent links filtered as the models say. The objects
are added to the checker as shapes: those not yet picked stand at their picks, the placed ones at
their places, and the held one is attached to the gripper (it moves with the hand and counts
against everything else) from its pick to its place (:meth:`CellCollisionModel.set_state`).
Contacts the arm's base links make with the table they stand on are the mount's and are
filtered. Configurations are the arm's joints; the fingers are held open (closed on a held
object: the held object's shape covers the gap).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_pickplace.cells import Cell

#: The checker's padding (m) between the robot (with a held object) and the environment.
PADDING = 0.005
#: An audited path is checked at least every this many radians of joint motion.
AUDIT_STEP = 0.01
#: How far (m) the clearance query looks.
INFLUENCE = 0.2


@dataclass(frozen=True)
class PathAudit:
    """A joint path's collision audit: collision-free or not, the first colliding
    configuration's index in the densified path (-1: none), and the minimum clearance (m, the
    signed distance between the robot with its load and anything else, padding excluded)."""

    collision_free: bool
    first_collision: int
    min_clearance: float
    checked: int  # configurations checked


class CellCollisionModel:
    """The collision model of ``cell`` (see the module's docstring); ``fingers``: the finger
    joints' positions the checker holds (default: the gripper's ``open_positions``)."""

    def __init__(self, cell: Cell, padding: float = PADDING,
                 fingers: np.ndarray | None = None):
        from pydrake.math import RigidTransform
        from pydrake.multibody.plant import CoulombFriction
        from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

        from drake_base.robots import get_robot

        self.cell = cell
        self.robot = get_robot(cell.robot)
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        arm = self.robot.add_to_plant(plant, builder.scene_graph())
        hand = self.robot.add_gripper_to_plant(plant, builder.scene_graph())
        for shape in cell.fixed:
            plant.RegisterCollisionGeometry(plant.world_body(), RigidTransform(shape.X_WS),
                                            shape.drake_shape(), shape.name,
                                            CoulombFriction(0.5, 0.5))
        plant.Finalize()
        self._plant = plant
        self._n_arm = self.robot.num_positions
        gripper = self.robot.config.gripper
        self._fingers = np.asarray(gripper.open_positions if fingers is None else fingers,
                                   float)
        if plant.num_positions() != self._n_arm + len(self._fingers):
            raise ValueError(f"robot {cell.robot!r}: the gripper has "
                             f"{plant.num_positions() - self._n_arm} joints, open_positions "
                             f"gives {len(self._fingers)}")
        self.checker = SceneGraphCollisionChecker(
            model=builder.Build(), robot_model_instances=[arm, hand], edge_step_size=AUDIT_STEP,
            env_collision_padding=padding, self_collision_padding=0.0)
        self._hand_body = plant.GetFrameByName(gripper.base_frame, hand).body()
        self._X_HT = np.eye(4)
        self._X_HT[:3, 3] = gripper.tcp_xyz
        self._filter_mount(arm)
        self.set_state(frozenset(), None)

    def _filter_mount(self, arm) -> None:
        """Filters the table's contacts with the arm's base and first link at the start."""
        plant = self._plant
        world = plant.world_body().index()
        base = [b for b in plant.GetBodyIndices(arm) if self._depth(b) <= 1]
        clearance = self.checker.CalcRobotClearance(self.full(self.cell.start_q), PADDING)
        for d, a, b in zip(clearance.distances(), clearance.robot_indices(),
                           clearance.other_indices()):
            if d < 0 and a in base and b == world:
                self.checker.SetCollisionFilteredBetween(a, b, True)

    def _depth(self, body_index) -> int:
        plant = self._plant
        depth, body = 0, plant.get_body(body_index)
        while body.index() != plant.world_body().index():
            joint = next(j for j in map(plant.get_joint, plant.GetJointIndices())
                         if j.child_body().index() == body.index())
            if joint.num_positions() > 0:
                depth += 1
            body = joint.parent_body()
        return depth

    def full(self, q) -> np.ndarray:
        """The checker's configuration: the arm's joints ``q`` and the fingers open."""
        return np.r_[np.asarray(q, float), self._fingers]

    def set_state(self, placed, held: int | None, absent: int | None = None) -> None:
        """The objects' state: ``placed`` (indices) at their places, ``held`` in the gripper
        at the grasp (its centre at the tool centre point, its yaw the hand's), ``absent`` left
        out (the object being grasped or released: it rests on its support, so the hand's
        final approach is checked without it), the rest at their picks."""
        from pydrake.math import RigidTransform

        placed = frozenset(placed)
        if held is not None and held in placed:
            raise ValueError(f"object {held} cannot be both held and placed")
        self.checker.RemoveAllAddedCollisionShapes()
        world = self._plant.world_body()
        for obj in self.cell.objects:
            if obj.index in (held, absent):
                continue
            shape = obj.shape("place" if obj.index in placed else "pick")
            self.checker.AddCollisionShapeToBody("objects", world, shape.drake_shape(),
                                                 RigidTransform(shape.X_WS))
        if held is not None:
            obj = self.cell.objects[held]
            self.checker.AddCollisionShapeToBody(
                "held", self._hand_body, obj.shape("pick").drake_shape(),
                RigidTransform(self._X_HT))
        self.held, self.placed, self.absent = held, placed, absent

    def set_fixed_only(self) -> None:
        """No object anywhere: the table and the obstacles alone (the state a cell's
        ground-truth arc lengths are computed in)."""
        self.checker.RemoveAllAddedCollisionShapes()
        self.held, self.placed, self.absent = None, frozenset(), None

    def collision_free(self, q) -> bool:
        return bool(self.checker.CheckConfigCollisionFree(self.full(q)))

    def edge_free(self, q_a, q_b) -> bool:
        """Whether the straight joint edge from ``q_a`` to ``q_b`` is collision-free (checked at
        :data:`AUDIT_STEP`)."""
        return bool(self.checker.CheckEdgeCollisionFree(self.full(q_a), self.full(q_b)))

    def distance_rows(self, q, influence: float) -> tuple[np.ndarray, np.ndarray]:
        """The signed distances (m, padding taken off) within ``influence`` of the robot (with
        its load) to anything else at arm configuration ``q``, and their Jacobians with respect
        to the arm's joints (K, n)."""
        clearance = self.checker.CalcRobotClearance(self.full(q), influence)
        return (np.asarray(clearance.distances(), float),
                np.asarray(clearance.jacobians(), float).reshape(-1, len(self.full(q)))
                [:, :self._n_arm])

    def clearance(self, q) -> float:
        """The smallest signed distance (m) between the robot (with its load) and anything
        else within INFLUENCE (INFLUENCE where nothing is nearer)."""
        distances = self.checker.CalcRobotClearance(self.full(q), INFLUENCE).distances()
        return float(min(distances, default=INFLUENCE)) + self.checker.GetPaddingMatrix().max()

    def path_collision_free(self, path) -> bool:
        """The collision verdict of :meth:`audit` alone: ``path`` (K, n; piecewise linear) free
        at the same configurations, without the clearance queries."""
        return all(self.collision_free(q)
                   for q in densify(np.asarray(path, float), AUDIT_STEP))

    def audit(self, path) -> PathAudit:
        """Checks joint path ``path`` (K, n; piecewise linear) every :data:`AUDIT_STEP`
        radians at most, in the current object state."""
        dense = densify(np.asarray(path, float), AUDIT_STEP)
        first, smallest = -1, np.inf
        for k, q in enumerate(dense):
            smallest = min(smallest, self.clearance(q))
            if first < 0 and not self.collision_free(q):
                first = k
        return PathAudit(first < 0, first, float(smallest), len(dense))


class CellClearance:
    """The cell's :class:`~drake_pickplace.execution.clearance.ClearanceRows` in its current
    object state: what a collision-aware executor's steps keep their distance from."""

    def __init__(self, model: CellCollisionModel, influence: float | None = None,
                 max_rows: int | None = None):
        from drake_pickplace.execution import clearance

        self.model = model
        self.influence = clearance.INFLUENCE_DISTANCE if influence is None else influence
        self.max_rows = clearance.MAX_ROWS if max_rows is None else max_rows

    def __call__(self, q) -> tuple[np.ndarray, np.ndarray]:
        return self.model.distance_rows(q, self.influence)

    def collision_free(self, q) -> bool:
        return self.model.collision_free(q)


def densify(path: np.ndarray, step: float) -> np.ndarray:
    """The piecewise-linear joint path ``path`` (K, n) with configurations inserted so no two
    consecutive ones differ by more than ``step`` in any joint."""
    path = np.atleast_2d(path)
    out = [path[0]]
    for a, b in zip(path[:-1], path[1:]):
        count = max(1, int(np.ceil(np.max(np.abs(b - a)) / step)))
        out += [a + (b - a) * (i / count) for i in range(1, count + 1)]
    return np.array(out)
