import numpy as np
import pytest
import torch

from drake_rtvs.control.dcem import DcemController, DcemOptions, FlowQuadratic, whitening
from drake_rtvs.perception.flow import make_flow
from drake_rtvs.perception.flow_depth import (
    AccumulatedInverseDepth,
    normalise,
    scale_aligned_mse,
    sigmoid_squash,
    two_view_inverse_depth,
)
from drake_rtvs.perception.interaction import Intrinsics, interaction_matrix, pixel_grid, project
from drake_rtvs.se3 import apply_twist, pose_error, pose_from_xyz_rpy, se3_exp

K = Intrinsics(512, 384, 255.3, 240.7, 250.1, 190.2)  # fx != fy and cx != cy on purpose


def _points(rng, n=40):
    rows = rng.uniform(0, K.height, n)
    cols = rng.uniform(0, K.width, n)
    Z = rng.uniform(0.8, 5.0, n)
    x, y = (cols - K.cx) / K.fx, (rows - K.cy) / K.fy
    return rows, cols, Z, np.stack([x * Z, y * Z, Z], axis=1)


def test_interaction_matrix_matches_finite_differences():
    rng = np.random.default_rng(0)
    rows, cols, Z, p_C = _points(rng)
    X_WC = pose_from_xyz_rpy([0.3, -0.2, 1.0], [-95, 3, -80])
    p_W = p_C @ X_WC[:3, :3].T + X_WC[:3, 3]
    L = interaction_matrix(K, rows, cols, 1.0 / Z)
    eps = 1e-6
    for axis in range(6):
        twist = np.zeros(6)
        twist[axis] = 1.0
        moved = project(apply_twist(X_WC, twist, eps), p_W, K)
        back = project(apply_twist(X_WC, twist, -eps), p_W, K)
        numeric = ((moved - back) / (2 * eps)).ravel()
        np.testing.assert_allclose(L[:, axis], numeric, rtol=1e-5, atol=1e-4)


def test_pixel_grid_has_stride_seven():
    rows, cols = pixel_grid(K, 7)
    assert rows.min() == 0 and cols.min() == 0 and np.all(np.diff(np.unique(cols)) == 7)
    assert len(rows) == len(range(0, 384, 7)) * len(range(0, 512, 7))


def test_se3_exp_composes_and_pose_error():
    twist = np.array([0.2, -0.1, 0.3, 0.4, -0.2, 0.1])
    np.testing.assert_allclose(se3_exp(twist) @ se3_exp(twist), se3_exp(2 * twist), atol=1e-12)
    X = pose_from_xyz_rpy([1, 2, 3], [10, 20, 30])
    Y = X @ se3_exp(np.array([0.1, 0, 0, 0, 0, np.deg2rad(5)]))
    t, r = pose_error(X, Y)
    assert t == pytest.approx(0.1, abs=1e-3) and r == pytest.approx(5.0, abs=1e-9)


def test_flow_depth_normalisation():
    assert sigmoid_squash(0.0) == 0.0 and sigmoid_squash(1e6) == pytest.approx(0.2)
    rho = np.array([0.3, 0.5, 0.5, 0.6, 25.0])  # one heavy outlier
    out = normalise(rho)
    assert np.median(out) == pytest.approx(np.median(rho))  # keeps the proxy's scale
    assert np.all(np.diff(out[np.argsort(rho)]) >= 0)  # monotone
    assert out.max() < 3 * np.median(rho)  # the outlier is bounded
    assert scale_aligned_mse(out, 1 / np.array([3, 2, 2, 1.7, 1.6])) < scale_aligned_mse(
        rho, 1 / np.array([3, 2, 2, 1.7, 1.6]))


def test_two_view_inverse_depth_recovers_truth():
    rng = np.random.default_rng(1)
    rows, cols, Z, p_C = _points(rng)
    step = np.array([0.05, -0.02, 0.03, 0.01, -0.02, 0.005])
    flow = (project(apply_twist(np.eye(4), step, 1.0), p_C, K) - project(np.eye(4), p_C, K))
    L1 = interaction_matrix(K, rows, cols, np.ones(len(rows)))
    rho = two_view_inverse_depth(flow.ravel(), L1, step, min_parallax_px=0.0)
    np.testing.assert_allclose(rho, 1 / Z, rtol=0.08)
    # no translation: no information; previous estimates are kept
    kept = two_view_inverse_depth(flow.ravel(), L1, np.r_[0, 0, 0, step[3:]], previous=1 / Z)
    np.testing.assert_allclose(kept, 1 / Z)


