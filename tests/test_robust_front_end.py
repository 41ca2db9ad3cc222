"""What keeps the loop on its goal under perturbed images: the flow on normalised images, the
grid points the interaction model cannot explain left out, and coarse estimates that must agree
before they steer."""

import numpy as np
import pytest

from drake_rtvs.perception.flow import grey, make_flow, normalised_grey


@pytest.fixture(scope="module")
def goal_image():
    from drake_rtvs import load_scene, render_at

    scene = load_scene("lounge")
    return render_at(scene, scene.X_WC_goal)[0]


def _dimmed(image, gain, contrast, offset=0.0):
    bright = image.astype(np.float32) * gain
    mean = float(bright.mean())
    return np.clip(mean + contrast * (bright - mean) + offset, 0, 255).astype(np.uint8)


def test_normalised_images_barely_change_with_gain_contrast_and_shading(goal_image):
    ramp = np.linspace(0.7, 1.2, goal_image.shape[1], dtype=np.float32)[None, :, None]
    shaded = np.clip(goal_image * ramp, 0, 255).astype(np.uint8)
    for changed in (_dimmed(goal_image, 0.5, 0.7), _dimmed(goal_image, 1.3, 1.2, -30), shaded):
        grey_change = np.abs(grey(changed).astype(float) - grey(goal_image)).mean()
        normalised_change = np.abs(normalised_grey(changed).astype(float)
                                   - normalised_grey(goal_image)).mean()
        assert grey_change > 5.0  # grey levels
        assert normalised_change < 0.25 * grey_change
    # a flat image is flat (mid-grey), not a rounding's noise amplified
    flat = normalised_grey(np.full_like(goal_image, 90))
    assert flat.min() == flat.max() == 128


def test_flow_on_normalised_images_finds_a_shift_across_a_brightness_change(goal_image):
    shift = np.array([3.0, -2.0])  # px (u, v)
    M = np.float32([[1, 0, shift[0]], [0, 1, shift[1]]])  # moved(p + shift) = goal(p)
    import cv2

    moved = cv2.warpAffine(goal_image, M, goal_image.shape[1::-1], borderMode=cv2.BORDER_REFLECT)
    current = _dimmed(goal_image, 0.45, 0.65)
    flow = make_flow("dis")
    inner = (slice(40, -40), slice(40, -40))

    def error(first, second):
        f = flow(first, second)[inner]
        return float(np.median(np.linalg.norm(f - shift, axis=-1)))

    # first(p) ~ second(p + flow): the current image flows to the shifted goal by the shift
    normalised = error(normalised_grey(current), normalised_grey(moved))
    assert normalised < 0.3
    assert normalised < error(current, moved)


def test_points_the_interaction_model_cannot_explain_are_left_out():
    from drake_rtvs.control.laws import explained_points
    from drake_rtvs.perception.interaction import Intrinsics, interaction_matrix, pixel_grid

    k = Intrinsics(fx=256.0, fy=256.0, cx=255.5, cy=191.5, width=512, height=384)
    rows, cols = pixel_grid(k, 7)
    rng = np.random.default_rng(0)
    L = interaction_matrix(k, rows, cols, rng.uniform(0.2, 1.0, len(rows)))
    v = np.array([0.02, -0.01, 0.03, 0.01, -0.02, 0.005])
    target = L @ v + rng.normal(0, 0.1, 2 * len(rows))
    bad = rng.random(len(rows)) < 0.15  # an occluder's garbage flow
    target[np.repeat(bad, 2)] += rng.normal(0, 8.0, 2 * bad.sum())
    L_in, target_in = explained_points(L, target, 3.0)
    kept = len(target_in) // 2
    assert 0.8 * (~bad).sum() < kept <= len(rows) - 0.9 * bad.sum()
    fit = np.linalg.lstsq(L_in, target_in, rcond=None)[0]
    plain = np.linalg.lstsq(L, target, rcond=None)[0]
    assert np.linalg.norm(fit - v) < 0.2 * np.linalg.norm(plain - v)
    # with too few points left (most of the flow is unexplained), every point stays
    assert len(explained_points(L, rng.normal(0, 5, len(target)), 0.1)[1]) == len(target)


