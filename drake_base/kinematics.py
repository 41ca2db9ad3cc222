"""Batched forward kinematics and point Jacobians of a serial revolute chain, in numpy.

The chain is read from a finalized MultibodyPlant (every joint between the world and the
end-effector body, revolute or weld), so it matches the plant exactly, and evaluates thousands of
configurations at once: the inner loops of dataset generation, metric IK and the value-function
plots use it instead of a Context round trip per configuration.
"""

from __future__ import annotations

import numpy as np
from pydrake.multibody.tree import RevoluteJoint, WeldJoint

_EYE = np.eye(3)


class SerialChainKinematics:
    """FK of the end-effector point and its translational Jacobian for batches of q."""

    def __init__(self, plant, end_effector_frame, p_EP: np.ndarray | None = None):
        """Reads the chain world -> ``end_effector_frame`` from a finalized ``plant``.

        ``p_EP`` is the controlled point in the end-effector frame (the frame origin by default).
        Consecutive fixed transforms (weld joints, joint frame offsets) are folded together, so
        evaluation costs one fixed transform and one rotation per revolute joint.
        """
        body = end_effector_frame.body()
        X_BE = end_effector_frame.GetFixedPoseInBodyFrame().GetAsMatrix4()
        p = np.zeros(3) if p_EP is None else np.asarray(p_EP, float)
        p_B = (X_BE @ np.r_[p, 1.0])[:3]
        child_of = {}
        for index in plant.GetJointIndices():
            joint = plant.get_joint(index)
            child_of[joint.child_body().index()] = joint
        # Walk from the end effector to the world, collecting (X_PF, axis, q_index, X_MC).
        chain = []
        world = plant.world_body().index()
        while body.index() != world:
            joint = child_of.get(body.index())
            if joint is None:
                raise ValueError(f"body {body.name()!r} is not connected to the world by joints")
            X_PF = joint.frame_on_parent().GetFixedPoseInBodyFrame().GetAsMatrix4()
            X_MC = np.linalg.inv(joint.frame_on_child().GetFixedPoseInBodyFrame().GetAsMatrix4())
            if isinstance(joint, RevoluteJoint):
                chain.append((X_PF, np.asarray(joint.revolute_axis(), float),
                              joint.position_start(), X_MC))
            elif isinstance(joint, WeldJoint):
                chain.append((X_PF @ joint.X_FM().GetAsMatrix4() @ X_MC, None, -1, np.eye(4)))
            else:
                raise TypeError(f"joint {joint.name()!r} of type {joint.type_name()} is not "
                                "supported (revolute or weld only)")
            body = joint.parent_body()
        # Fold into: fixed_0, rot(q_a), fixed_1, rot(q_b), ..., fixed_m, then the point p_B.
        fixed = [np.eye(4)]
        self._axes: list[tuple[int, np.ndarray, np.ndarray, np.ndarray]] = []
        for X_PF, axis, q_index, X_MC in chain[::-1]:
            fixed[-1] = fixed[-1] @ X_PF
            if axis is not None:
                K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]],
                              [-axis[1], axis[0], 0.0]])
                self._axes.append((q_index, axis, K, K @ K))
                fixed.append(np.eye(4))
            fixed[-1] = fixed[-1] @ X_MC
        self._fixed_R = [X[:3, :3].copy() for X in fixed]
        self._fixed_t = [X[:3, 3].copy() for X in fixed]
        self._p_last = self._fixed_R[-1] @ p_B + self._fixed_t[-1]
        self._R_last = self._fixed_R[-1] @ X_BE[:3, :3]  # world-chain end -> frame E
        self.num_positions = plant.num_positions()

    def _frames(self, q: np.ndarray):
        """World axis and origin of each revolute joint, the end-effector point and rotation."""
        B = q.shape[0]
        if B == 1:
            return self._frames_of_one(q[0])
        R = np.broadcast_to(self._fixed_R[0], (B, 3, 3))
        t = np.broadcast_to(self._fixed_t[0], (B, 3))
        axes = []
        for k, (index, axis, K, K2) in enumerate(self._axes):
            axes.append((index, R @ axis, t))
            s = np.sin(q[:, index])[:, None, None]
            c = 1.0 - np.cos(q[:, index])[:, None, None]
            R = R + s * (R @ K) + c * (R @ K2)
            if k + 1 < len(self._axes):
                t = t + R @ self._fixed_t[k + 1]
                R = R @ self._fixed_R[k + 1]
        p = t + R @ self._p_last
        R_end = R @ self._R_last
        return axes, p, R_end

    def _frames_of_one(self, q: np.ndarray):
        """:meth:`_frames` of a batch of one, in 3x3 products (a controller's every step: the
        batched products' overhead is most of their cost on one configuration)."""
        R, t = self._fixed_R[0], self._fixed_t[0]
        axes = []
        for k, (index, axis, K, K2) in enumerate(self._axes):
            axes.append((index, (R @ axis)[None], t[None]))
            R = R @ (_EYE + np.sin(q[index]) * K + (1.0 - np.cos(q[index])) * K2)
            if k + 1 < len(self._axes):
                t = t + R @ self._fixed_t[k + 1]
                R = R @ self._fixed_R[k + 1]
        return axes, (t + R @ self._p_last)[None], (R @ self._R_last)[None]

    def _as_batch(self, q) -> tuple[np.ndarray, bool]:
        q = np.asarray(q, float)
        single = q.ndim == 1
        q = np.atleast_2d(q)
        if q.shape[1] != self.num_positions:
            raise ValueError(f"q has {q.shape[1]} entries; the robot has {self.num_positions}")
        return q, single

    def rotation_and_position(self, q) -> tuple[np.ndarray, np.ndarray]:
        """The end-effector frame's rotation R_WE and the controlled point, batched like
        :meth:`position` (no Jacobians)."""
        q, single = self._as_batch(q)
        _, p, R = self._frames(q)
        return (R[0], p[0]) if single else (R, p)

    def position(self, q) -> np.ndarray:
        """End-effector point in world, (3,) for one q or (B, 3) for a batch."""
        q, single = self._as_batch(q)
        _, p, _ = self._frames(q)
        return p[0] if single else p

    def pose_and_jacobians(self, q):
        """(R_WE (B,3,3), p_WP (B,3), J_v (B,3,n), J_w (B,3,n)): the end-effector frame's
        rotation, the controlled point, its translational and the frame's angular Jacobian."""
        q, single = self._as_batch(q)
        axes, p, R = self._frames(q)
        Jv = np.zeros((q.shape[0], 3, self.num_positions))
        Jw = np.zeros_like(Jv)
        columns = [index for index, _, _ in axes]
        w = np.stack([w for _, w, _ in axes], axis=-1)  # (B, 3, joints)
        d = p[:, :, None] - np.stack([o for _, _, o in axes], axis=-1)
        # w x d by columns, written out: np.cross costs ~20 us a call on small arrays
        Jv[:, 0, columns] = w[:, 1] * d[:, 2] - w[:, 2] * d[:, 1]
        Jv[:, 1, columns] = w[:, 2] * d[:, 0] - w[:, 0] * d[:, 2]
        Jv[:, 2, columns] = w[:, 0] * d[:, 1] - w[:, 1] * d[:, 0]
        Jw[:, :, columns] = w
        if single:
            return R[0], p[0], Jv[0], Jw[0]
        return R, p, Jv, Jw

    def position_and_jacobian(self, q) -> tuple[np.ndarray, np.ndarray]:
        """End-effector point (B,3) and translational Jacobian dp/dq (B,3,n)."""
        _, p, J, _ = self.pose_and_jacobians(q)
        return p, J
