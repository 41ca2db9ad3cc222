"""The Meshcat replays open in a real browser (headless Chromium, software WebGL) and show the
scene: a broken replay (a script error, geometry that never loads) renders the empty viewer."""

import shutil
import subprocess

import numpy as np
import pytest

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
pytestmark = pytest.mark.skipif(CHROMIUM is None,
                                reason="needs chromium (apt-get install chromium)")


def screenshot(html, png, tmp_path) -> np.ndarray:
    """The page at 800 x 600 after its scripts ran (and its meshes loaded), as a BGR image."""
    import cv2

    subprocess.run([CHROMIUM, "--headless", "--no-sandbox", "--use-angle=swiftshader",
                    "--enable-unsafe-swiftshader", "--disable-quic", "--no-first-run",
                    "--disable-background-networking", "--disable-component-update",
                    "--disable-sync", f"--user-data-dir={tmp_path / 'profile'}",
                    # (draw only complete frames: the glTF meshes load asynchronously)
                    "--run-all-compositor-stages-before-draw",
                    "--window-size=800,600", "--virtual-time-budget=15000",
                    f"--screenshot={png}", html.resolve().as_uri()],
                   capture_output=True, timeout=120, check=True)
    image = cv2.imread(str(png))
    assert image is not None, f"chromium wrote no screenshot of {html}"
    return image


def content_fraction(image: np.ndarray) -> float:
    """Share of pixels that stand out from the viewer's smooth background (deviation from their
    row's median colour above 30 levels); the empty viewer (grid and axes) scores under 1%."""
    image = image[20:].astype(float)  # below the controls bar
    deviation = np.abs(image - np.median(image, axis=1, keepdims=True)).max(axis=2)
    return float(np.mean(deviation > 30))


def saturated_fraction(image: np.ndarray) -> float:
    """Share of clearly coloured pixels (HSV saturation above 90 of 255, value above 50): the
    scenes' photographs score about 10%, plain white boxes and the grey viewer under 1%."""
    import cv2

    hsv = cv2.cvtColor(image[20:], cv2.COLOR_BGR2HSV)
    return float(np.mean((hsv[..., 1] > 90) & (hsv[..., 2] > 50)))


@pytest.mark.slow
def test_pick_and_place_replay_shows_the_arm(tmp_path, panda):
    from drake_pickplace import get_box, plan_layout, random_layout, write_plan_html

    layout = random_layout(panda, 2, get_box("tabletop"), np.random.default_rng(1))
    plan = plan_layout(panda, layout, "euclidean", "multi-ik")
    html = tmp_path / "plan.html"
    write_plan_html(panda, plan, html)
    image = screenshot(html, tmp_path / "plan.png", tmp_path)
    assert content_fraction(image) > 0.03


@pytest.mark.slow
def test_servo_replay_shows_the_scene(tmp_path):
    from drake_rtvs import load_scene, write_run_html
    from drake_rtvs.se3 import apply_twist

    scene = load_scene("gallery_easy")
    X = [scene.X_WC_initial]
    for _ in range(10):
        X.append(apply_twist(X[-1], np.array([0.1, 0.0, 0.1, 0.0, 0.05, 0.0]), 0.1))
    html = tmp_path / "run.html"
    write_run_html(scene, np.array(X), html, 0.1)
    image = screenshot(html, tmp_path / "run.png", tmp_path)
    assert content_fraction(image) > 0.03
    assert saturated_fraction(image) > 0.03  # the walls' photographs, not plain white boxes


@pytest.mark.slow
def test_eye_in_hand_replay_shows_the_arm(tmp_path):
    from drake_rtvs import load_scene, write_run_html
    from drake_rtvs.eye_in_hand import camera_kinematics

    scene = load_scene("desk_panda_front")
    camera = camera_kinematics("panda", scene.arm.X_FC)
    q = np.linspace(scene.arm.q_initial, scene.arm.q_goal, 11)
    X = np.array([camera.pose(qk) for qk in q])
    html = tmp_path / "arm.html"
    write_run_html(scene, X, html, 0.1, q=q)
    image = screenshot(html, tmp_path / "arm.png", tmp_path)
    assert content_fraction(image) > 0.03
    assert saturated_fraction(image) > 0.03
    with pytest.raises(ValueError, match="needs the run's q"):
        write_run_html(scene, X, html, 0.1)


@pytest.mark.slow
def test_cell_replay_shows_the_arm_the_cell_and_the_objects(tmp_path):
    from drake_pickplace.cells import load_cell
    from drake_pickplace.execution.cell_planning import CellPlanner
    from drake_pickplace.reports.cell_replay import held_objects, write_cell_plan_html

    cell = load_cell("ur5e_two_bins")
    plan = CellPlanner(cell, "rrt-connect").plan()
    assert plan.status == "arrived"
    held = held_objects(plan, len(plan.q))
    assert sorted({k for k in held if k is not None}) == list(range(len(cell.objects)))
    html = tmp_path / "cell.html"
    write_cell_plan_html(cell, plan, html)
    image = screenshot(html, tmp_path / "cell.png", tmp_path)
    assert content_fraction(image) > 0.05  # the arm, the table and the bins
    assert saturated_fraction(image) > 0.002  # the orange objects and the arm's blue joints