def test_points_whose_flow_jumps_from_its_prediction_are_left_out():
    from drake_rtvs.control.laws import consistent_points

    rng = np.random.default_rng(1)
    n = 2000
    predicted = rng.normal(0, 3.0, 2 * n)
    measured = predicted + rng.normal(0, 0.2, 2 * n)  # what the camera's motion explains
    occluded = np.zeros(n, bool)
    occluded[:600] = True  # an occluder's guessed flow: new every frame
    measured[np.repeat(occluded, 2)] += rng.normal(0, 6.0, 2 * occluded.sum())
    keep = consistent_points(measured, predicted, 3.0)
    assert keep[~occluded].mean() > 0.95 and keep[occluded].mean() < 0.1
    # a prediction not finite keeps its point; too few consistent points keep every point
    predicted[:2] = np.nan
    assert consistent_points(measured, predicted, 3.0)[0]
    assert consistent_points(rng.normal(0, 5, 2 * n), predicted, 0.01).all()


def test_a_disagreeing_coarse_estimate_waits_for_a_second_that_agrees(goal_image):
    from drake_rtvs import ServoOptions
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.perception.coarse import CoarseEstimate
    from drake_rtvs.perception.interaction import Intrinsics
    from drake_rtvs.se3 import pose_from_xyz_rpy

    k = Intrinsics(fx=256.0, fy=256.0, cx=255.5, cy=191.5, width=512, height=384)
    options = ServoOptions()
    law = make_law("rtvs", k, goal_image, options.step_scale, options.law_options())
    true = CoarseEstimate(pose_from_xyz_rpy([0.5, 0.1, 1.0], [2, 10, -3]), depth=3.0)
    near = CoarseEstimate(pose_from_xyz_rpy([0.52, 0.1, 0.98], [2, 10.5, -3]), depth=3.0)
    twin = CoarseEstimate(pose_from_xyz_rpy([-0.6, 0.4, 0.7], [-8, 2, 5]), depth=3.0)
    law._accept(true)
    assert law._estimate is true
    law._accept(near)  # agrees: taken
    assert law._estimate is near and law._candidate is None
    law._accept(twin)  # disagrees: held back, the carried one steers
    assert law._estimate is near and law._candidate is twin
    law._accept(near)  # the carried one confirmed: the twin is dropped
    assert law._estimate is near and law._candidate is None
    law._accept(twin)
    law._accept(twin)  # two in a row outvote the carried one
    assert law._estimate is twin and law._candidate is None
    law._accept(None)  # a failure keeps the estimate, and counts
    assert law._estimate is twin and law._failures == 1


def test_a_failed_entry_estimate_holds_still_pooling_images_then_hands_over(goal_image):
    from drake_rtvs import ServoOptions
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.perception.interaction import Intrinsics

    k = Intrinsics(fx=256.0, fy=256.0, cx=255.5, cy=191.5, width=512, height=384)
    options = ServoOptions()
    law = make_law("rtvs", k, goal_image, options.step_scale, options.law_options())
    blank = np.full_like(goal_image, 128)  # no features: every estimate fails
    v, info = law(blank)
    assert law.phase == "coarse" and not info["lost"] and not np.any(v)
    held, images = 1, []
    while law.phase == "coarse":
        v, info = law(blank)
        held += 1
        if law.phase == "coarse":
            assert not np.any(v) and not info["lost"]  # holding still: a bounded wait
            images.append(law._held.images)
    # each image, the entry image first, is matched in the worker and used twice the estimate
    # latency after it, its matches pooled with the earlier ones'; after coarse_hold_images
    # images the dense flow takes over
    hold = law.options.coarse_hold_images
    assert hold == options.coarse_hold_images > 1
    assert held == 2 * law.options.coarse_latency * hold + 1
    assert sorted(set(images)) == list(range(hold))