def test_accumulated_inverse_depth_averages_out_actuation_noise():
    """The commanded step is what the depth proxy knows; the executed one differs by noise. One
    large step then small steps as large as their noise (the end of an approach): the two-view
    estimate follows the last, mostly-noise step, the accumulated one stays near the truth."""
    rng = np.random.default_rng(3)
    rows, cols, Z, p_C = _points(rng, 200)
    L1 = interaction_matrix(K, rows, cols, np.ones(len(rows)))

    def flow_of(executed):
        return (project(apply_twist(np.eye(4), executed, 1.0), p_C, K)
                - project(np.eye(4), p_C, K)).ravel()

    commanded = [np.array([0.05, -0.02, 0.04, 0.01, -0.02, 0.005])]
    commanded += [np.array([0.004, 0.003, -0.004, 0.0, 0.0, 0.0])] * 6
    two_view = AccumulatedInverseDepth(memory=0.0, min_parallax_px=0.0)
    multi_view = AccumulatedInverseDepth(memory=0.05, min_parallax_px=0.0)
    for k, step in enumerate(commanded):
        executed = step + (0 if k == 0 else 0.004 * rng.standard_normal(6) * [1, 1, 1, 0, 0, 0])
        flow = flow_of(executed)
        rho_two = two_view.update(flow, L1, step)
        rho_multi = multi_view.update(flow, L1, step)
        if k == 0:  # one exact step: the same least-squares estimate
            np.testing.assert_allclose(rho_multi, rho_two)
            assert np.median(np.abs(rho_two * Z - 1)) < 0.05
    err_two = np.median(np.abs(rho_two * Z - 1))
    err_multi = np.median(np.abs(rho_multi * Z - 1))
    assert err_multi < 0.35 * err_two, (err_multi, err_two)
    assert err_multi < 0.3
    # memory 0 is the two-view proxy exactly
    np.testing.assert_array_equal(
        AccumulatedInverseDepth(0.0).update(flow, L1, commanded[-1]),
        two_view_inverse_depth(flow, L1, commanded[-1]))
    with pytest.raises(ValueError, match="memory"):
        AccumulatedInverseDepth(-1.0)


def test_dcem_moves_mu_and_sigma_and_solves_flow():
    torch.set_num_threads(1)
    rng = np.random.default_rng(2)
    rows, cols, Z, _ = _points(rng, 200)
    L = interaction_matrix(K, rows, cols, 1 / Z) * 0.05
    v_true = np.array([0.3, -0.2, 0.4, 0.1, -0.1, 0.05])
    target = 10 * L @ v_true
    controller = DcemController(DcemOptions(seed=0))
    mu0, sigma0 = controller.mu.copy(), controller.sigma.copy()
    v, _ = controller.step(L, target)
    assert np.any(controller.mu != mu0) and np.any(controller.sigma != sigma0)
    assert np.all(controller.sigma >= controller.options.sigma_min)
    for _ in range(400):
        v, loss = controller.step(L, target)
    np.testing.assert_allclose(v, v_true, atol=0.02)
    # the quadratic form equals the direct flow loss
    q = FlowQuadratic(L, target)
    direct = np.mean((10 * L @ v - target) ** 2)
    assert float(q(torch.tensor(v[None], dtype=torch.float32), 10.0)[0]) == pytest.approx(
        direct, rel=1e-3, abs=1e-3)


def test_whitening_equalises_the_flow_loss_modes():
    rng = np.random.default_rng(4)
    U, _ = np.linalg.qr(rng.standard_normal((6, 6)))
    A = (U * np.array([1e-5, 1e-3, 0.1, 1.0, 2.0, 5.0])) @ U.T
    P = whitening(A, max_gain=100.0)
    np.testing.assert_allclose(P, P.T, atol=1e-12)
    eigenvalues = np.linalg.eigvalsh(P @ A @ P)
    # every mode at the strongest one's curvature, except the one below 5 / 100^2, lifted that far
    np.testing.assert_allclose(eigenvalues, [1e-5 * 5 / 5e-4, 5, 5, 5, 5, 5], rtol=1e-6)


