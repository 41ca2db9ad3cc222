"""The interaction matrix of image points (thesis eq. 3.3), in pixel units.

For a point at pixel (u, v) with normalised coordinates x = (u - cx) / fx, y = (v - cy) / fy and
inverse depth rho = 1 / Z, the camera twist (v, omega) (camera frame: +z optical axis, +x right,
+y down, as in Drake) moves it in the image at

    xdot = -rho v_x + x rho v_z + x y w_x - (1 + x^2) w_y + y w_z
    ydot = -rho v_y + y rho v_z + (1 + y^2) w_x - x y w_y - x w_z

and udot = fx xdot, vdot = fy ydot: the rows here are in pixels per second, the units of the
optical flow they are compared with. (cx goes with u and fx; cy with v and fy.)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Intrinsics:
    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float
    near: float = 0.05  # the depth camera's range (m)
    far: float = 30.0

    @classmethod
    def from_camera_info(cls, info, near: float = 0.05, far: float = 30.0) -> Intrinsics:
        return cls(info.width(), info.height(), info.focal_x(), info.focal_y(),
                   info.center_x(), info.center_y(), near, far)


def pixel_grid(intrinsics: Intrinsics, stride: int = 7) -> tuple[np.ndarray, np.ndarray]:
    """Row and column indices of the stride-``stride`` sampling grid (the method's 7x7 kernel
    with K[0, 0] = 1 and stride 7 keeps the top-left pixel of each block)."""
    rows = np.arange(0, intrinsics.height, stride)
    cols = np.arange(0, intrinsics.width, stride)
    r, c = np.meshgrid(rows, cols, indexing="ij")
    return r.ravel(), c.ravel()


def interaction_matrix(intrinsics: Intrinsics, rows: np.ndarray, cols: np.ndarray,
                       inverse_depth: np.ndarray) -> np.ndarray:
    """(2P, 6) pixel-unit interaction matrix: rows [u_0, v_0, u_1, v_1, ...] per point."""
    k = intrinsics
    x = (cols - k.cx) / k.fx
    y = (rows - k.cy) / k.fy
    rho = np.asarray(inverse_depth, float)
    L = np.empty((len(x), 2, 6))
    L[:, 0] = np.stack([-rho, np.zeros_like(x), x * rho, x * y, -(1 + x * x), y], axis=1) * k.fx
    L[:, 1] = np.stack([np.zeros_like(x), -rho, y * rho, 1 + y * y, -x * y, -x], axis=1) * k.fy
    return L.reshape(-1, 6)


def sample_flow(flow: np.ndarray, rows: np.ndarray, cols: np.ndarray) -> np.ndarray:
    """The flow (H, W, 2) at the grid points, stacked like the interaction matrix rows (2P,)."""
    return flow[rows, cols].reshape(-1)


def project(X_WC: np.ndarray, p_W: np.ndarray, intrinsics: Intrinsics) -> np.ndarray:
    """Pixel coordinates (u, v) of world points (N, 3) seen from camera pose X_WC."""
    X_CW = np.linalg.inv(X_WC)
    p_C = p_W @ X_CW[:3, :3].T + X_CW[:3, 3]
    return np.stack([intrinsics.fx * p_C[:, 0] / p_C[:, 2] + intrinsics.cx,
                     intrinsics.fy * p_C[:, 1] / p_C[:, 2] + intrinsics.cy], axis=1)