def test_pooled_matches_keep_one_per_goal_keypoint_and_solve_the_views(goal_image):
    from drake_rtvs import load_scene, render_at
    from drake_rtvs.perception.coarse import (
        MatchPool,
        make_detector,
        matched_pixels,
        rotation_vector,
    )
    from drake_rtvs.scenes.scene_builder import intrinsics
    from drake_rtvs.se3 import pose_from_xyz_rpy

    pool = MatchPool.empty().added([[1.0, 2.0], [3.0, 4.0]], [[10.0, 10.0], [20.0, 20.0]])
    pool = pool.added([[1.5, 2.5]], [[10.0, 10.0]])  # the same goal keypoint, a later image
    assert pool.images == 2 and len(pool.current) == 2
    assert [1.5, 2.5] in pool.current.tolist() and [1.0, 2.0] not in pool.current.tolist()
    # three noisy images of one view, pooled, give the goal's rotation
    scene = load_scene("lounge")
    k = intrinsics(scene)
    X_GC = pose_from_xyz_rpy([0.25, -0.1, -0.3], [3.0, -6.0, 2.0])
    image = render_at(scene, scene.X_WC_goal @ X_GC)[0]
    detect, norm = make_detector("sift", 1000)
    goal_features = detect(goal_image)
    rng = np.random.default_rng(0)
    pool, counts = MatchPool.empty(), []
    for _ in range(3):
        noisy = np.clip(image + rng.normal(0, 12.0, image.shape), 0, 255).astype(np.uint8)
        pool = pool.added(*matched_pixels(noisy, detect, goal_features, norm))
        counts.append(len(pool.current))
    assert counts[0] < counts[1] < counts[2]  # each image lets new matches through
    pose = pool.pose(k)
    R_CG = X_GC[:3, :3].T
    assert np.degrees(np.linalg.norm(rotation_vector(pose.rotation.T @ R_CG))) < 1.0


def test_detection_sees_a_dim_flat_image_stretched(goal_image):
    from drake_rtvs.perception.coarse import make_detector, stretched_grey

    dim = _dimmed(goal_image, 0.45, 0.6)
    g = stretched_grey(dim)
    assert g.min() == 0 and g.max() == 255
    detect, _ = make_detector("sift", 1000)
    assert len(detect(dim).points) > 0.6 * len(detect(goal_image).points)


def test_a_higher_match_ratio_keeps_more_matches_and_a_bad_one_is_refused(goal_image):
    from drake_rtvs import ServoOptions, load_scene, render_at
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.perception.coarse import make_detector, matched_pixels
    from drake_rtvs.perception.interaction import Intrinsics
    from drake_rtvs.se3 import pose_from_xyz_rpy

    scene = load_scene("lounge")
    X_GC = pose_from_xyz_rpy([0.4, -0.1, -0.5], [4.0, -9.0, 2.0])
    image = render_at(scene, scene.X_WC_goal @ X_GC)[0]
    detect, norm = make_detector("sift", 1000)
    goal_features = detect(goal_image)
    strict, loose = (len(matched_pixels(image, detect, goal_features, norm, ratio=r)[0])
                     for r in (0.75, 0.8))
    assert ServoOptions().match_ratio == 0.8
    assert 0 < strict < loose
    k = Intrinsics(fx=256.0, fy=256.0, cx=255.5, cy=191.5, width=512, height=384)
    options = ServoOptions(match_ratio=1.5)
    with pytest.raises(ValueError, match="match_ratio 1.5"):
        make_law("rtvs", k, goal_image, options.step_scale, options.law_options())