def test_preconditioned_dcem_corrects_a_weak_mode_sooner():
    """A translation the flow barely tells from a rotation (a far, nearly planar scene): plain
    DCEM's one Adam step a period corrects that mode slowly, the whitened one at the rate of the
    others; both aim at the same least-squares velocity."""
    torch.set_num_threads(1)
    rng = np.random.default_rng(5)
    rows, cols, _, _ = _points(rng, 200)
    L = interaction_matrix(K, rows, cols, np.full(len(rows), 1 / 20.0)) * 0.05
    v_true = np.array([0.3, -0.2, 0.1, 0.05, 0.1, 0.05])
    target = 10 * L @ v_true
    errors = {}
    for precondition in (False, True):
        controller = DcemController(DcemOptions(seed=0, precondition=precondition))
        for _ in range(150):
            v, _ = controller.step(L, target)
        errors[precondition] = float(np.linalg.norm(v - v_true))
    assert errors[True] < 0.02 < errors[False], errors


def test_numpy_mlp_matches_torch_autograd_and_adam():
    from drake_rtvs.control.dcem import DirectionNN, MlpAdam

    torch.manual_seed(5)
    module = DirectionNN().double()
    mlp = MlpAdam(module, 0.005)
    rng = np.random.default_rng(5)
    rows, cols, Z, _ = _points(rng, 50)
    loss_of = FlowQuadratic(interaction_matrix(K, rows, cols, 1 / Z) * 0.05, rng.normal(size=100))
    beta = rng.normal(size=(8, 6))
    v, activations = mlp.forward(beta)
    mlp.backward(activations, loss_of.gradient(v, 10.0) / 8)
    optimizer = torch.optim.Adam(module.parameters(), lr=0.005)
    v_torch = module(torch.tensor(beta))
    A, b = torch.tensor(loss_of.A_np), torch.tensor(loss_of.b_np)
    quad = torch.einsum("ni,ij,nj->n", v_torch, A, v_torch)
    ((100 * quad - 20 * v_torch @ b + loss_of.c) / loss_of.m).mean().backward()
    np.testing.assert_allclose(v, v_torch.detach().numpy(), rtol=1e-6, atol=1e-6)
    def flat(of):
        return np.concatenate([np.r_[of(m.weight).ravel(), of(m.bias).ravel()]
                               for m in module.net if isinstance(m, torch.nn.Linear)])

    np.testing.assert_allclose(mlp.grad, flat(lambda p: p.grad.numpy()), rtol=1e-6, atol=1e-9)
    optimizer.step()
    mlp.adam_step()
    np.testing.assert_allclose(mlp.theta, flat(lambda p: p.detach().numpy()), rtol=1e-6,
                               atol=1e-9)


def test_flow_plugins():
    a = np.zeros((64, 80, 3), np.uint8)
    a[20:40, 20:40] = 255
    b = np.roll(a, 3, axis=1)
    for name in ("dis", "farneback"):
        flow = make_flow(name)(a, b)
        assert flow.shape == (64, 80, 2)
    custom = make_flow("drake_rtvs.perception.flow:_farneback")
    assert callable(custom)
    with pytest.raises(ValueError, match="unknown flow"):
        make_flow("flownet")


def test_the_light_dis_refines_less_and_recovers_the_same_shift():
    """``dis-light``: fewer variational refinement iterations give another flow, within a
    tenth of a pixel of the full one on a textured image shifted by (2, 3) px."""
    import cv2

    rng = np.random.default_rng(0)
    a = cv2.GaussianBlur(rng.integers(0, 256, (192, 256, 3), dtype=np.uint8), (0, 0), 2.0)
    b = np.roll(a, (2, 3), axis=(0, 1))  # a(p) = b(p + (3, 2)) in (u, v)
    full, light = make_flow("dis")(a, b), make_flow("dis-light")(a, b)
    inner = (slice(16, -16), slice(16, -16))
    assert not np.array_equal(full, light)
    assert np.median(np.abs(light[inner] - full[inner])) < 0.1
    np.testing.assert_allclose(np.median(light[inner].reshape(-1, 2), axis=0), [3.0, 2.0],
                               atol=0.1)


