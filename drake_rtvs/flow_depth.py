"""The depth proxy from the flow between the last two images (DFVS), and its normalisation.

For a translating camera the flow between consecutive images scales with the inverse depth, so
its magnitude |F(I_{t-1}, I_t)| (pixels) serves as an inverse-depth proxy. The method's eq. 3.7
squashes it with a sigmoid, Z_s = nu (1 / (1 + exp(-Z)) - 0.5), nu = 0.4, removing the heavy
outliers of the raw magnitudes; Z_s then stands in for 1/Z in the interaction matrix.
"""

from __future__ import annotations

import numpy as np

NU = 0.4


def flow_magnitude(flow: np.ndarray) -> np.ndarray:
    return np.linalg.norm(flow, axis=-1)


def normalise(flow_depth: np.ndarray, nu: float = NU) -> np.ndarray:
    """Eq. 3.7: nu * (sigmoid(Z) - 0.5), in [0, nu / 2) for Z >= 0."""
    return nu * (1.0 / (1.0 + np.exp(-np.asarray(flow_depth, float))) - 0.5)


def scale_aligned_mse(proxy: np.ndarray, truth: np.ndarray) -> float:
    """MSE of ``proxy`` against ``truth`` after the best positive scale (a proxy has no units)."""
    proxy = np.asarray(proxy, float).ravel()
    truth = np.asarray(truth, float).ravel()
    ok = np.isfinite(proxy) & np.isfinite(truth)
    proxy, truth = proxy[ok], truth[ok]
    scale = float(proxy @ truth / max(proxy @ proxy, 1e-12))
    return float(np.mean((scale * proxy - truth) ** 2))