def test_a_blurred_image_matches_the_goals_blurred_copies(goal_image):
    import cv2

    from drake_rtvs import ServoOptions, load_scene, render_at
    from drake_rtvs.perception.coarse import (
        Features,
        goal_features,
        make_detector,
        match,
        matched_pixels,
        relative_pose,
        rotation_vector,
    )
    from drake_rtvs.scenes.scene_builder import intrinsics
    from drake_rtvs.se3 import pose_from_xyz_rpy

    detect, norm = make_detector("sift", 1000, contrast_threshold=0.02)
    sharp = detect(goal_image)
    # a keypoint's repeats do not fail each other's ratio test: the goal's features twice
    twice = Features(np.concatenate([sharp.points] * 2), np.concatenate([sharp.descriptors] * 2))
    assert len(match(sharp, twice, norm)[0]) == 0  # (Lowe's second nearest: its own repeat)
    repeated = Features(twice.points, twice.descriptors, repeat_px=3.0)
    assert len(match(sharp, repeated, norm)[0]) >= 0.9 * len(match(sharp, sharp, norm)[0])
    # a blurred, dimmed view of the goal from elsewhere
    scene = load_scene("lounge")
    X_GC = pose_from_xyz_rpy([0.5, -0.2, -0.6], [4.0, -9.0, 2.0])
    image = _dimmed(cv2.GaussianBlur(render_at(scene, scene.X_WC_goal @ X_GC)[0], (7, 7), 0),
                    0.5, 0.7)
    bank = goal_features(goal_image, detect, (1.0, 2.0))
    assert bank.repeat_px > 0 and len(bank.points) > 2 * len(sharp.points)
    plain, blurred = (matched_pixels(image, detect, g, norm) for g in (sharp, bank))
    assert len(blurred[0]) > 1.2 * len(plain[0])
    pose = relative_pose(*blurred, intrinsics(scene))
    R_CG = X_GC[:3, :3].T
    assert np.degrees(np.linalg.norm(rotation_vector(pose.rotation.T @ R_CG))) < 2.0
    for bad in ({"goal_blur_sigmas": (1.0, 0.0)}, {"contrast_threshold": 0.0}):
        with pytest.raises(ValueError, match="goal_blur_sigmas must be > 0 px"):
            ServoOptions(**bad)


def test_the_loop_matches_the_goals_blurred_copies_and_its_row_without_does_not(goal_image):
    from drake_rtvs import ServoOptions
    from drake_rtvs.control.registry import VARIANTS, make_law
    from drake_rtvs.perception.interaction import Intrinsics

    k = Intrinsics(fx=256.0, fy=256.0, cx=255.5, cy=191.5, width=512, height=384)
    sharp_row = {key: value for key, value in VARIANTS["rtvs-no-goal-blur"].items()
                 if key != "controller"}
    laws = [make_law("rtvs", k, goal_image, o.step_scale, o.law_options())
            for o in (ServoOptions(), ServoOptions(**sharp_row))]
    default, sharp = (law._goal_features for law in laws)
    assert default.repeat_px > 0 and sharp.repeat_px == 0
    assert len(default.points) > 2 * len(sharp.points)