def test_coarse_pose_from_matches():
    from drake_rtvs.perception.coarse import coarse_step, goal_distance, relative_pose

    rng = np.random.default_rng(3)
    rows, cols, Z, p_C = _points(rng, 150)
    X_CG = pose_from_xyz_rpy([0.6, -0.3, 0.9], [8, -15, 5])  # the goal camera, current frame
    current, goal = project(np.eye(4), p_C, K), project(X_CG, p_C, K)
    pose = relative_pose(current, goal, K, threshold_px=0.5)
    assert pose is not None and pose.inliers > 140
    np.testing.assert_allclose(pose.rotation, X_CG[:3, :3], atol=1e-3)
    distance = np.linalg.norm(X_CG[:3, 3])
    np.testing.assert_allclose(pose.direction, X_CG[:3, 3] / distance, atol=1e-3)
    depth = dict(zip(map(tuple, np.round(current, 6)), Z))
    d = goal_distance(pose, lambda px: np.array([depth[tuple(p)] for p in np.round(px, 6)]))
    assert d == pytest.approx(distance, rel=1e-3)
    step = coarse_step(pose, d, 1.0)  # the whole way: the goal's translation and rotation vector
    np.testing.assert_allclose(step[:3], X_CG[:3, 3], atol=1e-3)
    np.testing.assert_allclose(se3_exp(np.r_[0, 0, 0, step[3:]])[:3, :3], X_CG[:3, :3], atol=1e-3)
    assert relative_pose(current[:10], goal[:10], K) is None  # too few matches


def test_a_planar_view_takes_the_pose_of_its_homography():
    from drake_rtvs.perception.coarse import PLANAR_FRACTION, planar_pose, relative_pose

    rng = np.random.default_rng(4)
    rows, cols = rng.uniform(0, K.height, 200), rng.uniform(0, K.width, 200)
    x, y = (cols - K.cx) / K.fx, (rows - K.cy) / K.fy
    Z = 2.5 / (1.0 + 0.2 * x - 0.1 * y)  # a wall seen a little obliquely
    p_C = np.stack([x * Z, y * Z, Z], axis=1)
    X_CG = pose_from_xyz_rpy([0.5, -0.2, 0.8], [6, -12, 4])
    current, goal = project(np.eye(4), p_C, K), project(X_CG, p_C, K)
    goal = goal + rng.normal(0.0, 0.3, goal.shape)  # keypoints a third of a pixel off
    pose = planar_pose(current, goal, K)
    assert pose is not None and pose.inliers > 180
    direction = X_CG[:3, 3] / np.linalg.norm(X_CG[:3, 3])
    assert np.degrees(np.arccos(pose.direction @ direction)) < 3.0
    R = pose.rotation @ X_CG[:3, :3].T
    assert np.degrees(np.arccos(np.clip((np.trace(R) - 1) / 2, -1, 1))) < 1.0
    # unit-baseline depths: the plane's depths over the distance between the cameras
    np.testing.assert_allclose(np.median(pose.unit_depths),
                               np.median(Z) / np.linalg.norm(X_CG[:3, 3]), rtol=0.05)
    planar = relative_pose(current, goal, K, planar_fraction=PLANAR_FRACTION)
    np.testing.assert_array_equal(planar.direction, pose.direction)
    # a scene in depth: no homography explains it, the essential matrix's pose stands
    _, _, _, q_C = _points(rng, 150)
    current, goal = project(np.eye(4), q_C, K), project(X_CG, q_C, K)
    general = relative_pose(current, goal, K, threshold_px=0.5, planar_fraction=PLANAR_FRACTION)
    plain = relative_pose(current, goal, K, threshold_px=0.5)
    np.testing.assert_array_equal(general.direction, plain.direction)
    assert planar_pose(current[:3], goal[:3], K) is None  # too few matches
    from drake_rtvs import ServoOptions

    with pytest.raises(ValueError, match="planar_fraction"):
        ServoOptions(planar_fraction=1.5)


