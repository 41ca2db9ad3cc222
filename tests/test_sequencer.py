import itertools
import json
import os
import subprocess
import sys
import time

import numpy as np
import pytest

from drake_pickplace.sequencing.routing import (
    EXACT_MAX_OBJECTS,
    TERMINATIONS,
    check_route,
    solve_exact,
    solve_routing,
    solve_sequence,
    tour_cost,
    tour_nodes,
)
from drake_pickplace.tasks import TABLETOP_BOX, load_layout, random_layout


def solve_brute_force(cost: np.ndarray) -> float:
    """The optimal tour cost over every order (M <= 7)."""
    M = (len(cost) - 1) // 2
    return min(tour_cost(cost, list(p)) for p in itertools.permutations(range(M)))


def _asymmetric_costs(M, rng):
    points = rng.uniform(-1, 1, (2 * M + 1, 3))
    base = np.linalg.norm(points[:, None] - points[None], axis=-1)
    return base * (1 + 0.5 * rng.random(base.shape))  # asymmetric


def test_exact_dp_matches_brute_force():
    rng = np.random.default_rng(0)
    for M in (1, 2, 3, 4, 5, 6, 7):
        for _ in range(3):
            C = _asymmetric_costs(M, rng)
            exact = solve_exact(C)
            assert exact.cost == pytest.approx(solve_brute_force(C))
            assert exact.cost == pytest.approx(tour_cost(C, exact.order))
            assert exact.termination == "exact" and sorted(exact.order) == list(range(M))


def test_exact_is_vectorised_and_deterministic():
    C = _asymmetric_costs(EXACT_MAX_OBJECTS, np.random.default_rng(3))
    first = solve_exact(C)
    assert first.solve_time_s < 1.0  # O(2^M M^2) in numpy: milliseconds (Table 4.3 reports it)
    assert solve_exact(C).order == first.order
    with pytest.raises(ValueError, match="at most"):
        solve_exact(_asymmetric_costs(17, np.random.default_rng(0)))
    with pytest.raises(ValueError, match="2M\\+1"):
        solve_exact(np.ones((4, 4)))


def test_sequence_is_exact_up_to_the_threshold_then_ortools():
    rng = np.random.default_rng(5)
    small = _asymmetric_costs(EXACT_MAX_OBJECTS, rng)
    assert solve_sequence(small).termination == "exact"
    large = solve_sequence(_asymmetric_costs(EXACT_MAX_OBJECTS + 1, rng))
    assert large.termination == "solution-limit" and large.termination in TERMINATIONS
    # the backstop ends a search that a million solutions would not (0.5 s: long enough for the
    # first solution on a loaded machine; 0.01 s was not, with four processes on two cores)
    backstop = solve_routing(_asymmetric_costs(40, rng), time_limit=0.5, solution_limit=10**6)
    assert backstop.termination == "time-limit"


@pytest.mark.parametrize("M", [1, 3, 5, 7])
def test_routing_order_is_valid_and_near_optimal(M):
    rng = np.random.default_rng(M)
    gaps = []
    for _ in range(4):
        C = _asymmetric_costs(M, rng)
        seq = solve_routing(C)
        assert sorted(seq.order) == list(range(M))
        check_route(tour_nodes(seq.order, M), M)  # capacity 1: every pick followed by its place
        assert seq.cost == pytest.approx(tour_cost(C, seq.order))
        gaps.append(seq.cost / solve_exact(C).cost - 1)
    assert max(gaps) < 0.01


def _busy_loops(count):
    code = "import time\nend = time.time() + 60\nwhile time.time() < end: pass\n"
    return [subprocess.Popen([sys.executable, "-c", code]) for _ in range(count)]


