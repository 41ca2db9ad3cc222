"""A collision-free joint path by RRT-Connect (Kuffner and LaValle 2000) and shortcutting, on a
cell's collision model: the fallback of the collision-aware executors where the learned value
leads into an obstacle (it knows none), and a planning baseline.

Seeded and deterministic; edges are checked by the model's ``SceneGraphCollisionChecker``
(``CheckEdgeCollisionFree``, at its edge step).
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

#: The tree grows by at most this joint distance (rad, Euclidean) a step.
EXTEND_STEP = 0.3
#: Attempts to grow the trees before the query counts as failed.
MAX_ITERATIONS = 4000
#: Random shortcut attempts on a found path.
SHORTCUTS = 100
#: A found path is shortcut between points at most this far apart (rad).
SHORTCUT_SPACING = 0.1
#: Half of the samples are drawn within this margin (rad) of the box spanned by the start and
#: the goal (the rest anywhere inside the limits): local detours are found first.
LOCAL_MARGIN = 1.0


def rrt_connect(q_start: np.ndarray, q_goal: np.ndarray, lower: np.ndarray, upper: np.ndarray,
                edge_free: Callable[[np.ndarray, np.ndarray], bool], seed: int = 0,
                max_iterations: int = MAX_ITERATIONS, step: float = EXTEND_STEP
                ) -> np.ndarray | None:
    """A collision-free piecewise-linear path (K, n) from ``q_start`` to ``q_goal`` inside
    [lower, upper], ``edge_free(a, b)`` checking a straight edge, shortcut; None if none was
    found within ``max_iterations``."""
    q_start, q_goal = np.asarray(q_start, float), np.asarray(q_goal, float)
    if edge_free(q_start, q_goal):
        return np.array([q_start, q_goal])
    rng = np.random.default_rng(seed)
    trees = ([q_start], [q_goal])
    parents: tuple[list[int], list[int]] = ([-1], [-1])

    def extend(t: int, target: np.ndarray) -> int | None:
        nodes = np.asarray(trees[t])
        near = int(np.argmin(np.linalg.norm(nodes - target, axis=1)))
        delta = target - nodes[near]
        distance = float(np.linalg.norm(delta))
        new = target if distance <= step else nodes[near] + delta * (step / distance)
        if not edge_free(nodes[near], new):
            return None
        trees[t].append(new)
        parents[t].append(near)
        return len(trees[t]) - 1

    def branch(t: int, i: int) -> list[np.ndarray]:
        out = []
        while i >= 0:
            out.append(trees[t][i])
            i = parents[t][i]
        return out

    grow = 0
    local = (np.maximum(lower, np.minimum(q_start, q_goal) - LOCAL_MARGIN),
             np.minimum(upper, np.maximum(q_start, q_goal) + LOCAL_MARGIN))
    for iteration in range(max_iterations):
        sample = rng.uniform(*local) if iteration % 2 == 0 else rng.uniform(lower, upper)
        i = extend(grow, sample)
        if i is not None:
            other = 1 - grow
            reached = trees[grow][i]
            while (j := extend(other, reached)) is not None:
                if np.allclose(trees[other][j], reached):
                    a, b = branch(grow, i), branch(other, j)
                    path = (a[::-1] + b[1:]) if grow == 0 else (b[::-1] + a[1:])
                    return shortcut(np.array(path), edge_free, rng)
        grow = 1 - grow
    return None


def shortcut(path: np.ndarray, edge_free: Callable[[np.ndarray, np.ndarray], bool],
             rng: np.random.Generator, attempts: int = SHORTCUTS) -> np.ndarray:
    """``path`` shortened: from each kept point, straight on to the farthest later point the
    edge reaches freely (greedy), then random pairs of points joined where the edge is free."""
    from drake_base.paths import linear_path

    pieces = [linear_path(a, b, max(2, int(np.ceil(np.linalg.norm(b - a) / SHORTCUT_SPACING))
                                     + 1))[:-1] for a, b in zip(path[:-1], path[1:])]
    path = [*np.vstack(pieces), np.asarray(path[-1], float)]
    kept, i = [path[0]], 0
    while i < len(path) - 1:
        j = next(j for j in range(len(path) - 1, i, -1)
                 if j == i + 1 or edge_free(path[i], path[j]))
        kept.append(path[j])
        i = j
    path = kept
    for _ in range(attempts):
        if len(path) <= 2:
            break
        i, j = sorted(rng.choice(len(path), 2, replace=False))
        if j - i > 1 and edge_free(path[i], path[j]):
            path = path[:i + 1] + path[j:]
    return np.array(path)
