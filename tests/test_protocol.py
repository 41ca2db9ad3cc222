"""The random-start protocol: its starts meet their ranges and the overlap rule, runs resume,
and the report carries Wilson intervals."""

import numpy as np
import pytest

from drake_base.statistics import wilson_interval
from drake_rtvs.reports.protocol import (
    bin_edges,
    bin_index,
    random_start,
    run_protocol,
    sample_starts,
    view_overlap,
)
from drake_rtvs.se3 import pose_error


def test_wilson_interval_matches_its_formula():
    low, high = wilson_interval(95, 100)
    assert low == pytest.approx(0.8883, abs=1e-4) and high == pytest.approx(0.9785, abs=1e-4)
    assert wilson_interval(0, 10)[0] == 0.0 and wilson_interval(10, 10)[1] == 1.0
    assert np.isnan(wilson_interval(0, 0)[0])
    with pytest.raises(ValueError):
        wilson_interval(3, 2)


def test_random_starts_have_the_drawn_distance_and_angle():
    rng = np.random.default_rng(0)
    goal = np.eye(4)
    goal[:3, 3] = [1.0, 2.0, 1.5]
    for _ in range(50):
        X = random_start(goal, rng, (0.3, 2.0), (5.0, 30.0))
        t, r = pose_error(X, goal)
        assert 0.3 - 1e-9 <= t <= 2.0 + 1e-9 and 5 - 1e-6 <= r <= 30 + 1e-6
        np.testing.assert_allclose(X[:3, :3] @ X[:3, :3].T, np.eye(3), atol=1e-12)


def test_view_overlap_is_one_at_the_goal_and_zero_facing_away():
    from drake_rtvs import load_scene, render_at
    from drake_rtvs.scenes.scene_builder import intrinsics

    scene = load_scene("gallery_easy")
    depth = render_at(scene, scene.X_WC_goal)[1]
    k = intrinsics(scene)
    goal = scene.X_WC_goal
    assert view_overlap(depth, k, goal, goal) == pytest.approx(1.0)
    away = goal.copy()
    away[:3, :3] = goal[:3, :3] @ np.diag([-1.0, 1.0, -1.0])  # turned 180 deg about y
    assert view_overlap(depth, k, goal, away) == 0.0
    turned = goal.copy()
    c, s = np.cos(np.deg2rad(30)), np.sin(np.deg2rad(30))
    turned[:3, :3] = goal[:3, :3] @ np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    assert 0.2 < view_overlap(depth, k, goal, turned) < 0.9


def test_starts_are_seeded_valid_and_per_scene():
    from drake_rtvs import load_scene

    scene = load_scene("lounge")
    starts = sample_starts(scene, 6, seed=3, min_overlap=0.4)
    again = sample_starts(scene, 6, seed=3, min_overlap=0.4)
    other = sample_starts(scene, 6, seed=4, min_overlap=0.4)
    fewer = sample_starts(scene, 3, seed=3, min_overlap=0.4)  # a count's first starts are fixed
    for a, b in zip(starts, again):
        np.testing.assert_array_equal(a.X_WC, b.X_WC)
    for a, b in zip(starts, fewer):
        np.testing.assert_array_equal(a.X_WC, b.X_WC)
    assert not np.allclose(starts[0].X_WC, other[0].X_WC)
    for s in starts:
        assert s.overlap >= 0.4 and 0.3 <= s.distance_m <= 2.0 and 5 <= s.angle_deg <= 30
        assert np.all(s.X_WC[:3, 3] > [-0.9, -2.925, 0.05])  # inside the room
    with pytest.raises(ValueError, match="widen the ranges"):
        sample_starts(scene, 1, seed=0, angle_deg=(170, 180), min_overlap=0.9, max_tries=50)
    assert starts[0].q is None  # (a free camera; eye-in-hand starts carry the arm's q)


def test_bins_cover_the_range():
    edges = bin_edges(0.3, 2.0)
    assert len(edges) == 5
    assert bin_index(0.3, edges) == 0 and bin_index(2.0, edges) == 3
    assert bin_index(1.0, edges) == 1


def test_a_scene_sets_its_own_ranges(tmp_path):
    from drake_base.config import ConfigError
    from drake_rtvs import load_scene
    from drake_rtvs.reports.protocol import scene_ranges
    from drake_rtvs.scenes.scene import SCENES_DIR

    text = (SCENES_DIR / "gallery_easy.yaml").read_text().replace(
        "textures/", f"{SCENES_DIR}/textures/")
    path = tmp_path / "near.yaml"
    path.write_text(text + "protocol: {distance_m: [0.1, 0.4]}\n")
    scene = load_scene(str(path))
    assert scene_ranges(scene) == ((0.1, 0.4), (5.0, 30.0))
    assert all(s.distance_m <= 0.4 for s in sample_starts(scene, 3, seed=0))
    path.write_text(text + "protocol: {angle_deg: [30, 5]}\n")
    with pytest.raises(ConfigError, match="protocol.angle_deg"):
        load_scene(str(path))


