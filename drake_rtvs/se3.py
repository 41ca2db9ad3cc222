"""Rigid-body motion of the camera: the SE(3) exponential of a camera-frame twist."""

from __future__ import annotations

import numpy as np
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix


def skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -w[2], w[1]], [w[2], 0.0, -w[0]], [-w[1], w[0], 0.0]])


def se3_exp(twist: np.ndarray) -> np.ndarray:
    """4x4 exp of the twist (v, w) (linear first, as the camera velocity (v, omega))."""
    v, w = np.asarray(twist[:3], float), np.asarray(twist[3:], float)
    theta = np.linalg.norm(w)
    W = skew(w)
    if theta < 1e-9:
        R = np.eye(3) + W
        V = np.eye(3) + 0.5 * W
    else:
        a = np.sin(theta) / theta
        b = (1 - np.cos(theta)) / theta**2
        c = (theta - np.sin(theta)) / theta**3
        R = np.eye(3) + a * W + b * W @ W
        V = np.eye(3) + b * W + c * W @ W
    X = np.eye(4)
    X[:3, :3] = R
    X[:3, 3] = V @ v
    return X


def apply_twist(X_WC: np.ndarray, twist: np.ndarray, dt: float) -> np.ndarray:
    """The camera pose after moving with the camera-frame ``twist`` for ``dt`` seconds."""
    return X_WC @ se3_exp(np.asarray(twist, float) * dt)


def pose_from_xyz_rpy(xyz, rpy_deg) -> np.ndarray:
    """X_WC from a position and Drake RollPitchYaw angles in degrees (R = Rz Ry Rx)."""
    return RigidTransform(RollPitchYaw(np.deg2rad(rpy_deg)), np.asarray(xyz, float)).GetAsMatrix4()


def xyz_rpy_from_pose(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(position, Drake RollPitchYaw angles in degrees) of a pose: the inverse of
    :func:`pose_from_xyz_rpy`."""
    transform = RigidTransform(np.asarray(X, float))
    return transform.translation().copy(), np.rad2deg(
        RollPitchYaw(transform.rotation()).vector())


def pose_error(X_a: np.ndarray, X_b: np.ndarray) -> tuple[float, float]:
    """(translation error in m, rotation error in degrees) between two poses."""
    dt = float(np.linalg.norm(X_a[:3, 3] - X_b[:3, 3]))
    R = RotationMatrix(X_a[:3, :3]).inverse().multiply(RotationMatrix(X_b[:3, :3]))
    angle = float(np.degrees(R.ToAngleAxis().angle()))
    return dt, angle


def rotation_about(axis: np.ndarray, angle: float) -> np.ndarray:
    """The rotation matrix of ``angle`` (rad) about the unit ``axis``."""
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * K + (1 - np.cos(angle)) * K @ K
