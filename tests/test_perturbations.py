"""Image and calibration perturbations: each changes the current image as specified, is seeded,
combines with the others, and leaves the goal image alone."""

import numpy as np
import pytest

from drake_rtvs.perception.perturbations import (
    BLUR_KERNELS,
    CONTRAST,
    GAIN,
    NOISE_SIGMA,
    OCCLUSION_AREA,
    PERTURBATIONS,
    ImagePerturbation,
    miscalibrated,
    moved_lights,
    parse_perturbations,
)

W, H = 128, 96


def image(seed: int = 0) -> np.ndarray:
    """A textured test image (smooth gradients plus detail), mid-grey on average."""
    rng = np.random.default_rng(seed)
    y, x = np.mgrid[0:H, 0:W]
    base = 128 + 60 * np.sin(x / 7.0)[..., None] * np.cos(y / 5.0)[..., None]
    return np.clip(base + rng.normal(0, 10, (H, W, 3)), 0, 255).astype(np.uint8)


def test_names_parse_combine_and_expand():
    assert parse_perturbations("noise,blur") == ("blur", "noise")  # application order
    assert parse_perturbations("all") == PERTURBATIONS
    assert parse_perturbations(["occlusion", "all"]) == PERTURBATIONS
    assert parse_perturbations("") == ()
    with pytest.raises(ValueError, match="unknown perturbation 'fog'"):
        parse_perturbations("noise,fog")


def test_noise_has_the_specified_sigma_and_is_new_each_step():
    clean = np.full((H, W, 3), 128, np.uint8)
    perturb = ImagePerturbation("noise", 3, W, H)
    a, b = perturb(clean), perturb(clean)
    for out in (a, b):
        assert abs(np.std(out.astype(float) - 128) - NOISE_SIGMA * 255) < 0.5
    assert np.mean(a != b) > 0.9
    again = ImagePerturbation("noise", 3, W, H)
    np.testing.assert_array_equal(again(clean), a)  # seeded


def test_illumination_gain_and_contrast_are_in_range_and_drift_slowly():
    clean = image()
    gains = []
    for seed in range(40):
        perturb = ImagePerturbation("illumination", seed, W, H)
        assert GAIN[0] <= perturb.gain <= GAIN[1] and CONTRAST[0] <= perturb.contrast <= CONTRAST[1]
        gains.append(perturb.gain)
        out = perturb(clean).astype(float)
        if gains[-1] < 1.2:  # (no clipping) the mean scales with the gain; contrast keeps it
            assert abs(out.mean() - clean.mean() * gains[-1]) < 3
    assert np.ptp(gains) > 0.8  # drawn over the whole range
    perturb = ImagePerturbation("illumination", 5, W, H)
    start = perturb.gain
    path = []
    for _ in range(200):
        perturb(clean)
        path.append(perturb.gain)
    steps = np.abs(np.diff(path))
    assert steps.max() < 0.03 and abs(path[-1] - start) > 0  # slow, but it moves
    assert all(GAIN[0] <= g <= GAIN[1] for g in path)


def test_occlusion_is_a_moving_patch_of_the_specified_size_half_the_runs():
    clean = image()
    present = 0
    for seed in range(60):
        perturb = ImagePerturbation("occlusion", seed, W, H)
        if perturb.occluder is None:
            np.testing.assert_array_equal(perturb(clean), clean)
            continue
        present += 1
        first = perturb(clean)
        changed = np.any(first != clean, axis=2)
        area = changed.mean()
        assert OCCLUSION_AREA[0] * 0.5 <= area <= OCCLUSION_AREA[1] * 1.1
        ys, xs = np.nonzero(changed)
        aspect = (np.ptp(xs) + 1) / (np.ptp(ys) + 1)
        assert 0.3 / 1.5 < aspect < 3.3 * 1.5
        later = clean
        for _ in range(20):
            later = perturb(clean)
        moved = np.any(later != clean, axis=2)
        assert np.any(moved != changed)  # it moves
        assert abs(moved.mean() - area) < 0.02  # and keeps its size
    assert 18 <= present <= 42  # probability 0.5


