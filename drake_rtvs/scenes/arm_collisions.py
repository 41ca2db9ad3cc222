"""Collisions of an eye-in-hand scene's arm: with itself and with the scene's boxes.

One Drake ``SceneGraphCollisionChecker`` per scene, on a plant holding the arm (its model's
collision geometry, adjacent links filtered as the model says) and every box of the scene as
world collision geometry. Contacts the arm already makes at the scene's goal configuration (by
definition a valid pose: a link resting on the surface the arm is mounted on) are its mount's and
are filtered. The random-start protocol keeps only collision-free arm starts.
"""

from __future__ import annotations

import numpy as np

from drake_rtvs.scenes.scene import Scene
from drake_rtvs.se3 import pose_from_xyz_rpy

#: Clearance (m) the arm keeps from the scene's boxes (the checker's environment padding).
ENVIRONMENT_PADDING = 0.005


class ArmSceneCollisions:
    """Whether the arm of eye-in-hand ``scene`` is collision-free at a configuration."""

    def __init__(self, scene: Scene, padding: float = ENVIRONMENT_PADDING):
        from pydrake.geometry import Box
        from pydrake.math import RigidTransform
        from pydrake.multibody.plant import CoulombFriction
        from pydrake.planning import RobotDiagramBuilder, SceneGraphCollisionChecker

        from drake_base.robots import get_robot

        if scene.arm is None:
            raise ValueError(f"scene {scene.name!r} has no arm")
        builder = RobotDiagramBuilder(time_step=0.0)
        plant = builder.plant()
        instance = get_robot(scene.arm.robot).add_to_plant(plant, builder.scene_graph())
        for k, obj in enumerate(scene.config.objects):
            if obj.box is None:
                continue
            plant.RegisterCollisionGeometry(
                plant.world_body(), RigidTransform(pose_from_xyz_rpy(obj.xyz, obj.rpy_deg)),
                Box(*obj.box), f"object_{k}", CoulombFriction(0.5, 0.5))
        plant.Finalize()
        self._checker = SceneGraphCollisionChecker(
            model=builder.Build(), robot_model_instances=[instance], edge_step_size=0.05,
            env_collision_padding=padding, self_collision_padding=0.0)
        clearance = self._checker.CalcRobotClearance(scene.arm.q_goal, padding)
        for distance, a, b in zip(clearance.distances(), clearance.robot_indices(),
                                  clearance.other_indices()):
            if distance < 0:
                self._checker.SetCollisionFilteredBetween(a, b, True)

    def collision_free(self, q) -> bool:
        return bool(self._checker.CheckConfigCollisionFree(np.asarray(q, float)))
