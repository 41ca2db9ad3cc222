"""The pick-and-place order as capacity-1 vehicle routing (thesis section 4.3.1, Fig. 4.3).

Nodes: 0 is the depot O (where the end effector starts and returns), 1..M the pickups and
M+1..2M the deliveries. Every ordered pair of nodes gets the edge cost w_ij = cost(x_i, x_j)
(asymmetric costs allowed); OR-Tools' routing solver enforces pickup-and-delivery pairs (same
vehicle, pickup before delivery) and a load dimension of capacity 1, so the arm carries one object
at a time. Costs are scaled to integers (a float transit callback silently yields objective 0)
and registered once as a transit matrix.
"""

from __future__ import annotations

import itertools
import time
from dataclasses import dataclass

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2

#: Integer resolution of the scaled costs: the largest edge maps to this many units.
COST_RESOLUTION = 10_000_000


@dataclass
class Sequence:
    order: list[int]  # object indices in visiting order
    cost: float  # total of the (float) edge costs along the tour
    solve_time_s: float
    objective: int  # the solver's integer objective (equals the recomputed scaled cost)


def node_points(depot: np.ndarray, picks: np.ndarray, places: np.ndarray) -> np.ndarray:
    """(2M+1, 3) positions: depot, pickups, deliveries."""
    return np.vstack([np.asarray(depot, float)[None], picks, places])


def tour_nodes(order: list[int], num_objects: int) -> list[int]:
    """Node sequence depot -> (pick, place) per object in ``order`` -> depot."""
    nodes = [0]
    for k in order:
        nodes += [1 + k, 1 + num_objects + k]
    return nodes + [0]