def _twins(rng):
    """Matches of a wall seen from two cameras, and both of their homography's poses that put
    the wall in front of both cameras: the true one first, then its twin."""
    import cv2

    from drake_rtvs.perception.coarse import pose_on_matches

    rows, cols = rng.uniform(0, K.height, 200), rng.uniform(0, K.width, 200)
    x, y = (cols - K.cx) / K.fx, (rows - K.cy) / K.fy
    Z = 2.5 / (1.0 + 0.2 * x - 0.1 * y)
    p_C = np.stack([x * Z, y * Z, Z], axis=1)
    X_CG = pose_from_xyz_rpy([0.5, -0.2, 0.8], [6, -12, 4])
    current, goal = project(np.eye(4), p_C, K), project(X_CG, p_C, K)
    Kmat = np.array([[K.fx, 0, K.cx], [0, K.fy, K.cy], [0, 0, 1.0]])
    H, _ = cv2.findHomography(current, goal, 0)
    poses = []
    for R, t in zip(*cv2.decomposeHomographyMat(H, Kmat)[1:3]):
        direction = -R.T @ t.ravel()
        direction = direction / np.linalg.norm(direction)
        if pose_on_matches(R.T, direction, current, goal, K) is not None:  # (in front)
            poses.append((R.T, direction))
    assert len(poses) == 2
    truth = X_CG[:3, 3] / np.linalg.norm(X_CG[:3, 3])
    poses.sort(key=lambda pose: -pose[1] @ truth)
    return current, goal, X_CG, poses


def test_a_pose_is_scored_on_matches_it_was_not_solved_from():
    from drake_rtvs.perception.coarse import goal_distance, pose_on_matches, sampson_px

    rng = np.random.default_rng(5)
    _, _, Z, p_C = _points(rng, 150)
    X_CG = pose_from_xyz_rpy([0.6, -0.3, 0.9], [8, -15, 5])
    current, goal = project(np.eye(4), p_C, K), project(X_CG, p_C, K)
    distance = np.linalg.norm(X_CG[:3, 3])
    direction = X_CG[:3, 3] / distance
    assert np.max(sampson_px(X_CG[:3, :3], direction, current, goal, K)) < 1e-6
    pose = pose_on_matches(X_CG[:3, :3], direction, current, goal, K)
    in_front = int(np.sum((p_C - X_CG[:3, 3]) @ X_CG[:3, :3][:, 2] > 0))  # of the goal camera
    assert 140 < in_front == pose.inliers and len(pose.matched[0]) == 150
    depth = dict(zip(map(tuple, np.round(current, 6)), Z))
    d = goal_distance(pose, lambda px: np.array([depth[tuple(p)] for p in np.round(px, 6)]))
    assert d == pytest.approx(distance, rel=1e-6)  # the scale, measured on these matches
    # a direction 20 degrees off explains few of a scene in depth
    off = se3_exp(np.r_[0, 0, 0, 0, np.radians(20), 0])[:3, :3] @ direction
    wrong = pose_on_matches(X_CG[:3, :3], off, current, goal, K)
    assert wrong is None or wrong.inliers < 30
    assert pose_on_matches(X_CG[:3, :3], np.zeros(3), current, goal, K) is None
    # a plane: the homography's twin explains every match as well as the truth does
    current, goal, _, ((R_true, d_true), (R_twin, d_twin)) = _twins(rng)
    assert np.degrees(np.arccos(d_true @ d_twin)) > 10
    true_pose = pose_on_matches(R_true, d_true, current, goal, K)
    twin_pose = pose_on_matches(R_twin, d_twin, current, goal, K)
    assert true_pose.inliers == twin_pose.inliers == 200


