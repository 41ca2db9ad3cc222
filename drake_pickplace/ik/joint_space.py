"""Joint space of revolute arms: 2 pi equivalents within the limits, the nearest solution."""

from __future__ import annotations

import numpy as np


def nearest_equivalent(q: np.ndarray, reference: np.ndarray, lower: np.ndarray,
                       upper: np.ndarray) -> np.ndarray:
    """``q`` with each joint shifted by a multiple of 2 pi towards ``reference`` while staying
    within [lower, upper] (FK is unchanged: revolute joints are periodic). Broadcasts."""
    two_pi = 2 * np.pi
    shifted = q + two_pi * np.round((reference - q) / two_pi)
    # If the nearest equivalent leaves the limits, step one period back towards q.
    shifted = np.where(shifted > upper, shifted - two_pi, shifted)
    shifted = np.where(shifted < lower, shifted + two_pi, shifted)
    inside = (shifted >= lower) & (shifted <= upper)
    return np.where(inside, shifted, np.broadcast_to(q, shifted.shape))


def nearest_solution(solutions: np.ndarray, q: np.ndarray, lower: np.ndarray,
                     upper: np.ndarray) -> np.ndarray:
    """The row of ``solutions`` (K, n), shifted by 2 pi multiples within the limits, nearest to
    ``q`` in joint distance."""
    near = nearest_equivalent(np.atleast_2d(solutions), q, lower, upper)
    return near[np.argmin(np.linalg.norm(near - q, axis=1))]


def periodic_equivalents(q: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                         limit: int = 64) -> np.ndarray:
    """Every configuration equal to a row of ``q`` (K, n) up to 2 pi shifts of its joints that
    stays within [lower, upper] (same FK), at most ``limit`` per row (K', n)."""
    out = []
    two_pi = 2 * np.pi
    for row in np.atleast_2d(q):
        variants = [row]
        for j in range(len(row)):
            options = [row[j] + k * two_pi for k in (-2, -1, 1, 2)
                       if lower[j] - 1e-12 <= row[j] + k * two_pi <= upper[j] + 1e-12]
            if options:
                variants = [np.r_[v[:j], value, v[j + 1:]] for v in variants
                            for value in [v[j]] + options][:limit]
        out.extend(variants)
    return np.array(out)


def rank_candidates(candidates: np.ndarray, q: np.ndarray, lower: np.ndarray,
                    upper: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Candidates (K, n) moved to the 2 pi equivalent nearest ``q`` within the limits, sorted by
    joint distance to ``q``: (candidates (K, n), distances (K,))."""
    near = nearest_equivalent(np.atleast_2d(candidates), q, lower, upper)
    distance = np.linalg.norm(near - q, axis=1)
    order = np.argsort(distance, kind="stable")
    return near[order], distance[order]
