import subprocess
import sys

import numpy as np
import pytest
import torch

from drake_base.config import ConfigError
from drake_rtvs.control.laws import LawOptions
from drake_rtvs.control.registry import CONTROLLER_NAMES, make_law
from drake_rtvs.perception.flow import make_flow
from drake_rtvs.perception.photometric import DIVERGE_REASONS
from drake_rtvs.scenes.scene import SCENES_DIR, load_scene, shipped_scenes
from drake_rtvs.scenes.scene_builder import intrinsics
from drake_rtvs.se3 import apply_twist, pose_error
from drake_rtvs.servo import ServoOptions, render_at, run_servo

torch.set_num_threads(1)


def _scene_text(**replace) -> str:
    text = (SCENES_DIR / "gallery_easy.yaml").read_text()
    text = text.replace("textures/", f"{SCENES_DIR / 'textures'}/")
    for old, new in replace.items():
        text = text.replace(old, new)
    return text


@pytest.fixture(scope="module")
def near_scene(tmp_path_factory):
    """gallery_easy with the start 8 cm and 3 degrees from the goal: a known displacement."""
    path = tmp_path_factory.mktemp("scene") / "near.yaml"
    start = "initial_pose: {xyz: [0.6, 0.25, 1.3], rpy_deg: [-98, 0, -86]}"
    near = "initial_pose: {xyz: [0.85, 0.06, 1.37], rpy_deg: [-98, 0, -88]}"
    path.write_text(_scene_text(**{start: near}))
    return load_scene(str(path))


def test_shipped_scenes():
    names = shipped_scenes()
    assert len(names) >= 8
    errors = [pose_error(s.X_WC_initial, s.X_WC_goal) for s in map(load_scene, names)]
    assert max(t for t, _ in errors) > 1.5 and max(r for _, r in errors) > 20


@pytest.mark.parametrize("replace,message", [
    ({"textures/astronaut.png": "textures/missing.png"}, r"objects\[2\].texture.*missing.png"),
    ({"camera: {": "camera: {lens: 3, "}, "lens"),
    ({"goal_pose: {xyz: [0.9, 0, 1.4]": "goal_pose: {xyz: [0.9, 0]"}, "goal_pose.xyz"),
    ({"objects:": "objects: [\n"}, "not valid YAML"),
])
def test_scene_file_errors(tmp_path, replace, message):
    text = (SCENES_DIR / "gallery_easy.yaml").read_text()
    for old, new in replace.items():
        text = text.replace(old, new)
    bad = tmp_path / "bad.yaml"
    bad.write_text(text.replace("textures/", f"{SCENES_DIR / 'textures'}/").replace(
        f"{SCENES_DIR / 'textures'}/missing", "textures/missing"))
    with pytest.raises(ConfigError, match=message):
        load_scene(str(bad))
    with pytest.raises(ConfigError, match="unknown scene 'nowhere'"):
        load_scene("nowhere")


def _flow_error(scene, X_WC, goal):
    image, _ = render_at(scene, X_WC)
    return float(np.mean(np.linalg.norm(make_flow("dis")(image, goal), axis=-1))), image


@pytest.mark.parametrize("controller", sorted(CONTROLLER_NAMES))
def test_every_controller_reduces_flow_error(near_scene, controller):
    goal, goal_depth = render_at(near_scene, near_scene.X_WC_goal)
    options = ServoOptions(controller=controller)
    step_scale = np.r_[np.full(3, options.max_speed), np.full(3, options.max_rate)] * options.dt
    kwargs = {"goal_depth": float(np.median(goal_depth))} if controller == "photovs" else {}
    law = make_law(controller, intrinsics(near_scene), goal, step_scale, LawOptions(), **kwargs)
    X = near_scene.X_WC_initial
    before, image = _flow_error(near_scene, X, goal)
    # (the coarse front end holds the camera still while the worker matches the entry image:
    # twice the estimate latency; then 6 steps that move)
    for _ in range(2 * LawOptions().coarse_latency + 6):
        v, info = law(image)
        assert np.all(np.abs(v) <= 1.0) and info["t_control"] >= 0
        X = apply_twist(X, v * step_scale, 1.0)
        after, image = _flow_error(near_scene, X, goal)
    assert after < before, f"{controller}: mean flow error {before:.2f} -> {after:.2f} px"


def _servo_gallery(seed: int):
    return run_servo(load_scene("gallery_easy"), ServoOptions(seed=seed, max_steps=1000))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rtvs_converges_on_easy_scene(seed):
    """The default loop on three seeds, with a budget over twice the slowest measured (329, 392
    and 339 steps for seeds 0, 1, 2 in results/rtvs), within 2 cm / 1 degree; the same run
    twice is the same, bit for bit."""
    run = _servo_gallery(seed)
    assert run.status == "converged"
    assert run.photometric_error[-1] < 500 < run.photometric_error[0]
    assert run.final_translation_error < 0.02 and run.final_rotation_error_deg < 1.0
    assert run.X_WC.shape == (run.steps + 1, 4, 4) and run.velocity.shape == (run.steps, 6)
    assert np.all(np.abs(run.velocity[:, :3]) <= 0.5 + 1e-9)
    if seed == 0:
        again = _servo_gallery(seed)
        for name in ("X_WC", "photometric_error", "velocity"):
            np.testing.assert_array_equal(getattr(again, name), getattr(run, name))


