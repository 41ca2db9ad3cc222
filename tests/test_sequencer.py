import json
import subprocess
import sys

import numpy as np
import pytest

from drake_pickplace.ground_truth.task_space import TABLETOP_BOX
from drake_pickplace.sequencing.layout import load_layout, random_layout
from drake_pickplace.sequencing.routing import (
    check_route,
    solve_brute_force,
    solve_exact,
    solve_routing,
    tour_cost,
    tour_nodes,
)


def _asymmetric_costs(M, rng):
    points = rng.uniform(-1, 1, (2 * M + 1, 3))
    base = np.linalg.norm(points[:, None] - points[None], axis=-1)
    return base * (1 + 0.5 * rng.random(base.shape))  # asymmetric


def test_exact_dp_matches_brute_force():
    rng = np.random.default_rng(0)
    for M in (1, 2, 3, 5):
        C = _asymmetric_costs(M, rng)
        assert solve_exact(C).cost == pytest.approx(solve_brute_force(C).cost)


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


def test_sequence_cli_euclidean(tmp_path, panda):
    layout = random_layout(panda, 5, TABLETOP_BOX, np.random.default_rng(2))
    objects = tmp_path / "layout.yaml"
    layout.save(objects)
    out = tmp_path / "seq.json"
    subprocess.run([sys.executable, "-m", "drake_pickplace", "sequence", "--robot", "panda",
                    "--objects", str(objects), "--cost", "euclidean", "--out", str(out)],
                   check=True, capture_output=True)
    result = json.loads(out.read_text())
    assert sorted(result["order"]) == list(range(5))
    assert {"cost", "solve_time_s", "cost_time_s"} <= set(result)
    bad = subprocess.run([sys.executable, "-m", "drake_pickplace", "sequence", "--robot", "panda",
                          "--objects", str(tmp_path / "missing.yaml"), "--cost", "euclidean",
                          "--out", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "missing.yaml" in bad.stderr
