"""The asynchronous coarse front end: estimates carried by the commanded motion, used a fixed
number of steps after their image (so runs do not depend on thread timing), copyable."""

import copy

import cv2
import numpy as np
import pytest

from drake_rtvs.perception.coarse import CoarseEstimate, estimate_pose, make_detector
from drake_rtvs.se3 import pose_error, pose_from_xyz_rpy, se3_exp


def test_a_carried_estimate_reaches_the_identity_at_the_goal():
    T = pose_from_xyz_rpy([0.4, -0.2, 0.8], [5, -10, 3])
    estimate = CoarseEstimate(T, depth=3.0)
    assert estimate.motion_px(250.0) == pytest.approx(
        250.0 * (np.deg2rad(pose_error(T, np.eye(4))[1]) + np.linalg.norm(T[:3, 3]) / 3.0))
    # moving by the goal's own pose (the twist whose exponential it is) leaves nothing to go
    from drake_rtvs.perception.coarse import rotation_vector
    twist = np.r_[np.linalg.solve(_v_matrix(rotation_vector(T[:3, :3])), T[:3, 3]),
                  rotation_vector(T[:3, :3])]
    np.testing.assert_allclose(se3_exp(twist), T, atol=1e-9)
    np.testing.assert_allclose(estimate.moved(twist).T_CG, np.eye(4), atol=1e-9)
    assert estimate.moved(twist).motion_px(250.0) < 1e-6
    half = estimate.step(0.5)
    np.testing.assert_allclose(half[:3], 0.5 * T[:3, 3])

def _v_matrix(w):
    from drake_rtvs.se3 import skew
    theta = np.linalg.norm(w)
    W = skew(w)
    return np.eye(3) + (1 - np.cos(theta)) / theta**2 * W + \
        (theta - np.sin(theta)) / theta**3 * W @ W

def test_half_resolution_features_give_the_coarse_pose():
    import cv2

    from drake_rtvs import load_scene, render_at
    from drake_rtvs.scenes.scene_builder import intrinsics
    scene = load_scene("lounge")
    k = intrinsics(scene)
    start, goal = render_at(scene, scene.X_WC_initial)[0], render_at(scene, scene.X_WC_goal)[0]
    detect, norm = make_detector("sift", 1000)
    small_goal = cv2.resize(goal, None, fx=0.5, fy=0.5, interpolation=cv2.INTER_AREA)
    pose = estimate_pose(start, detect, detect(small_goal), norm, k, scale=0.5)
    truth = np.linalg.inv(scene.X_WC_initial) @ scene.X_WC_goal
    assert pose is not None and pose.inliers >= 20
    T = np.eye(4)
    T[:3, :3] = pose.rotation
    assert pose_error(T, truth)[1] < 2.0  # degrees
    direction = truth[:3, 3] / np.linalg.norm(truth[:3, 3])
    assert np.degrees(np.arccos(np.clip(pose.direction @ direction, -1, 1))) < 8.0

def _law(scene, front_end="sift-async"):
    from drake_rtvs import ServoOptions, render_at
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.scenes.scene_builder import intrinsics
    options = ServoOptions(front_end=front_end)
    goal = render_at(scene, scene.X_WC_goal)[0]
    return make_law("dfvs", intrinsics(scene), goal, options.step_scale, options.law_options())

def test_the_law_uses_each_estimate_a_fixed_number_of_steps_later_and_copies():
    from drake_rtvs import load_scene, render_at
    from drake_rtvs.se3 import apply_twist

    scene = load_scene("lounge")
    law = _law(scene)
    X = scene.X_WC_initial
    outputs, images = [], []
    for _ in range(8):
        image = render_at(scene, X)[0]
        v, info = law(image)
        outputs.append(v)
        images.append(image)
        X = apply_twist(X, v * law.step_scale, 1.0)
        if len(outputs) == 4:
            twin = copy.deepcopy(law)  # mid-run, with an estimate pending
            assert twin._pending is not None and twin._pool is None
    assert law.phase == "coarse" and info["t_flow"] > 0
    # the copy, fed the same images, commands the same velocities as the original did
    for image, v in zip(images[4:], outputs[4:]):
        np.testing.assert_array_equal(twin(image)[0], v)
    # and a fresh law on the same images, the same run
    again = _law(scene)
    for image, v in zip(images, outputs):
        np.testing.assert_array_equal(again(image)[0], v)

