"""Batched forward kinematics and point Jacobians of a serial revolute chain, in numpy.

The chain is read from a finalized MultibodyPlant (every joint between the world and the
end-effector body, revolute or weld), so it matches the plant exactly, and evaluates thousands of
configurations at once: the inner loops of dataset generation, metric IK and the value-function
plots use it instead of a Context round trip per configuration.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.multibody.tree import RevoluteJoint, WeldJoint


def _skew_exp(axis: np.ndarray, angle: np.ndarray) -> np.ndarray:
    """Batched rotation matrices about a unit ``axis`` by ``angle`` (B,) -> (B, 3, 3)."""
    x, y, z = axis
    K = np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])
    s = np.sin(angle)[:, None, None]
    c = np.cos(angle)[:, None, None]
    return np.eye(3) + s * K + (1.0 - c) * (K @ K)


@dataclass(frozen=True)
class _Link:
    """One joint of the chain: X_PJ = fixed_before @ joint(q) @ fixed_after."""

    fixed_before: np.ndarray  # 4x4, parent body -> joint's frame on parent (F)
    fixed_after: np.ndarray  # 4x4, joint's frame on child (M) -> child body
    axis: np.ndarray | None  # unit axis in F (=M) for revolute; None for weld
    q_index: int  # position index in the plant's q, or -1 for weld


class SerialChainKinematics:
    """FK of the end-effector point and its translational Jacobian for batches of q."""

    def __init__(self, plant, end_effector_frame, p_EP: np.ndarray | None = None):
        """Reads the chain world -> ``end_effector_frame`` from a finalized ``plant``.

        ``p_EP`` is the controlled point in the end-effector frame (the frame origin by default).
        """
        body = end_effector_frame.body()
        X_BE = end_effector_frame.GetFixedPoseInBodyFrame().GetAsMatrix4()
        p = np.zeros(3) if p_EP is None else np.asarray(p_EP, float)
        self._p_B = (X_BE @ np.r_[p, 1.0])[:3]
        child_of = {}
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            child_of[joint.child_body().index()] = joint
        links: list[_Link] = []
        world = plant.world_body().index()
        while body.index() != world:
            joint = child_of.get(body.index())
            if joint is None:
                raise ValueError(f"body {body.name()!r} is not connected to the world by joints")
            X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
            X_CM = joint.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix4()
            X_MC = np.linalg.inv(X_CM)
            if isinstance(joint, RevoluteJoint):
                links.append(_Link(X_PF, X_MC, np.asarray(joint.revolute_axis(), float),
                                   joint.position_start()))
            elif isinstance(joint, WeldJoint):
                X_FM = joint.X_FM().GetAsMatrix4()
                links.append(_Link(X_PF @ X_FM @ X_MC, np.eye(4), None, -1))
            else:
                raise TypeError(f"joint {joint.name()!r} of type {joint.type_name()} is not "
                                "supported (revolute or weld only)")
            body = joint.parent_body()
        self._links = links[::-1]
        self.num_positions = plant.num_positions()

    def _frames(self, q: np.ndarray):
        """World rotation/translation of each revolute joint frame and the end-effector point."""
        B = q.shape[0]
        R = np.broadcast_to(np.eye(3), (B, 3, 3))
        t = np.zeros((B, 3))
        axes, origins = [], []
        for link in self._links:
            R_fixed, t_fixed = link.fixed_before[:3, :3], link.fixed_before[:3, 3]
            t = t + R @ t_fixed
            R = R @ R_fixed
            if link.axis is not None:
                axes.append((link.q_index, R @ link.axis, t))
                R = R @ _skew_exp(link.axis, q[:, link.q_index])
            R_after, t_after = link.fixed_after[:3, :3], link.fixed_after[:3, 3]
            t = t + R @ t_after
            R = R @ R_after
        p = t + R @ self._p_B
        return axes, p, R

    def _as_batch(self, q) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        if q.shape[1] != self.num_positions:
            raise ValueError(f"q has {q.shape[1]} entries; the robot has {self.num_positions}")
        return q, single

    def position(self, q) -> np.ndarray:
        """End-effector point in world, (3,) for one q or (B, 3) for a batch."""
        q, single = self._as_batch(q)
        _, p, _ = self._frames(q)
        return p[0] if single else p

    def pose(self, q) -> tuple[np.ndarray, np.ndarray]:
        """(R_WE, p_WE) of the end-effector frame, batched like :meth:`position`."""
        q, single = self._as_batch(q)
        _, p, R = self._frames(q)
        return (R[0], p[0]) if single else (R, p)

    def position_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """End-effector point (B,3) and translational Jacobian dp/dq (B,3,n)."""
        q, single = self._as_batch(q)
        axes, p, _ = self._frames(q)
        J = np.zeros((q.shape[0], 3, self.num_positions))
        for index, w, o in axes:
            J[:, :, index] = np.cross(w, p - o)
        return (p[0], J[0]) if single else (p, J)
