"""Polylines: the length of a path of points and evenly spaced straight paths.

Shared by both packages: the joint arc length of a pick-and-place leg and the distance a servoed
camera travelled are the same sum of segment lengths.
"""

from __future__ import annotations

import numpy as np


def path_length(points) -> float:
    """Sum of the Euclidean segment lengths of ``points`` (L, d); 0 for fewer than 2 points."""
    points = np.asarray(points, float)
    if len(points) < 2:
        return 0.0
    return float(np.sum(np.linalg.norm(np.diff(points, axis=0), axis=1)))


def linear_path(a, b, count: int) -> np.ndarray:
    """``count`` (>= 2) evenly spaced points from ``a`` to ``b``, both included: (count, d)."""
    if count < 2:
        raise ValueError(f"a linear path needs at least 2 points, got count={count}")
    s = np.linspace(0.0, 1.0, count)[:, None]
    return (1 - s) * np.asarray(a, float) + s * np.asarray(b, float)
