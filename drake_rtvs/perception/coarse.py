"""Large-displacement front end: the relative pose to the goal from sparse feature matches.

Dense flow (DIS) only reaches image motions of a fraction of the image; beyond that the flow, and
every law on it, is wrong. Sparse features (SIFT or ORB, OpenCV main) match across any
displacement; the essential matrix of the matches (``findEssentialMat`` + ``recoverPose``) gives
the rotation to the goal and the direction of its position, and the matches triangulated with a
unit baseline give depths in units of the (unknown) distance to the goal. With metric depths of
the same pixels (the two-view flow depth of the executed steps) the distance follows as the
median ratio: a coarse pose-based (2.5-D) step, handed over to the dense-flow law once the image
motion is within the flow's reach.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from drake_rtvs.perception.flow import grey, per_thread
from drake_rtvs.perception.interaction import Intrinsics

#: SIFT's contrast threshold (OpenCV's default): a keypoint's extremum of the difference of
#: Gaussians must exceed it (intensities in [0, 1], divided by the layers per octave).
CONTRAST_THRESHOLD = 0.04
#: Detectors by front-end name (``*-coarse``), made from (features, contrast threshold; SIFT
#: only), and the norm their descriptors are matched with.
DETECTORS = {"sift": (lambda n, c: cv2.SIFT_create(n, contrastThreshold=c), cv2.NORM_L2),
             "orb": (lambda n, c: cv2.ORB_create(n), cv2.NORM_HAMMING)}


@dataclass(frozen=True)
class Features:
    points: np.ndarray  # (N, 2) pixel coordinates (u, v)
    descriptors: np.ndarray | None
    #: Keypoints repeat within this distance (px; :func:`goal_features` of a goal at several
    #: blurs): the ratio test's second neighbour is the nearest one further from the first
    #: (0: the second nearest, Lowe's).
    repeat_px: float = 0.0
    #: (N,) the channel each keypoint was detected on (:func:`detection_channels`), matched
    #: only with the same channel's; None: one channel.
    channels: np.ndarray | None = None

    def of_channel(self, channel: int) -> Features:
        """The features detected on ``channel`` alone."""
        keep = self.channels == channel
        return Features(self.points[keep], None if self.descriptors is None
                        else self.descriptors[keep], self.repeat_px)


@dataclass(frozen=True)
class CoarsePose:
    """Goal relative to the current camera: ``rotation`` R_CG, ``direction`` the unit vector to
    the goal camera's position (current camera frame), ``unit_depths`` (M,) the inliers' depths
    in the current camera for a unit baseline, ``pixels`` (M, 2) their pixels in the current
    image, ``displacement_px`` the inliers' median image motion to the goal; ``matched`` every
    match it was solved from, (current, goal) pixels (N, 2) each."""

    rotation: np.ndarray
    direction: np.ndarray
    unit_depths: np.ndarray
    pixels: np.ndarray
    matches: int
    inliers: int
    displacement_px: float
    matched: tuple[np.ndarray, np.ndarray] | None = None


def _matrix(k: Intrinsics) -> np.ndarray:
    return np.array([[k.fx, 0.0, k.cx], [0.0, k.fy, k.cy], [0.0, 0.0, 1.0]])


#: Feature detection sees the grey image smoothed by this Gaussian (px) and its intensities
#: stretched from these percentiles to the full range: a dim, flat or noisy image keeps its
#: keypoints (SIFT's contrast threshold is absolute).
DETECTION_SMOOTHING = 1.0
STRETCH_PERCENTILES = (1.0, 99.0)


def stretched_grey(image: np.ndarray) -> np.ndarray:
    """The grey image detection sees (:data:`DETECTION_SMOOTHING`,
    :data:`STRETCH_PERCENTILES`)."""
    return _stretched(grey(image))


def opponent_colours(image: np.ndarray) -> list[np.ndarray]:
    """The two opponent colour channels of an RGB image, O1 = (R - G) / sqrt(2) and
    O2 = (R + G - 2 B) / sqrt(6), each as uint8 about 128 (van de Sande et al., "Evaluating
    color descriptors", 2010): brightness-free, where a hue edge of equal brightness (a colour
    wheel, a painted pattern) has no grey edge."""
    f = np.asarray(image[..., :3], np.float32)
    r, g, b = f[..., 0], f[..., 1], f[..., 2]
    return [np.clip(128.0 + o, 0, 255).astype(np.uint8)
            for o in ((r - g) / np.sqrt(2.0), (r + g - 2.0 * b) / np.sqrt(6.0))]


def detection_channels(image: np.ndarray, colour: bool = False) -> list[np.ndarray]:
    """The images detection sees: the stretched grey image (:func:`stretched_grey`), and with
    ``colour`` (an RGB image) its opponent colours (:func:`opponent_colours`), each stretched
    the same way."""
    channels = [stretched_grey(image)]
    if colour and image.ndim == 3:
        channels += [_stretched(c) for c in opponent_colours(image)]
    return channels


def _stretched(channel: np.ndarray) -> np.ndarray:
    g = cv2.GaussianBlur(channel, (0, 0), DETECTION_SMOOTHING)
    low, high = np.percentile(g[::4, ::4], STRETCH_PERCENTILES)
    shifted = cv2.subtract(g, np.full_like(g, int(low)))  # (saturates at 0)
    return cv2.convertScaleAbs(shifted, alpha=255.0 / max(float(high - low), 1.0))


#: With ``min_keypoints``, an image with fewer keypoints is detected again at the contrast
#: threshold over these factors, in turn, until it has enough (:func:`make_detector`).
CONTRAST_STEPS = (2.0, 4.0)


def make_detector(name: str, features: int = 1000,
                  contrast_threshold: float = CONTRAST_THRESHOLD, min_keypoints: int = 0,
                  colour: bool = False):
    """``detect(rgb) -> Features`` for a detector of :data:`DETECTORS`, and its norm. With
    ``min_keypoints`` > 0 (SIFT), an image on which fewer keypoints are found is detected again
    at lower contrast thresholds (:data:`CONTRAST_STEPS`) until one finds that many, the last
    one kept: a plain or low-contrast view keeps its weak keypoints, a textured one is detected
    once, as without it. With ``colour`` (SIFT), the opponent colour channels are detected too,
    up to ``features`` each (:func:`detection_channels`; matched channel by channel). (A
    closure: copies of a law share it, as they share the flow; OpenCV's detectors cannot be
    copied, nor called from two threads at once, so each thread that calls it has detectors of
    its own.)"""
    if not contrast_threshold > 0:
        raise ValueError(f"contrast_threshold must be > 0, got {contrast_threshold}")
    if min_keypoints < 0:
        raise ValueError(f"min_keypoints must be >= 0, got {min_keypoints}")
    factory, norm = DETECTORS[name]
    thresholds = [contrast_threshold] + ([contrast_threshold / f for f in CONTRAST_STEPS]
                                         if min_keypoints > 0 and name == "sift" else [])
    detectors = per_thread(lambda: [factory(features, c) for c in thresholds])

    def detect_one(prepared: np.ndarray) -> Features:
        for detector in detectors():
            keypoints, descriptors = detector.detectAndCompute(prepared, None)
            if len(keypoints) >= min_keypoints:
                break
        return Features(np.array([kp.pt for kp in keypoints], float).reshape(-1, 2),
                        descriptors)

    if not (colour and name == "sift"):
        return (lambda image: detect_one(stretched_grey(image))), norm

    def detect(image: np.ndarray) -> Features:
        found = [detect_one(c) for c in detection_channels(image, colour=True)]
        return _joined(found, 0.0, [np.full(len(f.points), i, np.int8)
                                    for i, f in enumerate(found)])

    return detect, norm


def _joined(features: list[Features], repeat_px: float,
            channels: list[np.ndarray] | None = None) -> Features:
    """Several detections' features as one (those without descriptors left out); channels:
    each detection's keypoints' channels (or each one's own)."""
    if channels is None:
        channels = [f.channels for f in features]
    kept = [(f, c) for f, c in zip(features, channels)
            if f.descriptors is not None and len(f.points)]
    if not kept:
        return Features(np.zeros((0, 2)), None, repeat_px)
    tagged = all(c is not None for _, c in kept)
    return Features(np.concatenate([f.points for f, _ in kept]),
                    np.concatenate([f.descriptors for f, _ in kept]), repeat_px,
                    np.concatenate([c for _, c in kept]) if tagged else None)


#: A goal detected at several blurs (:func:`goal_features`) repeats a keypoint within this
#: distance (px), and the ratio test looks this many neighbours deep for one further away.
REPEAT_PX = 3.0
REPEAT_NEIGHBOURS = 8


def goal_features(goal_image: np.ndarray, detect, blur_sigmas=()) -> Features:
    """The goal image's features, and with ``blur_sigmas`` (px) those of its copies blurred
    by Gaussians of these sigmas as well: the descriptors of a blurred or defocused current
    image lie nearer a blurred copy's than the sharp goal's. Matched with :func:`match`, the
    repeats of a keypoint do not fail each other's ratio test."""
    features = [detect(goal_image)] + [detect(cv2.GaussianBlur(goal_image, (0, 0), sigma))
                                       for sigma in blur_sigmas]
    if len(features) == 1:
        return features[0]
    return _joined(features, REPEAT_PX)


#: Lowe's ratio test: a match is kept when its nearest descriptor is nearer than this fraction
#: of the second nearest (0.8, Lowe's own: under blur, noise and a moved light, more matches
#: of a view get through; RANSAC removes the false ones the looser test admits).
MATCH_RATIO = 0.8


def match(current: Features, goal: Features, norm: int, ratio: float = MATCH_RATIO
          ) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixels (current, goal) by brute-force kNN with Lowe's ratio test (features of
    several channels: each channel's with its own)."""
    empty = np.zeros((0, 2))
    if current.channels is not None and goal.channels is not None:
        pairs = [match(current.of_channel(c), goal.of_channel(c), norm, ratio)
                 for c in np.unique(current.channels)]
        if not pairs:
            return empty, empty
        return np.concatenate([a for a, _ in pairs]), np.concatenate([b for _, b in pairs])
    if current.descriptors is None or goal.descriptors is None or len(goal.points) < 2 \
            or len(current.points) < 2:
        return empty, empty
    if goal.repeat_px > 0:
        return _match_repeated(current, goal, norm, ratio)
    pairs = cv2.BFMatcher(norm).knnMatch(current.descriptors, goal.descriptors, k=2)
    good = [p[0] for p in pairs if len(p) == 2 and p[0].distance < ratio * p[1].distance]
    if not good:
        return empty, empty
    return (current.points[[m.queryIdx for m in good]],
            goal.points[[m.trainIdx for m in good]])


def _match_repeated(current: Features, goal: Features, norm: int, ratio: float
                    ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`match` where the goal's keypoints repeat within ``goal.repeat_px``: the ratio
    test against the nearest descriptor of another place (none within
    :data:`REPEAT_NEIGHBOURS`: no match)."""
    k = min(REPEAT_NEIGHBOURS, len(goal.points))
    pairs = [p for p in cv2.BFMatcher(norm).knnMatch(current.descriptors, goal.descriptors,
                                                     k=k) if len(p) == k]
    if not pairs:
        return np.zeros((0, 2)), np.zeros((0, 2))
    train = np.array([[m.trainIdx for m in p] for p in pairs])
    distance = np.array([[m.distance for m in p] for p in pairs])
    query = np.array([p[0].queryIdx for p in pairs])
    apart = np.linalg.norm(goal.points[train] - goal.points[train[:, :1]], axis=2) \
        > goal.repeat_px
    second = np.where(apart.any(axis=1), distance[np.arange(len(train)), apart.argmax(axis=1)],
                      np.nan)
    good = distance[:, 0] < ratio * second  # (nan: no other place among the neighbours)
    return current.points[query[good]], goal.points[train[good, 0]]


#: The robust estimator of the essential matrix: MAGSAC++ (OpenCV's USAC), more accurate than
#: plain RANSAC on the same matches and faster.
ESSENTIAL_METHOD = cv2.USAC_MAGSAC


#: A view counts as planar when a homography explains at least this fraction of the essential
#: matrix's inliers (``planar_fraction`` of :func:`relative_pose`; the row ``rtvs-planar``).
PLANAR_FRACTION = 0.7
#: A carried pose that explains this fraction of the matches a new, disagreeing pose explains
#: is kept (``LawOptions.carried_support``; the row ``rtvs-carried-pose``).
CARRIED_SUPPORT = 0.8


def relative_pose(current_px: np.ndarray, goal_px: np.ndarray, k: Intrinsics,
                  min_inliers: int = 15, threshold_px: float = 1.0,
                  planar_fraction: float = 0.0) -> CoarsePose | None:
    """The goal's pose relative to the current camera from matched pixels, or None when fewer
    than ``min_inliers`` matches support an essential matrix. With ``planar_fraction`` > 0, a
    view where a homography explains at least that fraction of the essential matrix's inliers
    (a plane's matches, where the essential matrix's translation is ill-determined) takes the
    homography's pose instead (:func:`planar_pose`)."""
    if len(current_px) < max(min_inliers, 5):
        return None
    K = _matrix(k)
    try:
        E, mask = cv2.findEssentialMat(current_px, goal_px, K, ESSENTIAL_METHOD, 0.999,
                                       threshold_px)
        if E is None or E.shape != (3, 3):
            return None
        count, R, t, mask, points = cv2.recoverPose(
            E, current_px, goal_px, K, distanceThresh=1e3, mask=mask)
    except cv2.error:  # a degenerate sample (e.g. the 5-point solver's polynomial vanishes)
        return None
    inliers = mask.ravel() > 0
    if inliers.sum() < min_inliers:
        return None
    if planar_fraction > 0:
        planar = planar_pose(current_px, goal_px, k, threshold_px)
        if planar is not None and planar.inliers >= planar_fraction * inliers.sum():
            return planar
    X = points[:3, inliers] / points[3, inliers]
    # recoverPose: p_G = R p_C + t; the goal camera sits at -R^T t in the current frame.
    return _coarse_pose(R, t.ravel(), X[2], current_px, goal_px, inliers)


def _coarse_pose(R: np.ndarray, t: np.ndarray, unit_depths: np.ndarray,
                 current_px: np.ndarray, goal_px: np.ndarray,
                 inliers: np.ndarray) -> CoarsePose:
    """The pose of the goal camera for X_G = R X_C + t, its ``inliers`` (mask) with their
    unit-baseline depths."""
    direction = -R.T @ t
    displacement = float(np.median(np.linalg.norm(current_px[inliers] - goal_px[inliers],
                                                  axis=1)))
    return CoarsePose(rotation=R.T, direction=direction / np.linalg.norm(direction),
                      unit_depths=unit_depths, pixels=current_px[inliers],
                      matches=len(current_px), inliers=int(inliers.sum()),
                      displacement_px=displacement, matched=(current_px, goal_px))


def _goal_motion(rotation: np.ndarray, direction: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(R, t) with X_G = R X_C + t, |t| = 1, of a goal pose given as :class:`CoarsePose`'s
    ``rotation`` R_CG and ``direction`` (recoverPose's convention)."""
    R = np.asarray(rotation, float).T
    d = np.asarray(direction, float)
    return R, -R @ (d / max(float(np.linalg.norm(d)), 1e-12))


def sampson_px(rotation: np.ndarray, direction: np.ndarray, current_px: np.ndarray,
               goal_px: np.ndarray, k: Intrinsics) -> np.ndarray:
    """Each match's Sampson distance (px, (N,)) from the epipolar geometry of a goal pose:
    ``rotation`` R_CG and the unit ``direction`` to the goal camera (current camera frame), as
    :class:`CoarsePose`'s. Scale-free: only the direction of the translation counts."""
    R, t = _goal_motion(rotation, direction)
    E = np.cross(np.eye(3), t) @ R  # [t]x R
    Kinv = np.linalg.inv(_matrix(k))
    x_c = np.c_[current_px, np.ones(len(current_px))] @ Kinv.T
    x_g = np.c_[goal_px, np.ones(len(goal_px))] @ Kinv.T
    Ex, Etx = x_c @ E.T, x_g @ E
    residual = np.einsum("ij,ij->i", x_g, Ex)
    norm = Ex[:, 0] ** 2 + Ex[:, 1] ** 2 + Etx[:, 0] ** 2 + Etx[:, 1] ** 2
    return 0.5 * (k.fx + k.fy) * np.abs(residual) / np.sqrt(np.maximum(norm, 1e-24))


def pose_on_matches(rotation: np.ndarray, direction: np.ndarray, current_px: np.ndarray,
                    goal_px: np.ndarray, k: Intrinsics, threshold_px: float = 1.0,
                    min_inliers: int = 15) -> CoarsePose | None:
    """A given goal pose's geometry (``rotation`` R_CG, unit ``direction``) measured on matches
    it was not solved from: its inliers (Sampson distance within ``threshold_px``, in front of
    both cameras) triangulated with a unit baseline, as :func:`relative_pose`'s; None below
    ``min_inliers``. Two poses scored this way on the same matches compare their support."""
    current_px = np.asarray(current_px, float).reshape(-1, 2)
    goal_px = np.asarray(goal_px, float).reshape(-1, 2)
    if len(current_px) < min_inliers or not np.linalg.norm(direction) > 1e-9:
        return None
    R, t = _goal_motion(rotation, direction)
    K = _matrix(k)
    X = cv2.triangulatePoints(K @ np.c_[np.eye(3), np.zeros(3)], K @ np.c_[R, t],
                              current_px.T, goal_px.T)
    with np.errstate(divide="ignore", invalid="ignore"):
        X = X[:3] / X[3]
    in_front = (X[2] > 0) & ((R @ X)[2] + t[2] > 0)
    inliers = (sampson_px(rotation, direction, current_px, goal_px, k) <= threshold_px) \
        & in_front
    if inliers.sum() < min_inliers:
        return None
    return _coarse_pose(R, t, X[2, inliers], current_px, goal_px, inliers)


def planar_pose(current_px: np.ndarray, goal_px: np.ndarray, k: Intrinsics,
                threshold_px: float = 1.0, min_inliers: int = 15) -> CoarsePose | None:
    """The goal's pose from a homography of the matched pixels (the matches of one plane), or
    None. Of the homography's decompositions that put its inliers in front of both cameras,
    the one whose plane faces the current camera most squarely is taken (two remain for a
    plane, and a view of a wall is taken nearly face on); ``unit_depths`` are for a unit
    baseline, as :func:`relative_pose`'s."""
    if len(current_px) < max(min_inliers, 4):
        return None
    K = _matrix(k)
    H, mask = cv2.findHomography(current_px, goal_px, ESSENTIAL_METHOD, threshold_px)
    if H is None:
        return None
    inliers = mask.ravel() > 0
    if inliers.sum() < min_inliers:
        return None
    rays = np.c_[current_px[inliers], np.ones(inliers.sum())] @ np.linalg.inv(K).T
    best = None
    for R, t, n in zip(*cv2.decomposeHomographyMat(H, K)[1:]):
        # the plane n . X = 1 in the current camera; X_G = R X + t (t in plane distances)
        t, n = t.ravel(), n.ravel()
        with np.errstate(divide="ignore"):
            depths = 1.0 / (rays @ n)
        in_goal = (R @ (depths[:, None] * rays).T).T + t
        if np.mean(depths > 0) < 0.9 or np.mean(in_goal[:, 2] > 0) < 0.9 \
                or not np.linalg.norm(t) > 1e-9:
            continue
        if best is None or abs(n[2]) > abs(best[2][2]):
            best = (R, t, n, depths)
    if best is None:
        return None
    R, t, _, depths = best
    return _coarse_pose(R, t, depths / float(np.linalg.norm(t)), current_px, goal_px, inliers)


def goal_distance(pose: CoarsePose, metric_depth_at) -> float:
    """Distance (m) to the goal: the median of metric over unit-baseline depths of the inliers,
    ``metric_depth_at(pixels) -> (M,)`` giving metric depths (m) at current-image pixels."""
    metric = np.asarray(metric_depth_at(pose.pixels), float)
    ok = (pose.unit_depths > 1e-6) & np.isfinite(metric) & (metric > 0)
    if not np.any(ok):
        return 0.0
    return float(np.median(metric[ok] / pose.unit_depths[ok]))


def rotation_vector(R: np.ndarray) -> np.ndarray:
    """The axis-angle vector (rad) of a rotation matrix."""
    return cv2.Rodrigues(np.asarray(R, float))[0].ravel()


def pose_motion_px(pose: CoarsePose, distance: float, depth: float, focal: float) -> float:
    """A bound on the image motion (px) the pose to the goal causes: its rotation angle plus its
    translation over the scene's ``depth`` (m), times the focal length (px). Unlike the matches'
    displacement it does not cancel where a translation and a rotation move the image alike."""
    angle = float(np.linalg.norm(rotation_vector(pose.rotation)))
    return focal * (angle + distance / max(depth, 1e-6))


def coarse_step(pose: CoarsePose, distance: float, gain: float) -> np.ndarray:
    """The camera step (m, rad; camera frame) that covers ``gain`` of the way to the goal:
    translation along the goal's direction, rotation toward its orientation (pose-based, so
    both vanish together at the goal)."""
    return gain * np.r_[distance * pose.direction, rotation_vector(pose.rotation)]


@dataclass(frozen=True)
class CoarseEstimate:
    """The goal camera's pose in the current camera frame, T_CG (4x4, metric), and the scene's
    median depth (m) where it was measured: a coarse pose carried from image to image by the
    camera motion commanded in between (:meth:`moved`)."""

    T_CG: np.ndarray
    depth: float

    @classmethod
    def from_pose(cls, pose: CoarsePose, distance: float, depth: float) -> CoarseEstimate:
        T = np.eye(4)
        T[:3, :3] = pose.rotation
        T[:3, 3] = distance * pose.direction
        return cls(T, depth)

    def moved(self, step: np.ndarray) -> CoarseEstimate:
        """The estimate after the camera moved by ``step`` (m, rad; its own frame):
        T_C'G = exp(step)^-1 T_CG."""
        from drake_rtvs.se3 import se3_exp

        return CoarseEstimate(np.linalg.inv(se3_exp(np.asarray(step, float))) @ self.T_CG,
                              self.depth)

    def motion_px(self, focal: float) -> float:
        """A bound on the image motion (px) to the goal: rotation angle plus distance over the
        scene depth, times the focal length (as :func:`pose_motion_px`)."""
        angle = float(np.linalg.norm(rotation_vector(self.T_CG[:3, :3])))
        return focal * (angle + float(np.linalg.norm(self.T_CG[:3, 3])) / max(self.depth, 1e-6))

    def disagreement_px(self, other: CoarseEstimate, focal: float) -> float:
        """The image motion (px) between this goal pose and ``other``'s, bounded as
        :meth:`motion_px` (rotation angle plus distance over the scene depth)."""
        T = np.linalg.solve(self.T_CG, other.T_CG)
        return CoarseEstimate(T, self.depth).motion_px(focal)

    def step(self, gain: float) -> np.ndarray:
        """The camera step covering ``gain`` of the way to the goal (as :func:`coarse_step`)."""
        return gain * np.r_[self.T_CG[:3, 3], rotation_vector(self.T_CG[:3, :3])]


def matched_pixels(image: np.ndarray, detect, goal_features: Features, norm: int,
                   scale: float = 1.0, ratio: float = MATCH_RATIO
                   ) -> tuple[np.ndarray, np.ndarray]:
    """Matched pixels (current, goal) in full-resolution pixels: features of ``image`` detected
    at ``scale`` of its resolution (``goal_features`` detected at the same scale), matched with
    Lowe's ``ratio``."""
    small = image if scale == 1.0 else cv2.resize(image, None, fx=scale, fy=scale,
                                                  interpolation=cv2.INTER_AREA)
    current_px, goal_px = match(detect(small), goal_features, norm, ratio)
    # (pixel centres at integers at both resolutions)
    return (current_px + 0.5) / scale - 0.5, (goal_px + 0.5) / scale - 0.5


def estimate_pose(image: np.ndarray, detect, goal_features: Features, norm: int,
                  k: Intrinsics, scale: float = 1.0, ratio: float = MATCH_RATIO,
                  planar_fraction: float = 0.0) -> CoarsePose | None:
    """The coarse pose of the goal from ``image``: its matches (:func:`matched_pixels`) and the
    essential matrix (or a plane's homography: ``planar_fraction``, :func:`relative_pose`)
    solved in full-resolution pixels. Safe to run in a worker thread (OpenCV releases the
    GIL)."""
    return relative_pose(*matched_pixels(image, detect, goal_features, norm, scale, ratio), k,
                         planar_fraction=planar_fraction)


@dataclass(frozen=True)
class MatchPool:
    """The matches to the goal of several images taken from one camera pose (the camera held
    still), pooled: image noise, a moving occluder and drifting light let different matches
    through the ratio test in different images, and the pool solves them as one pair of views.
    One match per goal keypoint (the latest image's), so a keypoint matched in every image does
    not count as many inliers."""

    current: np.ndarray  # (N, 2) pixels in the current images
    goal: np.ndarray  # (N, 2) their goal keypoints' pixels
    images: int = 0

    @classmethod
    def empty(cls) -> MatchPool:
        return cls(np.zeros((0, 2)), np.zeros((0, 2)))

    def added(self, current_px: np.ndarray, goal_px: np.ndarray) -> MatchPool:
        """The pool with one more image's matches (pixels (M, 2) each)."""
        current = np.concatenate([np.asarray(current_px, float).reshape(-1, 2), self.current])
        goal = np.concatenate([np.asarray(goal_px, float).reshape(-1, 2), self.goal])
        _, first = np.unique(goal, axis=0, return_index=True)  # (the latest image comes first)
        keep = np.sort(first)
        return MatchPool(current[keep], goal[keep], self.images + 1)

    def pose(self, k: Intrinsics, planar_fraction: float = 0.0) -> CoarsePose | None:
        """The goal's pose from the pooled matches (:func:`relative_pose`)."""
        return relative_pose(self.current, self.goal, k, planar_fraction=planar_fraction)
