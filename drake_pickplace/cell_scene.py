"""A work cell in a MultibodyPlant: the arm, its gripper welded to the flange, the table and the
obstacles welded to the world, the objects as free bodies (what replays and Diagrams show; the
collision model is :mod:`~drake_pickplace.cell_collisions`)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_pickplace.cells import Cell

#: Colours of the fixed shapes and the objects (RGBA).
FIXED_COLOR = (0.62, 0.58, 0.52, 1.0)
OBJECT_COLOR = (0.9, 0.45, 0.1, 1.0)
#: An object's mass (kg) in the plant (only its geometry matters here).
OBJECT_MASS = 0.1


@dataclass
class CellPlant:
    """What :func:`add_cell_to_plant` added: the arm's and the gripper's model instances and
    the objects' bodies (the cell's order)."""

    arm: object
    hand: object
    objects: list


def add_cell_to_plant(cell: Cell, plant, scene_graph=None,
                      packages: dict[str, str] | None = None) -> CellPlant:
    """Adds ``cell`` to ``plant`` (not finalized; the arm first, so its joints lead the
    plant's positions, then the gripper's, then the objects' free bodies)."""
    from pydrake.geometry import Box
    from pydrake.math import RigidTransform
    from pydrake.multibody.plant import CoulombFriction
    from pydrake.multibody.tree import SpatialInertia

    from drake_base.robots import get_robot

    robot = get_robot(cell.robot)
    arm = robot.add_to_plant(plant, scene_graph, packages)
    hand = robot.add_gripper_to_plant(plant, scene_graph, packages)
    world = plant.world_body()
    for shape in cell.fixed:
        X = RigidTransform(shape.X_WS)
        plant.RegisterVisualGeometry(world, X, shape.drake_shape(), shape.name,
                                     np.asarray(FIXED_COLOR))
        plant.RegisterCollisionGeometry(world, X, shape.drake_shape(), shape.name,
                                        CoulombFriction(0.5, 0.5))
    bodies = []
    for obj in cell.objects:
        instance = plant.AddModelInstance(f"object_{obj.index}")
        body = plant.AddRigidBody(f"object_{obj.index}", instance,
                                  SpatialInertia.SolidBoxWithMass(OBJECT_MASS, *obj.size))
        plant.RegisterVisualGeometry(body, RigidTransform(), Box(*obj.size), "box",
                                     np.asarray(OBJECT_COLOR))
        plant.RegisterCollisionGeometry(body, RigidTransform(), Box(*obj.size), "box",
                                        CoulombFriction(0.5, 0.5))
        bodies.append(body)
    return CellPlant(arm, hand, bodies)


def set_cell_state(cell: Cell, plant, plant_context, parts: CellPlant, q, fingers,
                   object_poses) -> None:
    """Sets the arm's joints ``q``, the gripper's ``fingers`` and each object's pose X_WO."""
    from pydrake.math import RigidTransform

    plant.SetPositions(plant_context, parts.arm, np.asarray(q, float))
    if len(fingers):
        plant.SetPositions(plant_context, parts.hand, np.asarray(fingers, float))
    for body, X in zip(parts.objects, object_poses):
        plant.SetFreeBodyPose(plant_context, body, RigidTransform(X))