def test_a_twin_pose_does_not_outvote_the_carried_one_it_explains_no_better():
    """``carried_support``: a new coarse pose (the plane's twin solution) that disagrees with the
    carried estimate, on matches the carried pose explains as well, leaves the carried pose's
    rotation and direction; without it the twin is taken."""
    from drake_rtvs.control.laws import LawOptions, _PendingEstimate
    from drake_rtvs.control.registry import make_law
    from drake_rtvs.perception.coarse import CARRIED_SUPPORT, CoarseEstimate, pose_on_matches

    rng = np.random.default_rng(6)
    current, goal, X_CG, ((R_true, d_true), (R_twin, d_twin)) = _twins(rng)
    twin = pose_on_matches(R_twin, d_twin, current, goal, K)
    image = rng.integers(0, 256, (K.height, K.width, 3), dtype=np.uint8)
    results = {}
    for support in (0.0, CARRIED_SUPPORT):
        law = make_law("rtvs", K, image, np.full(6, 0.01),
                       LawOptions(carried_support=support))
        law._estimate = CoarseEstimate(X_CG, 2.5)
        pending = _PendingEstimate(None, 0, np.full(len(law.rows), 1 / 2.5), [], image)
        results[support] = law._checked_estimate(twin, pending).T_CG
    for support, expected in ((0.0, R_twin), (CARRIED_SUPPORT, R_true)):
        np.testing.assert_allclose(results[support][:3, :3], expected, atol=1e-6)
    kept = results[CARRIED_SUPPORT][:3, 3]
    np.testing.assert_allclose(kept / np.linalg.norm(kept), d_true, atol=1e-6)
    from drake_rtvs import ServoOptions

    with pytest.raises(ValueError, match="carried_support"):
        ServoOptions(carried_support=-0.1)


def test_line_minimum_vanishes_with_the_flow():
    rng = np.random.default_rng(4)
    rows, cols, Z, _ = _points(rng, 100)
    L = interaction_matrix(K, rows, cols, 1 / Z) * 0.05
    v_true = np.array([0.1, -0.05, 0.2, 0.01, 0.02, -0.01])
    direction = v_true + 0.02 * rng.normal(size=6)
    v = FlowQuadratic(L, 10 * L @ v_true).line_minimum(direction, 10.0)
    assert np.dot(v, v_true) > 0.9 * np.dot(v_true, v_true)
    np.testing.assert_array_equal(FlowQuadratic(L, 0 * v_true[:1].repeat(len(L))).line_minimum(
        direction, 10.0), 0.0)
    np.testing.assert_array_equal(FlowQuadratic(L, 10 * L @ v_true).line_minimum(
        -v_true, 10.0), 0.0)  # pointing away: no step


def test_settling_and_divergence_status():
    from drake_rtvs.perception.photometric import ServoStatus, run_status, settle_update

    reference, stall = np.nan, 0
    stalls = []
    for error in (900, 450, 420, 350, 340, 520, 330):
        reference, stall = settle_update(error, reference, stall)
        stalls.append(stall)
    assert stalls == [0, 0, 1, 0, 1, 2, 3]  # from the first crossing on, 10% gains reset it
    assert run_status(330, 9e3, 50, 100, stall=3, settle_steps=5) == ServoStatus.RUNNING
    assert run_status(330, 9e3, 50, 100, stall=5, settle_steps=5) == ServoStatus.CONVERGED
    assert run_status(330, 9e3, 50, 100) == ServoStatus.CONVERGED  # the thesis: first crossing
    assert run_status(4e3, 9e3, 50, 100, lost_steps=10) == ServoStatus.DIVERGED
    assert run_status(4e3, 9e3, 50, 100, motion=90.0, initial_motion=40.0) == ServoStatus.DIVERGED
    assert run_status(4e3, 9e3, 50, 100, motion=70.0, initial_motion=40.0) == ServoStatus.RUNNING
    assert run_status(4e3, 9e3, 101, 100) == ServoStatus.BUDGET


def test_divergence_is_judged_against_the_first_coarse_pose_once_one_comes():
    from drake_rtvs.perception.photometric import divergence_motion_reference as reference

    assert np.isnan(reference(np.nan, False, np.nan, False)[0])  # nothing measured yet
    assert reference(np.nan, False, 15.0, False) == (15.0, False)  # the dense flow's, first
    assert reference(15.0, False, 18.0, False) == (15.0, False)  # kept
    assert reference(15.0, False, 120.0, True) == (120.0, True)  # a pose's bound replaces it
    assert reference(120.0, True, 300.0, True) == (120.0, True)  # once
    assert reference(120.0, True, 10.0, False) == (120.0, True)
    assert reference(15.0, False, np.nan, True) == (15.0, False)  # (no motion measured)


