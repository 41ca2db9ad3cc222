"""The video of a servo run: goal | current | difference frames, written in every format."""

import cv2
import numpy as np
import pytest

from drake_rtvs.reports.video import (
    STRIP,
    check_video_path,
    compose_frame,
    difference_image,
    frame_steps,
    write_frames,
    write_run_video,
)


def test_frame_steps_cover_the_run_and_end_on_its_last_step():
    assert frame_steps(10, 600).tolist() == list(range(11))
    steps = frame_steps(2999, 600)
    assert len(steps) <= 601 and steps[0] == 0 and steps[-1] == 2999
    assert np.all(np.diff(steps) <= 5)
    with pytest.raises(ValueError, match="max_frames"):
        frame_steps(10, 1)


def test_the_difference_image_is_black_where_the_images_agree():
    goal = np.full((8, 10, 3), 100, np.uint8)
    current = goal.copy()
    current[:, 5:] = 250
    diff = difference_image(current, goal)
    assert diff.shape == (8, 10, 3)
    assert diff[:, :5].max() < 10 and diff[:, 5:].mean() > 100
    frame = compose_frame(goal, current, "step 1")
    assert frame.shape == (STRIP + 8, 30, 3)
    np.testing.assert_array_equal(frame[STRIP + 7, :10], goal[7])  # below the panel labels


@pytest.mark.parametrize("suffix", [".mp4", ".avi", ".gif", ".png"])
def test_every_format_is_written_complete(tmp_path, suffix):
    frames = [np.full((48, 64, 3), 20 * k, np.uint8) for k in range(5)]
    path = write_frames(tmp_path / f"v{suffix}", frames, 10.0)
    assert path.is_file() and not list(tmp_path.glob(".*"))  # no temporary left behind
    if suffix in (".mp4", ".avi") and path.suffix == suffix:
        capture = cv2.VideoCapture(str(path))
        assert int(capture.get(cv2.CAP_PROP_FRAME_COUNT)) == 5
    else:
        from PIL import Image

        assert Image.open(path).n_frames == 5
    with pytest.raises(ValueError, match="suffix"):
        check_video_path(tmp_path / "v.mov")


def test_a_run_video_shows_the_goal_and_the_view_at_each_pose(tmp_path):
    from drake_rtvs import load_scene, render_at
    from drake_rtvs.se3 import apply_twist

    scene = load_scene("gallery_easy")
    X = [scene.X_WC_initial]
    for _ in range(4):
        X.append(apply_twist(X[-1], np.array([0.1, 0.0, 0.1, 0.0, 0.05, 0.0]), 0.5))
    X = np.array(X)
    path = write_run_video(scene, tmp_path / "run.gif", X, np.linspace(5e3, 1e3, 5))
    from PIL import Image

    video = Image.open(path)
    assert video.n_frames == 5
    video.seek(4)
    last = np.array(video.convert("RGB"))
    h, w = scene.config.camera.height // 2, scene.config.camera.width // 2
    assert last.shape == ((STRIP + 2 * h) // 2 + (STRIP + 2 * h) % 2, 3 * w, 3)
    # below the labels, the current panel is the view from the last pose, the first the goal
    current = render_at(scene, X[-1])[0][::2, ::2]
    goal = render_at(scene, scene.X_WC_goal)[0][::2, ::2]
    rows = slice(STRIP // 2 + 20, None)
    error = np.abs(last[rows, w:2 * w].astype(int) - current[20:].astype(int)).mean()
    assert error < 12  # (the GIF's palette)
    assert np.abs(last[rows, :w].astype(int) - goal[20:].astype(int)).mean() < 12
    assert np.abs(current.astype(int) - goal.astype(int)).mean() > 20  # the two differ
    with pytest.raises(ValueError, match="needs the run's q"):
        write_run_video(load_scene("desk_ur5e_close"), tmp_path / "arm.gif", X, np.ones(5))