def test_blur_uses_a_drawn_kernel_and_smooths():
    clean = image()
    kernels = {ImagePerturbation("blur", seed, W, H).blur_kernel for seed in range(30)}
    assert kernels == set(BLUR_KERNELS)
    out = ImagePerturbation("blur", 0, W, H)(clean)
    gradient = lambda im: np.abs(np.diff(im.astype(float), axis=1)).mean()  # noqa: E731
    assert gradient(out) < 0.8 * gradient(clean)


def test_perturbations_combine_with_their_own_draws():
    clean = image()
    alone = ImagePerturbation("blur", 4, W, H)
    both = ImagePerturbation("blur,illumination,occlusion,noise", 4, W, H)
    assert both.blur_kernel == alone.blur_kernel  # adding one leaves the others' draws
    assert both.gain == ImagePerturbation("illumination", 4, W, H).gain
    assert np.mean(both(clean) != clean) > 0.9


def test_the_light_perturbation_turns_every_light_alike():
    from drake_rtvs.scenes.scene_builder import WORLD_LIGHTS

    moved = moved_lights(WORLD_LIGHTS, 2)
    assert len(moved) == len(WORLD_LIGHTS)
    angles = []
    for before, after in zip(WORLD_LIGHTS, moved):
        a, b = np.asarray(before.direction, float), np.asarray(after.direction, float)
        angles.append(np.degrees(np.arccos(a @ b / np.linalg.norm(a) / np.linalg.norm(b))))
        assert 0.7 <= after.intensity / before.intensity <= 1.3
    assert max(angles) <= 45 + 1e-6 and max(angles) > 5
    np.testing.assert_array_equal(WORLD_LIGHTS[0].direction, [0.4, 0.2, -1.0])  # untouched


def test_miscalibrated_intrinsics():
    from drake_rtvs.perception.interaction import Intrinsics

    k = Intrinsics(512, 384, 256.0, 256.0, 255.5, 191.5)
    bad = miscalibrated(k, 0.1, 10.0, seed=3)
    assert bad.fx == pytest.approx(281.6) and bad.fy == pytest.approx(281.6)
    assert np.hypot(bad.cx - k.cx, bad.cy - k.cy) == pytest.approx(10.0)
    assert miscalibrated(k) == k
    with pytest.raises(ValueError, match="principal"):
        miscalibrated(k, 0.0, -1.0)


def test_a_servo_run_perturbs_the_current_image_and_never_the_goal():
    """In the servo Diagram the controller sees the perturbed image; the goal image it compares
    with is the clean render."""
    from pydrake.systems.analysis import Simulator

    from drake_rtvs import ServoOptions, build_servo_diagram, load_scene, render_at
    from drake_rtvs.systems import RECORD_FIELDS

    scene = load_scene("gallery_easy")
    goal, depth = render_at(scene, scene.X_WC_goal)
    errors = {}
    for perturb in ((), ("noise",), ("light",)):
        options = ServoOptions(controller="dfvs", perturb=perturb, perturb_seed=1, max_steps=5)
        diagram = build_servo_diagram(scene, options, goal.copy(), depth)
        simulator = Simulator(diagram)
        simulator.AdvanceTo(0.001)  # the first tick
        controller = diagram.GetSubsystemByName("controller")
        context = controller.GetMyContextFromRoot(simulator.get_context())
        record = controller.GetOutputPort("step_record").Eval(context)
        errors[perturb] = record[RECORD_FIELDS.index("photometric_error")]
        np.testing.assert_array_equal(controller._goal, goal)
    clean = errors[()]
    assert errors[("noise",)] == pytest.approx(clean + 3 * (NOISE_SIGMA * 255) ** 2, rel=0.1)
    assert abs(errors[("light",)] - clean) > 0.02 * clean