def test_a_view_with_few_keypoints_is_detected_again_at_lower_contrast(goal_image):
    import cv2

    from drake_rtvs.perception.coarse import make_detector

    once, _ = make_detector("sift", 1000, 0.02)
    adaptive, _ = make_detector("sift", 1000, 0.02, min_keypoints=400)
    textured = cv2.resize(goal_image, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    assert len(once(textured).points) >= 400  # (detected once: the same keypoints)
    np.testing.assert_array_equal(adaptive(textured).points, once(textured).points)
    # a plain view: the same picture at a tenth of its contrast, heavily blurred
    plain = cv2.GaussianBlur(_dimmed(textured, 1.0, 0.1), (0, 0), 3.0)
    few, more = len(once(plain).points), len(adaptive(plain).points)
    assert few < 400 and more > 1.5 * few
    with pytest.raises(ValueError, match="min_keypoints"):
        make_detector("sift", 1000, 0.02, min_keypoints=-1)


def _isoluminant(image: np.ndarray) -> np.ndarray:
    """``image``'s pattern as hue alone: every pixel's colour rotated in the opponent plane
    by the pattern's grey level, at one brightness (a colour wheel's kind of picture)."""
    import cv2

    angle = cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(float) / 255.0 * 2.0 * np.pi
    # R, G, B about grey 128 with luminance weights summing to zero for these directions
    o1, o2 = 60.0 * np.cos(angle), 60.0 * np.sin(angle)
    r = 128.0 + o1 / np.sqrt(2.0) + o2 / np.sqrt(6.0)
    g = 128.0 - o1 / np.sqrt(2.0) + o2 / np.sqrt(6.0)
    b = 128.0 - 2.0 * o2 / np.sqrt(6.0)
    rgb = np.stack([r, g, b], axis=-1)
    luminance = rgb @ np.array([0.299, 0.587, 0.114])
    rgb += (128.0 - luminance)[..., None]  # every pixel at grey level 128
    return np.clip(rgb, 0, 255).astype(np.uint8)


def test_colour_features_find_a_hue_pattern_the_grey_image_does_not_show(goal_image):
    """``colour_features``: a pattern of hue alone (one brightness everywhere) has almost no
    grey keypoints; its opponent colour channels have them, and a shifted copy matches them
    channel by channel at the shift. A grey image keeps its grey keypoints alone."""
    import cv2

    from drake_rtvs.perception.coarse import detection_channels, make_detector, match

    small = cv2.resize(goal_image, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    hue = _isoluminant(small)
    assert np.ptp(cv2.cvtColor(hue, cv2.COLOR_RGB2GRAY)[8:-8, 8:-8]) <= 3
    # framed by a white and a black panel, as a picture on a wall: the grey image's range
    hue[:, :40], hue[:, -40:] = 255, 0
    grey_only, norm = make_detector("sift", 1000, 0.02)
    colour, _ = make_detector("sift", 1000, 0.02, colour=True)
    few, found = grey_only(hue), colour(hue)
    assert len(few.points) < 40 and len(found.points) > 10 * len(few.points)
    assert set(np.unique(found.channels)) <= {0, 1, 2} and np.any(found.channels > 0)
    shifted = np.roll(hue, (5, 9), axis=(0, 1))  # (v, u) + (5, 9)
    current_px, goal_px = match(colour(shifted), found, norm)
    assert len(current_px) > 50
    assert np.median(np.linalg.norm(current_px - goal_px - [9, 5], axis=1)) < 0.5
    assert len(detection_channels(cv2.cvtColor(small, cv2.COLOR_RGB2GRAY), colour=True)) == 1


def test_the_default_matches_colour_at_full_resolution_and_grey_at_half(goal_image):
    """The default: the hold's and the retries' full-resolution matching sees the colour
    channels; the half-resolution estimates on the loop's latency budget stay grey, and the
    row ``rtvs-grey-features`` matches the grey image alone."""
    from drake_rtvs import ServoOptions
    from drake_rtvs.control.registry import VARIANTS, make_law
    from drake_rtvs.perception.interaction import Intrinsics

    k = Intrinsics(fx=256.0, fy=256.0, cx=255.5, cy=191.5, width=512, height=384)
    row = {key: value for key, value in VARIANTS["rtvs-grey-features"].items()
           if key != "controller"}
    colour, grey = (make_law("rtvs", k, goal_image, o.step_scale, o.law_options())
                    for o in (ServoOptions(), ServoOptions(**row)))
    assert colour._goal_features.channels is None
    np.testing.assert_array_equal(colour._goal_features.points, grey._goal_features.points)
    full = colour._full_goal_features()
    assert set(np.unique(full.channels)) == {0, 1, 2}
    assert grey._full_goal_features().channels is None
    np.testing.assert_array_equal(full.points[full.channels == 0],
                                  grey._full_goal_features().points)