@pytest.mark.slow
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_rtvs_converges_under_actuation_noise(seed):
    """The default loop (whitened DCEM, multi-view depth, a 0.02 s period) with sigma = 0.05
    m/s and rad/s of actuation noise per axis, three seeds, a budget over twice the slowest
    measured (121, 198 and 108 steps for seeds 0, 1, 2), within 2 cm / 1 degree."""
    run = run_servo(load_scene("gallery_easy"), ServoOptions(noise=0.05, seed=seed,
                                                             max_steps=400))
    assert run.status == "converged"
    assert run.final_translation_error < 0.02 and run.final_rotation_error_deg < 1.0
    assert np.all(np.abs(run.velocity[:, :3]) <= 0.5 + 1e-9)


@pytest.mark.slow
def test_servo_cli_with_replay_and_video(tmp_path):
    """DFVS through the CLI on gallery_easy (265 steps measured at seed 0: a budget of 600)."""
    import cv2

    out, html, video = tmp_path / "run.npz", tmp_path / "run.html", tmp_path / "view.mp4"
    proc = subprocess.run([sys.executable, "-m", "drake_rtvs", "servo", "--scene", "gallery_easy",
                           "--controller", "dfvs", "--out", str(out), "--html", str(html),
                           "--video", str(video), "--max-steps", "600"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    with np.load(out) as f:
        frames = min(len(f["velocity"]) + 1, 600)
    capture = cv2.VideoCapture(str(video))
    assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == frames
    assert int(capture.get(cv2.CAP_PROP_FRAME_WIDTH)) == 3 * 512
    for suffix in (".mov", ".txt"):  # refused before the run
        bad = subprocess.run([sys.executable, "-m", "drake_rtvs", "servo", "--scene",
                              "gallery_easy", "--out", str(out), "--video",
                              str(tmp_path / f"v{suffix}")], capture_output=True, text=True)
        assert bad.returncode == 2 and "--video" in bad.stderr and "suffix" in bad.stderr
    with np.load(out) as f:
        K = len(f["velocity"])
        assert f["X_WC"].shape == (K + 1, 4, 4) and f["photometric_error"].shape == (K + 1,)
        assert f["t_control"].shape == (K,) and f["t_flow"].shape == (K,)
        assert str(f["status"]) == "converged"
    assert "<html" in html.read_text().lower()
    bad = subprocess.run([sys.executable, "-m", "drake_rtvs", "servo", "--scene", "nowhere",
                          "--out", str(out)], capture_output=True, text=True)
    assert bad.returncode == 2 and "unknown scene" in bad.stderr


def test_controller_holds_its_twist_between_ticks():
    from pydrake.systems.analysis import Simulator

    from drake_rtvs.servo import build_servo_diagram

    scene = load_scene("gallery_easy")
    goal, depth = render_at(scene, scene.X_WC_goal)
    # ticks at 0, 0.1, 0.2, ...; the dense flow alone, so the first tick moves (the coarse
    # front end holds still while the entry image is matched)
    options = ServoOptions(controller="dfvs", dt=0.1, front_end="flow")
    diagram = build_servo_diagram(scene, options, goal, depth)
    simulator = Simulator(diagram)
    controller = diagram.GetSubsystemByName("controller")
    context = controller.GetMyContextFromRoot(simulator.get_mutable_context())
    simulator.AdvanceTo(0.15)
    held = controller.GetOutputPort("twist").Eval(context).copy()
    assert np.any(held != 0)
    simulator.AdvanceTo(0.19)
    np.testing.assert_array_equal(controller.GetOutputPort("twist").Eval(context), held)
    np.testing.assert_array_equal(diagram.GetOutputPort("twist").Eval(
        simulator.get_context()), held)
    record = controller.GetOutputPort("step_record").Eval(context)
    assert record[0] == 2  # ticks at t = 0 and 0.1


@pytest.mark.slow
def test_benchmark_runs_every_variant(tmp_path):
    """Every row of the benchmark, and its noisy row, on one scene with a 3-step budget (the
    tables over two scenes: tests/test_rtvs_benchmark.py)."""
    from drake_rtvs.reports.benchmark import VARIANTS, run_benchmark

    result = run_benchmark(["gallery_easy"], list(VARIANTS), tmp_path, noise=0.1,
                           max_steps=3, workers=2)
    assert len(result["runs"]) == len(VARIANTS) + 1
    assert {r["controller"] for r in result["runs"]} == set(VARIANTS)
    assert all(r["status"] in ("budget", "converged", "diverged") for r in result["runs"])
    for name in ("table_3_1", "table_3_2", "table_3_3", "table_3_4", "runs"):
        assert (tmp_path / f"{name}.csv").exists() and (tmp_path / f"{name}.md").exists()
    assert (tmp_path / "fig_3_3_error_vs_time.png").stat().st_size > 1000
    assert (tmp_path / "fig_3_6_trajectories.png").stat().st_size > 1000


def test_a_hopeless_run_stops_early_flagged_diverged():
    """A start from which the goal's view cannot be seen (the goal pose turned 180 degrees
    about the camera's vertical axis): stopped and flagged diverged, with its reason, long
    before the 3,000-step budget (measured: 13 steps, the image motion doubled)."""
    import dataclasses

    from drake_rtvs.se3 import rotation_about

    scene = load_scene("gallery_easy")
    X = scene.X_WC_goal.copy()
    X[:3, :3] = X[:3, :3] @ rotation_about([0, 1, 0], np.pi)
    run = run_servo(dataclasses.replace(scene, X_WC_initial=X), ServoOptions())
    assert run.status == "diverged" and run.meta["stop_reason"] in DIVERGE_REASONS[1:]
    assert run.steps < 300