def test_the_protocol_writes_its_report_and_resumes(tmp_path):
    from drake_rtvs.reports.protocol import PARTS

    with pytest.raises(ValueError, match="unknown perturbation"):
        run_protocol(["gallery_easy"], ["dfvs"], tmp_path / "bad", starts=1,
                     perturbation={"perturb": ("fog",)})
    assert not (tmp_path / "bad").exists()
    out = tmp_path / "protocol"
    result = run_protocol(["gallery_easy"], ["dfvs"], out, starts=2, max_steps=3, workers=1)
    assert len(result["runs"]) == 2 and all(r["steps"] == 3 for r in result["runs"])
    for name in ("starts", "runs", "summary", "bins", "scenes", "convergence"):
        assert (out / f"{name}.csv").exists() and (out / f"{name}.md").exists()
    assert (out / "convergence.png").exists() and not (out / PARTS).exists()
    summary = (out / "summary.csv").read_text().splitlines()
    assert summary[1].startswith("dfvs,2,0,0.0,0.0,65.7")  # 3 steps converge nowhere: 0 [0, 66%]
    # an interrupted run (one part kept) resumes; other settings are refused
    import pickle

    parts = out / PARTS
    parts.mkdir()
    from drake_base.chunked_output import claim_parts

    claim_parts(parts, {"seed": 0, "max_steps": 3, "distance_m": None,
                        "angle_deg": None, "min_overlap": 0.4, "perturbation": {}})
    kept = dict(result["runs"][0], steps=99)
    (parts / "gallery_easy__0000__dfvs.pkl").write_bytes(pickle.dumps(kept))
    resumed = run_protocol(["gallery_easy"], ["dfvs"], out, starts=2, max_steps=3, workers=1)
    assert [r["steps"] for r in resumed["runs"]] == [99, 3]
    # ... also with more starts than it was begun with (the first starts do not change)
    claim_parts(parts, {"seed": 0, "max_steps": 3, "distance_m": None,
                        "angle_deg": None, "min_overlap": 0.4, "perturbation": {}})
    (parts / "gallery_easy__0000__dfvs.pkl").write_bytes(pickle.dumps(kept))
    more = run_protocol(["gallery_easy"], ["dfvs"], out, starts=3, max_steps=3, workers=1)
    assert [r["steps"] for r in more["runs"]] == [99, 3, 3]
    parts.mkdir()
    claim_parts(parts, {"seed": 1})
    with pytest.raises(ValueError, match="other settings"):
        run_protocol(["gallery_easy"], ["dfvs"], out, starts=2, max_steps=3, workers=1)


def test_the_report_draws_rates_of_100_and_0_percent(tmp_path):
    """Where every run of a bin converged (or none did), the interval's end may sit a rounding
    error inside the rate: the figure is still drawn."""
    from drake_rtvs import load_scene
    from drake_rtvs.reports.protocol import Start, write_report

    scene = load_scene("gallery_easy")
    starts = [Start("gallery_easy", k, np.eye(4), 0.3 + 0.4 * k, 5.0 + 6 * k, 0.9)
              for k in range(4)]
    runs = [{"scene": "gallery_easy", "start": k, "controller": "rtvs", "status": "converged",
             "reason": "converged", "steps": 300, "converged": k < 3, "initial_t": 1.0,
             "initial_r": 10.0, "final_t": 0.001, "final_r": 0.01,
             "step_ms": np.full(300, 12.0, np.float32)} for k in range(4)]
    write_report(starts, runs, ["rtvs"], tmp_path, [scene])
    assert (tmp_path / "convergence.png").exists()
    assert "rtvs,4,3,75.0" in (tmp_path / "summary.csv").read_text()


def test_the_eye_in_hand_protocol_runs_arm_starts(tmp_path):
    """Eye-in-hand scenes: the starts are arm configurations, the report adds the per-robot
    table with the arm's events, the tolerance is 1 cm / 0.5 deg; kinds do not mix."""
    with pytest.raises(ValueError, match="one kind"):
        run_protocol(["gallery_easy", "desk_ur5e_close"], ["dfvs"], tmp_path / "mixed",
                     starts=1, max_steps=3)
    out = tmp_path / "arm"
    result = run_protocol(["desk_panda_close", "desk_ur5e_close"], ["dfvs"], out, starts=1,
                          max_steps=3, workers=1)
    assert len(result["runs"]) == 2 and all(s.q is not None for s in result["starts"])
    robots = (out / "robots.csv").read_text().splitlines()
    assert [line.split(",")[1] for line in robots[1:]] == ["panda", "ur5e"]
    assert "1 cm / 0.5 deg" in (out / "summary.md").read_text()
    assert all("refused_steps" in r["arm_events"] for r in result["runs"])


def test_the_runs_go_start_by_start_over_the_scenes(tmp_path, monkeypatch):
    """An interrupted call's finished runs cover every scene alike: each scene's first start
    runs before any scene's second."""
    import drake_base.parallel

    order = []

    class Stop(Exception):
        pass

    def record(jobs, *args, **kwargs):
        order.extend(path.name for path in jobs)
        raise Stop

    monkeypatch.setattr(drake_base.parallel, "run_resumable", record)
    with pytest.raises(Stop):
        run_protocol(["gallery_easy", "photo_wall"], ["dfvs", "rtvs"], tmp_path, starts=2,
                     max_steps=3, workers=1)
    assert [name.split("__")[1] for name in order] == ["0000"] * 4 + ["0001"] * 4
    assert {name.split("__")[0] for name in order[:4]} == {"gallery_easy", "photo_wall"}