def test_settled_image_motion_converges_and_a_stall_diverges():
    from drake_rtvs.perception.photometric import (
        DIVERGE_REASONS,
        ServoStatus,
        divergence_reason,
        progress_update,
        run_status,
    )

    # the photometric error floors above the threshold; the image motion settles below 0.5 px
    kwargs = dict(flow_converged_px=0.5, settle_steps=30)
    assert run_status(900, 9e3, 80, 3000, motion=0.3, motion_stall=29, **kwargs) \
        == ServoStatus.RUNNING
    assert run_status(900, 9e3, 80, 3000, motion=0.3, motion_stall=30, **kwargs) \
        == ServoStatus.CONVERGED
    assert run_status(900, 9e3, 80, 3000, motion=0.6, motion_stall=99, **kwargs) \
        == ServoStatus.RUNNING
    assert run_status(900, 9e3, 80, 3000, motion=0.3, motion_stall=99) == ServoStatus.RUNNING
    # progress: either measure 10% better than its best resets the count
    best_e, best_m, since = np.nan, np.nan, 0
    counts = []
    for error, motion in ((5e3, np.nan), (4.8e3, 30.0), (4.7e3, 29.0), (4.6e3, 26.0),
                          (4.0e3, 25.0), (3.9e3, 24.0)):
        best_e, best_m, since = progress_update(error, motion, best_e, best_m, since)
        counts.append(since)
    assert counts == [0, 0, 1, 0, 0, 1]
    assert best_e == 4.0e3 and best_m == 26.0
    stalled = dict(since_progress=250, stall_limit=250)
    assert divergence_reason(4e3, 9e3, 300, **stalled) == DIVERGE_REASONS.index("stalled")
    assert divergence_reason(4e3, 9e3, 300, since_progress=249, stall_limit=250) == 0
    assert divergence_reason(4e3, 9e3, 300, since_progress=10 ** 6) == 0  # no limit: never
    assert DIVERGE_REASONS[divergence_reason(2e4, 9e3, 300)] == "photometric error doubled"
    assert run_status(4e3, 9e3, 300, 3000, **stalled) == ServoStatus.DIVERGED


def test_dcem_copy_learns_on_its_own_parameters():
    import copy

    rng = np.random.default_rng(6)
    rows, cols, Z, _ = _points(rng, 100)
    L = interaction_matrix(K, rows, cols, 1 / Z) * 0.05
    original = DcemController(DcemOptions(seed=0))
    clone = copy.deepcopy(original)
    before = original.net.theta.copy()
    clone.step(L, 10 * L @ np.full(6, 0.1))
    np.testing.assert_array_equal(original.net.theta, before)
    W, _ = clone.net.layers[0]
    np.testing.assert_array_equal(W.ravel(), clone.net.theta[: W.size])
    assert np.any(clone.net.theta != before)


def _tracking_cosine(iterations: int, seed: int) -> float:
    """The mean cosine between DCEM's applied velocity and the least-squares one, over 100
    steps whose goal flow is moved at random each step, as actuation noise moves it near the
    goal (after 50 steps on a fixed flow)."""
    rng = np.random.default_rng(seed)
    rows, cols, Z, _ = _points(rng, 200)
    L = interaction_matrix(K, rows, cols, 1 / Z) * 0.05
    controller = DcemController(DcemOptions(seed=seed, precondition=True,
                                            iterations=iterations))
    v_true = rng.normal(0.0, 0.1, 6)
    cosines = []
    for k in range(150):
        if k >= 50:
            v_true = 0.5 * v_true + rng.normal(0.0, 0.05, 6)
        v, _ = controller.step(L, 10 * L @ v_true)
        if k >= 50:
            cosines.append(v @ v_true / (np.linalg.norm(v) * np.linalg.norm(v_true) + 1e-12))
    return float(np.mean(cosines))


def test_more_dcem_iterations_track_a_moving_goal_flow():
    torch.set_num_threads(1)
    for seed in (0, 1, 2):
        one, three = _tracking_cosine(1, seed), _tracking_cosine(3, seed)
        assert three > one + 0.05, (seed, one, three)  # measured: +0.14 to +0.21
    with pytest.raises(ValueError, match="iterations"):
        DcemController(DcemOptions(iterations=0))
