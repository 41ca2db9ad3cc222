"""Random rooms for held-out evaluation: seeded, valid scenes whose textures the shipped
scenes never use, each with a start of the protocol's ranges."""

import numpy as np
import pytest

from drake_rtvs.scenes.make_scenes import TEXTURES
from drake_rtvs.scenes.random_rooms import (
    HELD_OUT_PHOTOS,
    plain_texture,
    procedural_texture,
    write_random_rooms,
)


def test_held_out_photos_are_not_the_shipped_textures():
    assert not set(HELD_OUT_PHOTOS.values()) & set(TEXTURES.values())
    assert not set(HELD_OUT_PHOTOS) & set(TEXTURES)


def test_every_held_out_photo_is_the_same_each_time():
    from drake_rtvs.scenes.random_rooms import photo_texture

    for name in HELD_OUT_PHOTOS:
        np.testing.assert_array_equal(photo_texture(name, 64), photo_texture(name, 64))


def test_procedural_textures_are_textured_and_plain_ones_are_not():
    rng = np.random.default_rng(3)
    noise, plain = procedural_texture(rng, 128), plain_texture(rng, 128)
    assert noise.shape == plain.shape == (128, 128, 3) and noise.dtype == np.uint8
    spread = lambda image: image.reshape(-1, 3).std(axis=0).mean()  # noqa: E731
    assert spread(noise) > 4 * spread(plain)


def test_rooms_are_seeded_valid_scenes_with_protocol_starts(tmp_path):
    from drake_rtvs.reports.protocol import default_ranges, inside_boxes
    from drake_rtvs.scenes.scene import load_scene, scene_bounds
    from drake_rtvs.se3 import pose_error

    paths = write_random_rooms(3, 5, tmp_path / "a")
    again = write_random_rooms(3, 5, tmp_path / "b")
    other = write_random_rooms(1, 6, tmp_path / "c")
    assert [p.read_text() for p in paths] == [p.read_text() for p in again]
    assert paths[0].read_text() != other[0].read_text()
    (t_low, t_high), (r_low, r_high) = default_ranges("free")
    for path in paths:
        scene = load_scene(str(path))
        textures = {obj.texture for obj in scene.config.objects}
        assert all((path.parent / t).is_file() for t in textures)
        assert not any(t.endswith(f"/{name}.png") for t in textures for name in TEXTURES)
        low, high = scene_bounds(scene)
        goal = scene.X_WC_goal[:3, 3]
        assert np.all(goal > low) and np.all(goal < high)
        assert not inside_boxes(scene, goal, 0.5)
        t, r = pose_error(scene.X_WC_initial, scene.X_WC_goal)
        assert t_low <= t <= t_high and r_low - 1e-6 <= r <= r_high + 1e-6


def test_a_room_count_below_one_is_refused(tmp_path):
    with pytest.raises(ValueError, match="count"):
        write_random_rooms(0, 0, tmp_path)


def test_the_view_sheet_shows_each_rooms_goal_and_start(tmp_path):
    import cv2

    from drake_rtvs.scenes.random_rooms import write_view_sheet

    paths = write_random_rooms(3, 2, tmp_path)
    sheet = cv2.imread(str(write_view_sheet(paths, tmp_path / "rooms.png", columns=2)))
    assert sheet.shape == (2 * 192, 2 * 512, 3)  # two rows of two (goal, start) pairs at 0.5
    assert sheet[:192].std() > 10 and sheet[192:, 512:].max() == 0  # the blank fourth pair
    with pytest.raises(ValueError, match="at least one"):
        write_view_sheet([], tmp_path / "none.png")
