"""Where a servo replay opens: over the camera's shoulder, inside the room."""

import numpy as np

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
