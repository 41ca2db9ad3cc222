"""The pick-and-place order: capacity-1 vehicle routing (thesis section 4.3.1, Fig. 4.3).

Nodes: 0 is the depot O (where the end effector starts and returns), 1..M the pickups and
M+1..2M the deliveries; every ordered pair of nodes has the edge cost w_ij = cost(x_i, x_j)
(asymmetric costs allowed). Capacity 1 makes every object a pick -> place block, so the problem is
an asymmetric TSP over the depot and the M objects with the block costs (:func:`block_costs`)

    D[O, b] = w(O, pick_b) + w(pick_b, place_b),   D[a, O] = w(place_a, O),
    D[a, b] = w(place_a, pick_b) + w(pick_b, place_b),

whose tours are exactly the capacity-1 pickup-and-delivery routes, at the same cost.

* Up to :data:`EXACT_MAX_OBJECTS` objects :func:`solve_exact` solves it exactly (Held-Karp,
  vectorised with numpy).
* Above, :func:`solve_routing` runs OR-Tools' routing solver on the block ATSP: path-cheapest-arc
  first solution, then guided local search stopped after :data:`SOLUTION_LIMIT` solutions. The
  search is deterministic for a fixed input and OR-Tools version as long as no clock ends it; the
  time limit is only a backstop, and :attr:`Sequence.termination` says what ended the search.

Costs are scaled to integers for OR-Tools (a float transit callback silently yields objective 0):
the full matrix first, so the solver's objective equals the recomputed scaled tour cost.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
from ortools.constraint_solver import pywrapcp, routing_enums_pb2
from ortools.util import optional_boolean_pb2

#: Integer resolution of the scaled costs: the largest edge maps to this many units.
COST_RESOLUTION = 10_000_000
#: :func:`solve_sequence` is exact (Held-Karp) up to this many objects, OR-Tools above.
EXACT_MAX_OBJECTS = 12
#: :func:`solve_exact` refuses more objects than this (its table holds 2^M x M costs).
EXACT_LIMIT = 16
#: Guided local search stops after this many solutions (not after a time).
SOLUTION_LIMIT = 150
#: The local-search operators that apply to one vehicle visiting every node: the others move
#: pickup-delivery pairs, optional nodes or routes between vehicles, or are LNS sub-searches
#: that run under a per-neighbourhood time limit.
TSP_OPERATORS = ("relocate", "exchange", "two_opt", "or_opt", "lin_kernighan")
#: What ended a search.
TERMINATIONS = ("exact", "local-optimum", "solution-limit", "time-limit")


@dataclass
class Sequence:
    order: list[int]  # object indices in visiting order
    cost: float  # total of the (float) edge costs along the tour
    solve_time_s: float
    objective: int  # the tour's cost in scaled integer units (OR-Tools' objective)
    termination: str = "exact"  # one of TERMINATIONS
    solutions: int = 0  # solutions the OR-Tools search went through (0: exact solver)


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


def num_objects_of(cost: np.ndarray) -> int:
    """M of a (2M+1)x(2M+1) cost matrix; raises a clear error for any other shape."""
    cost = np.asarray(cost)
    M = (len(cost) - 1) // 2
    if cost.ndim != 2 or cost.shape[0] != cost.shape[1] or len(cost) != 2 * M + 1 or M < 1:
        raise ValueError(f"cost matrix must be (2M+1)x(2M+1) with M >= 1, got {cost.shape}")
    return M


def scale_costs(cost: np.ndarray) -> tuple[np.ndarray, float]:
    """Integer matrix and the scale (units per cost unit) used for it."""
    cost = np.asarray(cost, float)
    if not np.all(np.isfinite(cost)) or np.any(cost < 0):
        raise ValueError("edge costs must be finite and non-negative")
    top = float(cost.max())
    scale = COST_RESOLUTION / top if top > 0 else 1.0
    return np.rint(cost * scale).astype(np.int64), scale


def block_costs(cost: np.ndarray) -> np.ndarray:
    """(M+1)x(M+1) costs of the block ATSP (index 0 the depot, k+1 object k), zero diagonal."""
    M = num_objects_of(cost)
    pick = np.arange(1, M + 1)
    place = pick + M
    within = cost[pick, place]
    blocks = np.zeros((M + 1, M + 1), dtype=cost.dtype)
    blocks[0, 1:] = cost[0, pick] + within
    blocks[1:, 0] = cost[place, 0]
    blocks[1:, 1:] = cost[place[:, None], pick[None, :]] + within[None, :]
    np.fill_diagonal(blocks, 0)
    return blocks


def default_time_limit(num_objects: int) -> float:
    """The backstop on the OR-Tools search (s): far above what the solution limit needs."""
    return max(2.0, 0.1 * num_objects)


def _scaled_objective(scaled: np.ndarray, order: list[int]) -> int:
    nodes = tour_nodes(order, (len(scaled) - 1) // 2)
    return int(sum(int(scaled[a, b]) for a, b in zip(nodes[:-1], nodes[1:])))


def solve_routing(cost: np.ndarray, time_limit: float | None = None,
                  solution_limit: int = SOLUTION_LIMIT) -> Sequence:
    """Capacity-1 routing on the (2M+1)^2 ``cost`` matrix with OR-Tools (the block ATSP),
    guided local search until ``solution_limit`` solutions; ``time_limit`` (s) is a backstop."""
    M = num_objects_of(cost)
    time_limit = default_time_limit(M) if time_limit is None else float(time_limit)
    if not time_limit > 0:
        raise ValueError(f"time_limit must be positive, got {time_limit}")
    if solution_limit < 1:
        raise ValueError(f"solution_limit must be at least 1, got {solution_limit}")
    start = time.perf_counter()
    scaled, _ = scale_costs(cost)
    blocks = block_costs(scaled)
    manager = pywrapcp.RoutingIndexManager(M + 1, 1, 0)
    routing = pywrapcp.RoutingModel(manager)
    routing.SetArcCostEvaluatorOfAllVehicles(routing.RegisterTransitMatrix(blocks.tolist()))
    solutions = [0]
    routing.AddAtSolutionCallback(lambda: solutions.__setitem__(0, solutions[0] + 1))
    params = pywrapcp.DefaultRoutingSearchParameters()
    params.first_solution_strategy = routing_enums_pb2.FirstSolutionStrategy.PATH_CHEAPEST_ARC
    params.local_search_metaheuristic = (
        routing_enums_pb2.LocalSearchMetaheuristic.GUIDED_LOCAL_SEARCH)
    params.solution_limit = solution_limit
    params.time_limit.FromMilliseconds(max(1, int(round(1000 * time_limit))))
    operators = params.local_search_operators
    for operator in operators.DESCRIPTOR.fields:
        on = operator.name.removeprefix("use_") in TSP_OPERATORS
        setattr(operators, operator.name, optional_boolean_pb2.BOOL_TRUE if on
                else optional_boolean_pb2.BOOL_FALSE)
    solution = routing.SolveWithParameters(params)
    elapsed = time.perf_counter() - start
    if solution is None:
        raise RuntimeError(f"OR-Tools found no pick-and-place route within {time_limit} s")
    index, nodes = routing.Start(0), []
    while not routing.IsEnd(index):
        nodes.append(manager.IndexToNode(index))
        index = solution.Value(routing.NextVar(index))
    order = [node - 1 for node in nodes[1:]]
    check_route(tour_nodes(order, M), M)
    objective = int(solution.ObjectiveValue())
    recomputed = _scaled_objective(scaled, order)
    if recomputed != objective:
        raise RuntimeError(f"OR-Tools objective {objective} differs from the recomputed tour cost "
                           f"{recomputed}")
    status = routing.status()
    search_status = routing_enums_pb2.RoutingSearchStatus
    if solutions[0] >= solution_limit:
        termination = "solution-limit"
    elif status == search_status.ROUTING_OPTIMAL:
        termination = "exact"
    elif (status in (search_status.ROUTING_PARTIAL_SUCCESS_LOCAL_OPTIMUM_NOT_REACHED,
                     search_status.ROUTING_FAIL_TIMEOUT)
          or routing.solver().WallTime() >= 1000 * time_limit):
        termination = "time-limit"
    else:
        termination = "local-optimum"
    return Sequence(order, tour_cost(cost, order), elapsed, objective, termination, solutions[0])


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


def held_karp(blocks: np.ndarray) -> list[int]:
    """Optimal tour of the block ATSP ``blocks`` ((M+1)^2, index 0 the depot) as object order.

    best[S, j] = cheapest path from the depot through the object set S ending at j; each layer
    |S| = s is one vectorised min over the predecessor, O(2^M M^2) work in M numpy steps. Ties go
    to the lowest index (deterministic)."""
    D = np.asarray(blocks, float)
    M = len(D) - 1
    full = (1 << M) - 1
    bits = 1 << np.arange(M)
    masks = np.arange(full + 1)
    size = ((masks[:, None] & bits[None, :]) != 0).sum(axis=1)
    best = np.full((full + 1, M), np.inf)
    parent = np.full((full + 1, M), -1, dtype=np.int64)
    best[bits, np.arange(M)] = D[0, 1:]
    step = D[1:, 1:].T  # step[j, i] = D(i -> j)
    for s in range(2, M + 1):
        layer = masks[size == s]
        member = (layer[:, None] & bits[None, :]) != 0  # (C, j)
        # candidates[c, j, i]: reach j last in layer[c] from i last in layer[c] without j
        candidates = best[layer[:, None] ^ bits[None, :]] + step[None]
        arg = np.argmin(candidates, axis=2)
        value = np.take_along_axis(candidates, arg[..., None], axis=2)[..., 0]
        best[layer] = np.where(member, value, np.inf)
        parent[layer] = np.where(member, arg, -1)
    last = int(np.argmin(best[full] + D[1:, 0]))
    order, mask = [], full
    while last >= 0:
        order.append(last)
        last, mask = int(parent[mask, last]), mask & ~(1 << last)
    return order[::-1]


def solve_exact(cost: np.ndarray) -> Sequence:
    """Optimal order by Held-Karp over the objects (capacity 1 makes each a pick -> place
    block), for up to :data:`EXACT_LIMIT` objects."""
    start = time.perf_counter()
    M = num_objects_of(cost)
    if M > EXACT_LIMIT:
        raise ValueError(f"the exact solver is for at most {EXACT_LIMIT} objects, got {M}")
    cost = np.asarray(cost, float)
    scaled, _ = scale_costs(cost)
    order = held_karp(block_costs(cost))
    return Sequence(order, tour_cost(cost, order), time.perf_counter() - start,
                    _scaled_objective(scaled, order), "exact", 0)


def solve_sequence(cost: np.ndarray, time_limit: float | None = None,
                   exact_max_objects: int = EXACT_MAX_OBJECTS) -> Sequence:
    """The order the pipeline uses: exact up to ``exact_max_objects`` objects, OR-Tools above
    (``time_limit`` its backstop, s). Deterministic: nothing depends on the clock."""
    if num_objects_of(cost) <= min(exact_max_objects, EXACT_LIMIT):
        return solve_exact(cost)
    return solve_routing(cost, time_limit)