def test_async_servo_runs_are_repeatable():
    from drake_rtvs import ServoOptions, load_scene, run_servo

    scene = load_scene("gallery_easy")
    runs = [run_servo(scene, ServoOptions(controller="dfvs", max_steps=60)) for _ in range(2)]
    np.testing.assert_array_equal(runs[0].X_WC, runs[1].X_WC)
    assert runs[0].meta["options"]["front_end"] == "sift-async"

def test_the_depth_in_the_worker_is_the_step_depth_one_step_late():
    """``depth_in_worker``: the flow depth a step uses is the one the in-step law computed at
    the step before (the same images, the same commanded steps), whatever the thread's timing;
    the worker's time is reported, and a copy made with a depth job pending carries it."""
    import dataclasses

    from drake_rtvs import ServoOptions, load_scene, render_at
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.scenes.scene_builder import intrinsics
    from drake_rtvs.se3 import apply_twist
    scene = load_scene("lounge")
    options = ServoOptions(front_end="flow")
    goal = render_at(scene, scene.X_WC_goal)[0]
    def law(in_worker):
        law_options = dataclasses.replace(options.law_options(), depth_in_worker=in_worker)
        return make_law("rtvs", intrinsics(scene), goal, options.step_scale, law_options)
    in_step, in_worker = law(False), law(True)
    step = np.r_[0.004, -0.002, 0.003, 0.002, 0.001, -0.003]  # m and rad per step
    X, depths, worker_seconds, images = scene.X_WC_initial, [], [], []
    for k in range(7):
        image = render_at(scene, X)[0]
        images.append(image)
        in_step(image)
        _, info = in_worker(image)
        depths.append((in_step.last_inverse_depth.copy(), in_worker.last_inverse_depth.copy()))
        worker_seconds.append(info["t_worker"])
        in_step.last_step = in_worker.last_step = step.copy()  # the same motion for both
        if k == 4:
            twin = copy.deepcopy(in_worker)  # a depth job pending
            pipeline = twin._depth_pipeline
            assert len(pipeline._jobs) == 1 and pipeline._executor is None
        X = apply_twist(X, step, 1.0)
    for k in range(1, 7):
        np.testing.assert_allclose(depths[k][1], depths[k - 1][0], rtol=1e-12)
    assert not np.allclose(depths[3][0], depths[2][0])  # the depth does change step by step
    assert worker_seconds[0] == 0.0 and min(worker_seconds[3:]) > 0.0
    for k in (5, 6):  # the copy, fed the same images, uses the same depths
        twin(images[k])
        twin.last_step = step.copy()
        np.testing.assert_array_equal(twin.last_inverse_depth, depths[k][1])
    in_worker.wait_for_worker()  # (the simulated loop's call before the next image renders)
    assert all(job.done() for job in in_worker._depth_pipeline._jobs)

def test_one_flow_function_is_safe_from_several_threads():
    """A law's copies share its flow function, and their depth workers may call it at once:
    concurrent calls give the flows a lone call gives."""
    from concurrent.futures import ThreadPoolExecutor

    from drake_rtvs.perception.flow import make_flow

    rng = np.random.default_rng(0)
    first = rng.integers(0, 256, (240, 320, 3), dtype=np.uint8)
    first = cv2.GaussianBlur(first, (0, 0), 3.0)
    second = np.roll(first, (2, 3), axis=(0, 1))
    flow = make_flow("dis")
    alone = flow(first, second)
    with ThreadPoolExecutor(4) as pool:
        flows = list(pool.map(lambda _: flow(first, second), range(32)))
    for other in flows:
        np.testing.assert_array_equal(other, alone)


def test_one_detector_is_safe_from_several_threads():
    """The coarse front end's detector, shared like the flow: concurrent calls find the
    features a lone call finds."""
    from concurrent.futures import ThreadPoolExecutor

    rng = np.random.default_rng(1)
    image = cv2.GaussianBlur(rng.integers(0, 256, (240, 320, 3), dtype=np.uint8), (0, 0), 2.0)
    detect, _ = make_detector("sift")
    alone = detect(image)
    with ThreadPoolExecutor(4) as pool:
        found = list(pool.map(lambda _: detect(image), range(16)))
    for other in found:
        np.testing.assert_array_equal(other.points, alone.points)
        np.testing.assert_array_equal(other.descriptors, alone.descriptors)
