"""A lazy probabilistic roadmap of a cell's free joint space (Bohlin and Kavraki 2000, Lazy PRM):
many shortest-path queries in one fixed scene, each answered on one graph.

The roadmap's nodes are seeded, collision-free configurations drawn uniformly inside the joint
limits; each is joined to its nearest neighbours (Euclidean joint distance, the project's arc
length). Edges are checked only when a query's shortest graph path uses them (the model's
``SceneGraphCollisionChecker``, ``CheckEdgeCollisionFree``) and the verdict is kept for later
queries. A query joins its two configurations to their nearest nodes, finds the shortest graph
path (A* on the joint distance), checks its edges, drops the colliding ones and searches again
until the path found is free. The graph is a function of its seed and the scene alone, so the
route a query gets does not depend on the queries before it (the kept verdicts only save
checks: the answer is the shortest collision-free graph path either way).
"""

from __future__ import annotations

import heapq

import numpy as np

#: Collision-free nodes of the roadmap.
NODES = 1500
#: Each node (and each query's end) is joined to this many nearest nodes.
NEIGHBOURS = 12
#: Shortest-path searches of one query before it gives up (each drops the colliding edges of
#: the path it found).
MAX_SEARCHES = 200


class LazyRoadmap:
    """The lazy roadmap of ``model`` (a :class:`~drake_pickplace.cell_collisions.CellCollisionModel`
    in the object state the queries are asked in); see the module docstring."""

    def __init__(self, model, nodes: int = NODES, neighbours: int = NEIGHBOURS, seed: int = 0):
        if nodes < 2 or neighbours < 1:
            raise ValueError(f"nodes must be at least 2 and neighbours at least 1, got {nodes} "
                             f"and {neighbours}")
        self.model, self.neighbours = model, min(neighbours, nodes - 1)
        robot = model.robot
        rng = np.random.default_rng(seed)
        found: list[np.ndarray] = []
        tries = 0
        while len(found) < nodes:
            tries += nodes
            if tries > 100 * nodes:
                raise ValueError(f"the roadmap found only {len(found)} collision-free of "
                                 f"{tries} sampled configurations")
            for q in rng.uniform(robot.position_lower, robot.position_upper,
                                 (nodes, robot.num_positions)):
                if model.collision_free(q):
                    found.append(q)
                    if len(found) == nodes:
                        break
        self.nodes = np.array(found)
        squared = np.sum(self.nodes ** 2, axis=1)
        distance = np.sqrt(np.maximum(squared[:, None] + squared[None] - 2 * self.nodes
                                      @ self.nodes.T, 0.0))
        np.fill_diagonal(distance, np.inf)
        near = np.argpartition(distance, self.neighbours, axis=1)[:, :self.neighbours]
        self._adjacent: list[set[int]] = [set() for _ in range(nodes)]
        for i, row in enumerate(near):
            for j in row:
                self._adjacent[i].add(int(j))
                self._adjacent[int(j)].add(i)
        #: the edges checked so far: (i, j) with i < j -> collision-free
        self._checked: dict[tuple[int, int], bool] = {}

    def _nearest(self, q: np.ndarray) -> np.ndarray:
        d = np.linalg.norm(self.nodes - q, axis=1)
        return np.argsort(d)[:self.neighbours]

    def path(self, q_a: np.ndarray, q_b: np.ndarray) -> np.ndarray | None:
        """The shortest collision-free roadmap path (K, n) from ``q_a`` to ``q_b`` (both
        collision-free) through the graph, or the straight edge where it is free; None where
        the roadmap does not connect them."""
        model = self.model
        q_a, q_b = np.asarray(q_a, float), np.asarray(q_b, float)
        if model.edge_free(q_a, q_b):
            return np.array([q_a, q_b])
        N = len(self.nodes)
        start, goal = N, N + 1
        points = np.vstack([self.nodes, q_a, q_b])
        # the query's own edges, checked for this query only
        extra: dict[int, set[int]] = {start: set(map(int, self._nearest(q_a))),
                                      goal: set(map(int, self._nearest(q_b)))}
        local: dict[tuple[int, int], bool] = {}

        def neighbours(i: int):
            if i >= N:
                return extra[i]
            out = set(self._adjacent[i])
            out.update(e for e, ends in extra.items() if i in ends)
            return out

        def known(i: int, j: int) -> bool | None:
            key = (min(i, j), max(i, j))
            return local.get(key) if max(i, j) >= N else self._checked.get(key)

        def check(i: int, j: int) -> bool:
            verdict = known(i, j)
            if verdict is None:
                verdict = model.edge_free(points[i], points[j])
                key = (min(i, j), max(i, j))
                (local if max(i, j) >= N else self._checked)[key] = verdict
            return verdict

        for _ in range(MAX_SEARCHES):
            route = self._search(points, start, goal, neighbours, known)
            if route is None:
                return None
            bad = [(i, j) for i, j in zip(route[:-1], route[1:]) if not check(i, j)]
            if not bad:
                return points[route]
        return None

    @staticmethod
    def _search(points, start: int, goal: int, neighbours, known) -> list[int] | None:
        """A* from ``start`` to ``goal`` over the edges not known to collide."""
        target = points[goal]
        best = {start: 0.0}
        parent = {start: -1}
        heap = [(float(np.linalg.norm(points[start] - target)), start)]
        done: set[int] = set()
        while heap:
            _, i = heapq.heappop(heap)
            if i in done:
                continue
            if i == goal:
                route = [i]
                while parent[route[-1]] >= 0:
                    route.append(parent[route[-1]])
                return route[::-1]
            done.add(i)
            for j in neighbours(i):
                if j in done or known(i, j) is False:
                    continue
                g = best[i] + float(np.linalg.norm(points[j] - points[i]))
                if g < best.get(j, np.inf):
                    best[j], parent[j] = g, i
                    heapq.heappush(heap, (g + float(np.linalg.norm(points[j] - target)), j))
        return None