def tour_cost(cost: np.ndarray, order: list[int]) -> float:
    nodes = tour_nodes(order, (len(cost) - 1) // 2)
    return float(sum(cost[a, b] for a, b in zip(nodes[:-1], nodes[1:])))


def scale_costs(cost: np.ndarray) -> tuple[np.ndarray, float]:
    """Integer matrix and the scale (units per cost unit) used for it."""
    cost = np.asarray(cost, float)
    if not np.all(np.isfinite(cost)) or np.any(cost < 0):
        raise ValueError("edge costs must be finite and non-negative")
    top = float(cost.max())
    scale = COST_RESOLUTION / top if top > 0 else 1.0
    return np.rint(cost * scale).astype(np.int64), scale


def default_time_limit(num_objects: int) -> float:
    """Guided local search runs until its limit: give it time in proportion to the size."""
    return float(np.clip(0.004 * num_objects, 0.1, 0.2))


def solve_routing(cost: np.ndarray, time_limit: float | None = None) -> Sequence:
    """Capacity-1 pickup-and-delivery routing on the (2M+1)^2 ``cost`` matrix with OR-Tools."""
    num_nodes = len(cost)
    M = (num_nodes - 1) // 2
    if num_nodes != 2 * M + 1 or M < 1:
        raise ValueError(f"cost matrix must be (2M+1)x(2M+1) with M >= 1, got {cost.shape}")
    time_limit = default_time_limit(M) if time_limit is None else time_limit
    start = time.perf_counter()
    scaled, _ = scale_costs(cost)
    manager = pywrapcp.RoutingIndexManager(num_nodes, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    transit = routing.RegisterTransitMatrix(scaled.tolist())
    routing.SetArcCostEvaluatorOfAllVehicles(transit)
    demand = [0] + [1] * M + [-1] * M
    load = routing.RegisterUnaryTransitVector(demand)
    routing.AddDimensionWithVehicleCapacity(load, 0, [1], True, "load")
    routing.AddDimension(transit, 0, int(scaled.sum()) + 1, True, "travel")
    travel = routing.GetDimensionOrDie("travel")
    solver = routing.solver()
    for k in range(M):
        pick = manager.NodeToIndex(1 + k)
        place = manager.NodeToIndex(1 + M + k)
        routing.AddPickupAndDelivery(pick, place)
        solver.Add(routing.VehicleVar(pick) == routing.VehicleVar(place))
        solver.Add(travel.CumulVar(pick) <= travel.CumulVar(place))
    params = pywrapcp.DefaultRoutingSearchParameters()
    strategies = routing_enums_pb2.FirstSolutionStrategy
    metaheuristics = routing_enums_pb2.LocalSearchMetaheuristic
    params.first_solution_strategy = strategies.PARALLEL_CHEAPEST_INSERTION
    params.local_search_metaheuristic = metaheuristics.GUIDED_LOCAL_SEARCH
    params.time_limit.FromMilliseconds(max(1, int(round(1000 * time_limit))))
    solution = routing.SolveWithParameters(params)
    elapsed = time.perf_counter() - start
    if solution is None:
        raise RuntimeError("OR-Tools found no pick-and-place route")
    index = routing.Start(0)
    nodes = []
    while not routing.IsEnd(index):
        nodes.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    order = [node - 1 for node in nodes if 1 <= node <= M]
    objective = int(solution.ObjectiveValue())
    check_route(nodes + [0], M)
    recomputed = sum(int(scaled[a, b]) for a, b in zip(tour_nodes(order, M)[:-1],
                                                         tour_nodes(order, M)[1:]))
    if recomputed != objective:
        raise RuntimeError(f"OR-Tools objective {objective} differs from the recomputed tour cost "
                           f"{recomputed}")
    return Sequence(order, tour_cost(cost, order), elapsed, objective)


def check_route(nodes: list[int], M: int) -> None:
    """Raises unless ``nodes`` is depot, then pick k / place k pairs (capacity 1), then depot."""
    if nodes[0] != 0 or nodes[-1] != 0 or len(nodes) != 2 * M + 2:
        raise RuntimeError(f"route {nodes} does not visit each node once from and to the depot")
    inner = nodes[1:-1]
    for pick, place in zip(inner[0::2], inner[1::2]):
        if not (1 <= pick <= M and place == pick + M):
            raise RuntimeError(f"route {nodes} breaks capacity 1 (pick {pick}, then {place})")
    if sorted(inner[0::2]) != list(range(1, M + 1)):
        raise RuntimeError(f"route {nodes} is not a permutation of the objects")


def solve_exact(cost: np.ndarray) -> Sequence:
    """Optimal order by Held-Karp dynamic programming over objects (capacity 1 makes each object
    a pick -> place block), O(2^M M^2); for measuring the routing solver's gap (M <= ~12)."""
    start = time.perf_counter()
    M = (len(cost) - 1) // 2
    if M > 14:
        raise ValueError(f"the exact solver is for small problems, got {M} objects")
    pick = np.arange(1, M + 1)
    place = pick + M
    within = cost[pick, place]  # alpha edges: fixed whatever the order
    from_depot = cost[0, pick]
    to_depot = cost[place, 0]
    between = cost[place[:, None], pick[None, :]]  # beta: place of a -> pick of b
    full = (1 << M) - 1
    best = np.full((1 << M, M), np.inf)
    parent = np.full((1 << M, M), -1, dtype=int)
    for k in range(M):
        best[1 << k, k] = from_depot[k] + within[k]
    for mask in range(1, full + 1):
        for last in range(M):
            value = best[mask, last]
            if not np.isfinite(value):
                continue
            for nxt in range(M):
                if mask & (1 << nxt):
                    continue
                candidate = value + between[last, nxt] + within[nxt]
                new = mask | (1 << nxt)
                if candidate < best[new, nxt]:
                    best[new, nxt] = candidate
                    parent[new, nxt] = last
    totals = best[full] + to_depot
    last = int(np.argmin(totals))
    order, mask = [], full
    while last >= 0:
        order.append(last)
        prev = parent[mask, last]
        mask &= ~(1 << last)
        last = prev
    order = order[::-1]
    return Sequence(order, tour_cost(cost, order), time.perf_counter() - start, -1)


def solve_brute_force(cost: np.ndarray) -> Sequence:
    """Every permutation (tests only, M <= 7)."""
    M = (len(cost) - 1) // 2
    best = min(itertools.permutations(range(M)), key=lambda p: tour_cost(cost, list(p)))
    return Sequence(list(best), tour_cost(cost, list(best)), 0.0, -1)
