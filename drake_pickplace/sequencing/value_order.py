"""The ``value`` sequencer: orders scored by rolling the learned cost-to-go V(q, x) along the chain.

An order visits pick_k, place_k for each object k in turn, then the depot. Its score starts at
the layout's start configuration and adds V(q, x_t) target by target, the configuration moving to
the predicted nearest solution q*(q, x_t) after each (a leg's cost depends on where the previous
one ended). A deterministic best-improvement local search over or-opt moves (one object moved
elsewhere) and 2-opt moves (a run of objects reversed), started from the DeLaN order, keeps the
best-scoring order. Candidates are rolled out in batches from the first target they change (the
prefix is shared with the current order).
"""

from __future__ import annotations

import numpy as np

#: The search stops after this many improving moves or rollout steps (network evaluations).
MAX_PASSES = 200
MAX_EVALUATIONS = 1_000_000


def chain_targets(picks: np.ndarray, places: np.ndarray, depot: np.ndarray,
                  orders: np.ndarray) -> np.ndarray:
    """Targets (B, 2M + 1, 3) of orders (B, M): pick, place per object, then the depot."""
    orders = np.atleast_2d(orders)
    B, M = orders.shape
    pairs = np.stack([picks[orders], places[orders]], axis=2).reshape(B, 2 * M, 3)
    return np.concatenate([pairs, np.broadcast_to(depot, (B, 1, 3))], axis=1)


def rollout(cost_to_go, q0: np.ndarray, targets: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative scores (B, T + 1) and configurations (B, T + 1, n) along targets (B, T, 3)
    from ``q0`` ((n,) or (B, n)); column t is the state before target t."""
    B, T, _ = targets.shape
    q = np.array(np.broadcast_to(q0, (B, np.shape(q0)[-1])), float)
    scores, states = [np.zeros(B)], [q]
    for t in range(T):
        value, q = cost_to_go.predict(q, targets[:, t])
        scores.append(scores[-1] + value)
        states.append(q)
    return np.stack(scores, axis=1), np.stack(states, axis=1)


def neighbours(order: list[int]) -> tuple[np.ndarray, np.ndarray]:
    """Every or-opt and 2-opt neighbour of ``order`` (K, M), and the first object position each
    changes (K,)."""
    M = len(order)
    base = list(order)
    out, first = [], []
    for i in range(M):
        rest = base[:i] + base[i + 1:]
        for j in range(M):
            if j != i:
                candidate = rest[:j] + [base[i]] + rest[j:]
                out.append(candidate)
                first.append(min(i, j))
    for i in range(M - 1):
        for j in range(i + 1, M):
            if j == i + 1 and M > 1:
                continue  # the swap of neighbours is already an or-opt move
            out.append(base[:i] + base[i:j + 1][::-1] + base[j + 1:])
            first.append(i)
    if not out:
        return np.empty((0, M), int), np.empty(0, int)
    return np.array(out, int), np.array(first, int)


def order_score(cost_to_go, layout, order) -> float:
    """The rolled-out V of one order from the layout's start configuration (rad)."""
    targets = chain_targets(layout.picks, layout.places, layout.depot, np.asarray(order)[None])
    return float(rollout(cost_to_go, layout.start_q, targets)[0][0, -1])


def improve_order(cost_to_go, layout, start_order: list[int], max_passes: int = MAX_PASSES,
                  max_evaluations: int = MAX_EVALUATIONS) -> dict:
    """Best-improvement local search from ``start_order``: the order, its score and the start's
    score (rad), the improving moves taken and the network evaluations spent."""
    order = [int(k) for k in start_order]
    picks, places, depot = layout.picks, layout.places, layout.depot
    targets = chain_targets(picks, places, depot, np.asarray(order)[None])
    scores, states = rollout(cost_to_go, layout.start_q, targets)
    start_score = best = float(scores[0, -1])
    evaluations, passes = targets.shape[1], 0
    while passes < max_passes and evaluations < max_evaluations:
        candidates, first = neighbours(order)
        if len(candidates) == 0:
            break
        totals = np.empty(len(candidates))
        for i in np.unique(first):
            rows = np.flatnonzero(first == i)
            t0 = 2 * int(i)
            tail = chain_targets(picks, places, depot, candidates[rows])[:, t0:]
            tail_scores, _ = rollout(cost_to_go, states[0, t0], tail)
            totals[rows] = scores[0, t0] + tail_scores[:, -1]
            evaluations += tail.shape[0] * tail.shape[1]
        k = int(np.argmin(totals))
        if totals[k] >= best - 1e-9:
            break
        order, best, passes = [int(v) for v in candidates[k]], float(totals[k]), passes + 1
        targets = chain_targets(picks, places, depot, np.asarray(order)[None])
        scores, states = rollout(cost_to_go, layout.start_q, targets)
    return {"order": order, "score": best, "start_score": start_score, "passes": passes,
            "evaluations": evaluations}


def value_sequence(robot, layout, cost_to_go=None) -> dict:
    """The ``value`` order of ``layout``: the search from the DeLaN order (shipped networks of
    ``robot`` unless ``cost_to_go`` is given)."""
    from drake_pickplace.learning.cost_to_go import get_cost_to_go
    from drake_pickplace.learning.value_functions import get_cost
    from drake_pickplace.sequencing.sequence import sequence_layout

    cost_to_go = get_cost_to_go(robot.name) if cost_to_go is None else cost_to_go
    start = sequence_layout(layout, get_cost(robot.name, "delan"))["order"]
    return improve_order(cost_to_go, layout, start)
