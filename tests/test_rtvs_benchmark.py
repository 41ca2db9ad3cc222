"""The RTVS benchmark end to end on a tiny budget, and its resume from finished runs."""

import pytest


@pytest.mark.slow
def test_benchmark_writes_every_table(tmp_path):
    """A free-camera and an eye-in-hand scene, a 3-step budget: the tables, the figures and the
    eye-in-hand events table are written, the finished-run parts removed."""
    from drake_rtvs.reports.benchmark import PARTS, run_benchmark

    result = run_benchmark(["gallery_easy", "desk_ur5e_close"], ["dfvs"], tmp_path, noise=0.0,
                           max_steps=3, workers=1)
    assert [r["steps"] for r in result["runs"]] == [3, 3]
    for name in ("table_3_1", "table_3_2", "table_3_3", "table_3_4", "runs", "rows",
                 "time_breakdown", "arm_events"):
        assert (tmp_path / f"{name}.csv").exists() and (tmp_path / f"{name}.md").exists()
    for name in ("fig_3_3_error_vs_time", "fig_3_5_error_images", "fig_3_6_trajectories"):
        assert (tmp_path / f"{name}.png").exists()
    assert "desk_ur5e_close" in (tmp_path / "arm_events.md").read_text()
    assert not (tmp_path / PARTS).exists()
    import cv2  # the first row's run on each scene, as a video (4 poses, 4 frames)

    for scene in ("gallery_easy", "desk_ur5e_close"):
        capture = cv2.VideoCapture(str(tmp_path / "videos" / f"{scene}_dfvs.mp4"))
        assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 4


@pytest.mark.slow
def test_noisy_rows_of_table_3_4_per_controller(tmp_path):
    """Any row can also run with actuation noise: Table 3.4 has one line per (row, sigma); a
    noisy row without its noise-free row is refused before any run."""
    import csv

    from drake_rtvs.reports.benchmark import run_benchmark

    with pytest.raises(ValueError, match="dfvs-two-view.*not among the controllers"):
        run_benchmark(["gallery_easy"], ["dfvs"], tmp_path / "bad", noise=[0.05],
                      noise_controllers=["dfvs-two-view"], max_steps=3, workers=1)
    assert not (tmp_path / "bad").exists()
    result = run_benchmark(["gallery_easy"], ["dfvs-two-view"], tmp_path, noise=[0.05],
                           noise_controllers=["dfvs-two-view"], max_steps=3, workers=1)
    assert sorted(r["noise"] for r in result["runs"]) == [0.0, 0.05]
    with open(tmp_path / "table_3_4.csv") as f:
        rows = list(csv.DictReader(f))
    assert [(r["controller"], float(r["noise_sigma"])) for r in rows] == [
        ("dfvs-two-view", 0.0), ("dfvs-two-view", 0.05)]
    with open(tmp_path / "rows.csv") as f:
        rows = list(csv.DictReader(f))
    # Three steps from 0.4 m away: neither run converged nor ended within 2 cm.
    assert [(r["controller"], float(r["noise"]), r["converged"], r["within_2cm_1deg"])
            for r in rows] == [("dfvs-two-view", 0.0, "0/1", "0/1"),
                               ("dfvs-two-view", 0.05, "0/1", "0/1")]


@pytest.mark.slow
def test_benchmark_resumes_from_finished_runs(tmp_path):
    from drake_rtvs.reports.benchmark import _resumable_runs

    calls = []

    def job(scene, variant, noise, max_steps, seed):
        calls.append(scene)
        if scene == "b" and calls.count("b") == 1:
            raise RuntimeError("the run crashed")
        return {"scene": scene, "controller": variant}

    jobs = [(job, (s, "rtvs", 0.0, 5, 0)) for s in ("a", "b", "c")]
    settings = {"max_steps": 5, "seed": 0}
    with pytest.raises(RuntimeError, match="crashed"):
        _resumable_runs(jobs, 1, tmp_path / "parts", settings)
    runs = _resumable_runs(jobs, 1, tmp_path / "parts", settings)
    assert [r["scene"] for r in runs] == ["a", "b", "c"]
    assert calls == ["a", "b", "b", "c"]  # a ran once: kept from the interrupted run
    with pytest.raises(ValueError, match="other settings"):
        _resumable_runs(jobs, 1, tmp_path / "parts", {"max_steps": 6, "seed": 0})


def test_coarse_pose_survives_a_degenerate_sample(monkeypatch):
    """OpenCV's five-point solver can assert on a degenerate sample: no pose, not a crash."""
    import cv2
    import numpy as np

    from drake_rtvs.perception import coarse
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.scenes.scene_builder import intrinsics

    def fails(*args, **kwargs):
        raise cv2.error("solvePoly: the polynomial vanishes")

    monkeypatch.setattr(coarse.cv2, "findEssentialMat", fails)
    points = np.random.default_rng(0).uniform(0, 300, (40, 2))
    assert coarse.relative_pose(points, points + 3.0, intrinsics(load_scene("gallery_easy"))) \
        is None


def test_phase_times_split_a_run_by_its_flow_loss():
    """A coarse-phase step has no flow loss (NaN); each phase's time is all of its steps'."""
    import numpy as np

    from drake_rtvs.reports.benchmark import phase_times

    t_flow, t_control = np.array([0.05, 0.06, 0.008, 0.009]), np.array([0.001, 0.002, 0.001,
                                                                          0.002])
    times = phase_times(t_flow, t_control, np.array([np.nan, np.nan, 3.0, 2.0]))
    assert times["coarse_steps"] == 2 and times["dense_steps"] == 2
    assert times["coarse_s"] == pytest.approx(0.113)
    assert times["dense_flow_s"] == pytest.approx(0.017)
    assert times["dense_control_s"] == pytest.approx(0.003)
    assert times["total_s"] == pytest.approx(0.133)