def test_fifty_objects_same_order_idle_and_busy():
    """The OR-Tools search ends at its solution limit, not at a clock: cores kept busy by other
    processes change its time, never its order."""
    C = _asymmetric_costs(50, np.random.default_rng(50))
    idle = solve_routing(C)
    loops = _busy_loops(min(os.cpu_count() or 1, 4))
    try:
        time.sleep(0.2)
        busy = solve_routing(C)
    finally:
        for loop in loops:
            loop.kill()
            loop.wait()
    assert idle.termination == busy.termination == "solution-limit"
    assert busy.order == idle.order and busy.objective == idle.objective


def test_objective_equals_recomputed_scaled_cost():
    from drake_pickplace.sequencing.routing import scale_costs

    C = _asymmetric_costs(6, np.random.default_rng(9))
    seq = solve_routing(C)
    scaled, _ = scale_costs(C)
    nodes = tour_nodes(seq.order, 6)
    assert seq.objective == sum(int(scaled[a, b]) for a, b in zip(nodes[:-1], nodes[1:]))
    assert seq.objective > 0


def test_asymmetry_changes_the_order():
    # Going 0 -> object A first is cheap one way only: a symmetric solver would not see it.
    C = np.ones((5, 5))
    np.fill_diagonal(C, 0)
    C[0, 2] = 0.1  # depot -> pick of object 1 is cheap
    C[0, 1] = 5.0
    assert solve_routing(C).order[0] == 1
    assert solve_exact(C).order[0] == 1


def test_check_route_rejects_capacity_violation():
    with pytest.raises(RuntimeError, match="capacity"):
        check_route([0, 1, 2, 3, 4, 0], 2)


def _write(tmp_path, text):
    path = tmp_path / "objects.yaml"
    path.write_text(text)
    return path


def test_layout_file_defaults(tmp_path, panda):
    layout = load_layout(_write(tmp_path, "objects:\n  - {pick: [0.5, 0.1, 0.3], place: [0.4, "
                                          "-0.2, 0.4]}\n"), panda)
    np.testing.assert_allclose(layout.start_q, panda.nominal_q)
    np.testing.assert_allclose(layout.depot, panda.fk(panda.nominal_q))


@pytest.mark.parametrize("text,message", [
    ("objects: []\n", "no objects"),
    ("objects:\n  - {pick: [0.5, 0.1], place: [0.4, 0.2, 0.4]}\n", "object 0 pick"),
    ("objects:\n  - {pick: [0.5, 0.1, 0.3], place: [0.4, 0.2, 0.4]}\n"
     "  - {pick: [0.5, .nan, 0.3], place: [0.4, 0.2, 0.4]}\n", "object 1 pick.*non-finite"),
    ("objects:\n  - {pick: [0.5, 0.1, 0.3], place: [2.5, 0.2, 0.4]}\n", "object 0 place"),
    ("objects:\n  - {pick: [0.5, 0.1, 0.3], plaice: [0.4, 0.2, 0.4]}\n", "plaice"),
    ("objects: [\n", "not valid YAML"),
])
def test_layout_bad_input(tmp_path, panda, text, message):
    from drake_base.config import ConfigError

    with pytest.raises(ConfigError, match=message):
        load_layout(_write(tmp_path, text), panda)


def test_sequence_cli_euclidean(tmp_path, panda, capsys):
    from drake_pickplace.cli import main

    layout = random_layout(panda, 5, TABLETOP_BOX, np.random.default_rng(2))
    objects = tmp_path / "layout.yaml"
    layout.save(objects)
    out = tmp_path / "seq.json"
    assert main(["sequence", "--robot", "panda", "--objects", str(objects), "--cost",
                 "euclidean", "--out", str(out)]) == 0
    result = json.loads(out.read_text())
    assert sorted(result["order"]) == list(range(5))
    assert {"cost", "solve_time_s", "cost_time_s", "termination"} <= set(result)
    assert result["termination"] == "exact"
    capsys.readouterr()
    with pytest.raises(SystemExit) as stop:
        main(["sequence", "--robot", "panda", "--objects", str(tmp_path / "missing.yaml"),
              "--cost", "euclidean", "--out", str(out)])
    assert stop.value.code == 2 and "missing.yaml" in capsys.readouterr().err
