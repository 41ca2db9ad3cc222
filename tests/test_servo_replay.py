"""Where a servo replay opens: over the camera's shoulder, inside the room."""

import numpy as np
import pytest

from drake_rtvs.reports.replay import over_the_shoulder
from drake_rtvs.scenes.scene import scene_bounds


def test_the_viewer_looks_over_the_start_camera_and_stays_in_the_room():
    from drake_rtvs import load_scene

    scene = load_scene("lounge")
    X = np.stack([scene.X_WC_initial, scene.X_WC_goal])
    lower, upper = scene_bounds(scene)
    np.testing.assert_allclose(lower, [-1, -3.025, -0.05])
    np.testing.assert_allclose(upper, [7, 3.025, 3.025])
    eye, target = over_the_shoulder(X, scene.X_WC_goal, (lower, upper), back=20.0)
    assert np.all(eye >= lower + 0.1 - 1e-9) and np.all(eye <= upper - 0.1 + 1e-9)
    view = (target - eye) / np.linalg.norm(target - eye)
    for X_WC in X:  # both cameras ahead of the viewer, facing the way it faces
        assert np.dot(X_WC[:3, 3] - eye, view) > 0
        assert np.dot(X_WC[:3, 2], view) > 0.5
    free, _ = over_the_shoulder(X, scene.X_WC_goal, None, back=20.0)
    assert np.linalg.norm(free - X[0, :3, 3]) > 20  # without bounds, as far back as asked



WRITE_REPLAY = {
    "servo": """
from drake_rtvs import load_scene, write_run_html
scene = load_scene("gallery_easy")
write_run_html(scene, np.stack([scene.X_WC_initial, scene.X_WC_goal]), sys.argv[1], 0.1)
""",
    "plan": """
from drake_base.robots import get_robot
from drake_pickplace import get_box, plan_layout, random_layout, write_plan_html
panda = get_robot("panda")
layout = random_layout(panda, 2, get_box("tabletop"), np.random.default_rng(1))
write_plan_html(panda, plan_layout(panda, layout, "euclidean", "multi-ik"), sys.argv[1])
""",
}

# Drake aborts the process if a Meshcat is destroyed off the thread that made it: a Jupyter kernel
# or a worker pool collects garbage on whichever thread runs when the collector triggers.
COLLECT_ON_ANOTHER_THREAD = """
collector = threading.Thread(target=gc.collect)
collector.start()
collector.join()
print("collected")
"""


@pytest.mark.parametrize("replay", sorted(WRITE_REPLAY))
def test_a_replay_leaves_no_meshcat_for_another_thread_to_free(tmp_path, replay):
    import subprocess
    import sys

    script = ("import gc, sys, threading\nimport numpy as np\n" + WRITE_REPLAY[replay]
              + COLLECT_ON_ANOTHER_THREAD)
    html = tmp_path / "replay.html"
    result = subprocess.run([sys.executable, "-c", script, str(html)],
                            capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-2000:]
    assert "collected" in result.stdout
    assert html.stat().st_size > 10_000
