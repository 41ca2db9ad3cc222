"""Control laws: from the current image (and the goal image) to a camera twist.

Every law shares the same pieces (flow to the goal, a depth source, the interaction matrix on
the stride-7 grid) and returns a velocity in [-1, 1]^6, scaled to the twist by the loop.
``rtvs`` is the method (DirectionNN + DCEM); the baselines of the benchmark live beside it.

Against perturbed images (``perception.perturbations``) the shared pieces hold on by three
means, each a setting of :class:`LawOptions` that the thesis's row turns off: the flows compare
normalised images (``flow_input``), the grid points the interaction model cannot explain are
left out (``outlier_factor``), and the asynchronous coarse phase takes an estimate that
disagrees with the carried one only once a second agrees (``coarse_consistency``).
"""

from __future__ import annotations

import dataclasses
import time
from dataclasses import dataclass

import cv2
import numpy as np

from drake_rtvs.control.dcem import DcemController, DcemOptions, clamp_velocity
from drake_rtvs.perception import coarse
from drake_rtvs.perception.flow import FLOW_INPUTS, make_flow, normalised_grey
from drake_rtvs.perception.flow_depth import (
    DEPTH_MODES,
    AccumulatedInverseDepth,
    inverse_depth_from_image,
    normalise,
)
from drake_rtvs.perception.interaction import (
    Intrinsics,
    interaction_matrix,
    pixel_grid,
    sample_flow,
)
from drake_rtvs.se3 import se3_exp

#: Front ends of the flow laws: dense flow alone (the thesis), or a coarse pose-based phase on
#: sparse matches (SIFT or ORB) that hands over to the dense-flow law near the goal. ``*-coarse``
#: re-estimates the coarse pose from every full-resolution image, in the loop; ``*-async`` from
#: images at ``coarse_scale`` in a worker thread, each estimate applied ``coarse_latency`` steps
#: after its image, carried forward by the camera motion commanded since (so a run does not
#: depend on the thread's timing), and the dense phase's two flows computed side by side.
FRONT_ENDS = ("flow", "sift-coarse", "orb-coarse", "sift-async", "orb-async")


#: Coarse estimates failed in a row after which the asynchronous coarse phase hands over.
COARSE_FAILURES = 3


class _Resolved:
    """A finished job's result, as a copied law keeps a pending estimate (threads and futures
    cannot be copied)."""

    def __init__(self, value):
        self.value = value

    def result(self):
        return self.value


@dataclass
class _PendingEstimate:
    """A coarse pose being estimated: its job, the step it was started, the inverse depth at
    its image, the steps (m, rad) commanded since the image, the image, whether it is at full
    resolution (the retry of a failed half-resolution estimate, or a held-still image's; given
    twice the latency), and whether it is a held-still image's (its job returns the match pool
    and its pose)."""

    job: object
    step: int
    inverse_depth: np.ndarray
    moves: list
    image: np.ndarray
    full: bool = False
    held: bool = False


@dataclass
class LawOptions:
    depth: str = "flow-normalised"  # the method; "flow" (raw, no eq. 3.7) or "true" (oracle)
    flow: str = "dis"
    stride: int = 7
    dcem: DcemOptions | None = None
    seed: int = 0
    #: Inverse depth (1/m) assumed before the camera has moved (no two views yet).
    initial_inverse_depth: float = 0.5
    #: Flow depth over the recent steps, forgotten as the camera moves this fraction of the
    #: scene depth (:class:`AccumulatedInverseDepth`); 0: the last two images alone (the thesis).
    depth_memory: float = 0.0
    front_end: str = "sift-async"
    #: Coarse phase: the fraction of the way to the goal commanded per step (before the clamp).
    coarse_gain: float = 0.2
    #: Hand over to the dense-flow law once the matches' median motion is below this (px); back
    #: to the coarse phase when the dense flow's median exceeds twice it.
    handover_px: float = 20.0
    features: int = 1000
    #: ``*-async`` front ends: the resolution of the coarse phase's images (a fraction), and
    #: the steps between an image and the use of its estimate (the worker's time budget).
    coarse_scale: float = 0.5
    coarse_latency: int = 3
    #: ``*-async``: the dense phase re-estimates the coarse pose after this many steps without
    #: a 10% smaller image motion, and goes back to the coarse phase if the goal is far (0:
    #: never; only a dense-flow motion over twice the handover sends it back).
    coarse_recheck_steps: int = 50
    #: ``*-async``: a new coarse estimate that disagrees with the carried one by more than this
    #: fraction of its image motion (and by more than the handover motion) is held back until a
    #: second one agrees with it (two in a row outvote the carried one); a planar scene's twin
    #: solution of the essential matrix, say, never steers the camera (0: every estimate is
    #: taken).
    coarse_consistency: float = 0.25
    #: ``*-async``: a new coarse estimate that disagrees with the carried one (as
    #: ``coarse_consistency`` tells) is first tested on its own matches: where the carried
    #: pose explains at least this fraction of the matches the new pose explains (Sampson
    #: distance, :func:`~drake_rtvs.perception.coarse.pose_on_matches`), the matches are no
    #: evidence against it, and the carried pose's rotation and direction are kept, measured
    #: again on them (a scale from this image's depth): a twin solution of the essential
    #: matrix (a plane's) no longer outvotes the pose first seen best (0: the new estimate as
    #: it is).
    carried_support: float = 0.0
    #: ``*-async``: entering the coarse phase without a pose, the camera holds still for up to
    #: this many images (the entry image first), their full-resolution matches pooled in the
    #: worker (:class:`~drake_rtvs.perception.coarse.MatchPool`), before it hands over to the
    #: dense flow (1: the entry image alone).
    coarse_hold_images: int = 8
    #: Lowe's ratio of the coarse phase's feature matches (in (0, 1]; higher keeps more).
    match_ratio: float = coarse.MATCH_RATIO
    #: The goal's features also detected on its copies blurred by Gaussians of these sigmas
    #: (px at full resolution; :func:`~drake_rtvs.perception.coarse.goal_features`): a
    #: blurred or defocused image matches them (empty: the goal image alone).
    goal_blur_sigmas: tuple[float, ...] = ()
    #: SIFT's contrast threshold in the coarse phase's detection (lower keeps the weaker
    #: keypoints of a blurred, noisy or dim image).
    contrast_threshold: float = coarse.CONTRAST_THRESHOLD
    #: An image on which the coarse phase's SIFT finds fewer keypoints is detected again at
    #: lower contrast thresholds (:func:`~drake_rtvs.perception.coarse.make_detector`; 0: once).
    min_keypoints: int = 0
    #: The coarse phase's full-resolution matching (the entry hold's images, the retry of a
    #: failed half-resolution estimate, every image of the synchronous front end) also
    #: detects features on the opponent colour channels, matched channel by channel
    #: (:func:`~drake_rtvs.perception.coarse.detection_channels`): a hue pattern of little
    #: brightness contrast keeps its keypoints. The half-resolution estimates, on the loop's
    #: latency budget, stay grey (False: the grey image alone).
    colour_features: bool = False
    #: The images the dense flows compare (:data:`~drake_rtvs.perception.flow.FLOW_INPUTS`):
    #: "grey" (the RGB images as they are, the thesis) or "normalised" (robust to a changed
    #: brightness, shading, noise and blur; the flow function then gets grey images).
    flow_input: str = "grey"
    #: Grid points whose flow the interaction model cannot explain (a residual over this many
    #: times the median residual, after a least-squares fit of the camera motion) are left out
    #: of the law: an occluder, a reflection, a depth outlier (0: every point, the thesis).
    outlier_factor: float = 0.0
    #: The flow depth of each image (its flow from the previous image) computed in a worker
    #: thread while the next image comes, and used from the next step on: one step late, off
    #: the step's critical path (False: in the step, before the law, the thesis). The step
    #: waits for it, so a run does not depend on the thread's timing.
    depth_in_worker: bool = False
    #: The dense phase's check of each grid point's flow to the goal against its prediction
    #: from the last step (the last flow less the commanded step's image motion, ``L v``):
    #: points whose flow moved by more than this many times the median move are left out of
    #: the law this step. What the camera's motion explains agrees from step to step; an
    #: occluder's flow, a guess, jumps (0: every point, the thesis).
    consistency_factor: float = 0.0
    #: The coarse pose from a plane's homography where one explains at least this fraction of
    #: the essential matrix's inliers (:func:`~drake_rtvs.perception.coarse.relative_pose`;
    #: 0: the essential matrix always).
    planar_fraction: float = 0.0


def _as_is(image: np.ndarray) -> np.ndarray:
    return image


class DepthPipeline:
    """The flow depth computed in one worker thread (``LawOptions.depth_in_worker``), image by
    image and in order: each image's job is started once its step is done, and the jobs started
    so far are collected only when a step needs the depth, so a run does not depend on the
    thread's timing. ``update(previous, image, step)`` is the depth after ``step`` from the
    flow image ``previous`` to ``image`` (None: the last one stands); ``flow_image(image)``
    prepares an image the step did not prepare itself."""

    def __init__(self, update, flow_image):
        self._update, self._flow_image = update, flow_image
        self._executor = None
        self._jobs: list = []  # started, not yet collected, in order
        self._previous = None  # the last image's flow image, or the job that prepares it
        self._request = None  # (image, flow image or None, step): the job to start
        self.rho: np.ndarray | None = None  # the latest depth collected
        # the worker's seconds over the latest job collected (it stands until the next is)
        self.worker_seconds = 0.0

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_executor"] = None
        state["_jobs"] = [_Resolved(job.result()) for job in self._jobs]
        if hasattr(self._previous, "result"):
            state["_previous"] = _Resolved(self._previous.result())
        return state

    def request(self, image, flow_image, step) -> None:
        """This step's image (and its flow image, if the step prepared one) and the commanded
        step (m, rad) that led to it: its job starts at :meth:`start`."""
        self._request = (image, flow_image, None if step is None else np.array(step))

    def start(self) -> None:
        """Starts the requested job (after the step has sent its velocity)."""
        if self._request is None:
            return
        if self._executor is None:
            from concurrent.futures import ThreadPoolExecutor

            self._executor = ThreadPoolExecutor(1, thread_name_prefix="rtvs-depth")
        image, flow_image, step = self._request
        job = self._executor.submit(self._job, self._previous, image, flow_image, step)
        self._jobs.append(job)
        self._previous = flow_image if flow_image is not None else job
        self._request = None

    def _job(self, previous, image, flow_image, step):
        start = time.perf_counter()
        if flow_image is None:
            flow_image = self._flow_image(image)
        if hasattr(previous, "result"):  # (the job before, done: one thread, in order)
            previous = previous.result()[1]
        return self._update(previous, flow_image, step), flow_image, \
            time.perf_counter() - start

    def wait(self) -> None:
        """Waits until every job started so far is done (collects none)."""
        for job in self._jobs:
            job.result()

    def collect(self) -> np.ndarray | None:
        """Waits for every job started so far: the latest depth (None before any)."""
        for job in self._jobs:
            rho, _, self.worker_seconds = job.result()
            if rho is not None:
                self.rho = rho
        self._jobs = []
        return self.rho


def explained_points(L: np.ndarray, target: np.ndarray, factor: float,
                     floor_px: float = 0.5) -> tuple[np.ndarray, np.ndarray]:
    """The rows of ``L`` (2M, 6) and ``target`` (2M,) of the grid points whose flow the
    interaction model explains: after a least-squares fit of the motion (its 6 x 6 normal
    equations, a trace-relative ridge keeping them solvable), those whose residual is at most
    ``factor`` times the median residual (and at least ``floor_px``); every point when fewer
    than half would remain."""
    H = L.T @ L
    v = np.linalg.solve(H + 1e-9 * np.trace(H) * np.eye(L.shape[1]), L.T @ target)
    r = target - L @ v
    residual = np.hypot(r[0::2], r[1::2])
    keep = _most_or_every(residual <= max(factor * float(np.median(residual)), floor_px))
    rows = np.repeat(keep, 2)
    return L[rows], target[rows]


def _most_or_every(keep: np.ndarray) -> np.ndarray:
    """``keep`` (N,) when it keeps at least half of the points, every point otherwise."""
    return keep if keep.sum() >= 0.5 * len(keep) else np.ones(len(keep), bool)


def consistent_points(measured: np.ndarray, predicted: np.ndarray, factor: float,
                      floor_px: float = 0.5) -> np.ndarray:
    """The grid points (N,) whose ``measured`` flow (2N,) lies within ``factor`` times the
    median distance (and at least ``floor_px``) of its ``predicted`` flow (2N,); every point
    when fewer than half would remain, or where the prediction is not finite."""
    distance = np.hypot(*(measured - predicted).reshape(-1, 2).T)
    finite = np.isfinite(distance)
    if not finite.any():
        return np.ones(len(distance), bool)
    return _most_or_every(
        ~finite | (distance <= max(factor * float(np.median(distance[finite])), floor_px)))


def levenberg_marquardt_matrix(L: np.ndarray, mu: float) -> np.ndarray:
    """(H + mu diag(H))^-1 L^T with H = L^T L: the Levenberg-Marquardt law of DFVS and
    photometric servoing is v = gain times this times the error (a trace-relative ridge keeps
    it solvable when H is singular)."""
    H = L.T @ L
    damped = H + mu * np.diag(np.diag(H)) + 1e-9 * np.trace(H) * np.eye(L.shape[1])
    return np.linalg.solve(damped, L.T)


class _StepDepth:
    """A step's inverse depth, fetched when the step first needs it (the coarse phase may not:
    with the depth in the worker, the jobs are then left running), and the seconds the step
    spent on it (computing it, or waiting for the worker)."""

    def __init__(self, fetch, seconds: float = 0.0):
        self._fetch, self.seconds, self._rho = fetch, seconds, None

    def __call__(self) -> np.ndarray:
        if self._rho is None:
            start = time.perf_counter()
            self._rho = self._fetch()
            self.seconds += time.perf_counter() - start
        return self._rho


class FlowLaw:
    """Shared state of the flow-based laws: goal image, flow, previous image, grid."""

    name = "flow"

    def __init__(self, intrinsics: Intrinsics, goal_image: np.ndarray, step_scale: np.ndarray,
                 options: LawOptions | None = None):
        self.options = o = options or LawOptions()
        if o.depth not in DEPTH_MODES:
            raise ValueError(f"unknown depth mode {o.depth!r}; choose one of {DEPTH_MODES}")
        self.intrinsics = intrinsics
        self.goal = goal_image
        self.step_scale = np.asarray(step_scale, float)  # twist per unit velocity, times dt
        if o.front_end not in FRONT_ENDS:
            raise ValueError(f"unknown front end {o.front_end!r}; choose one of {FRONT_ENDS}")
        self.flow = make_flow(o.flow)
        if o.flow_input not in FLOW_INPUTS:
            raise ValueError(f"unknown flow input {o.flow_input!r}; choose one of "
                             f"{', '.join(FLOW_INPUTS)}")
        if o.outlier_factor < 0:
            raise ValueError(f"outlier_factor {o.outlier_factor} must be >= 0")
        if o.consistency_factor < 0:
            raise ValueError(f"consistency_factor {o.consistency_factor} must be >= 0")
        self._flow_image = normalised_grey if o.flow_input == "normalised" else _as_is
        self._goal_flow_image = self._flow_image(goal_image)
        self.rows, self.cols = pixel_grid(intrinsics, o.stride)
        self.phase = "fine"
        self._lost = False  # the coarse phase found no pose this step
        self.asynchronous = o.front_end.endswith("-async")
        # The asynchronous front end: a second flow (the two flows run side by side), the worker
        # threads (started on first use), the estimate being computed and the one in use.
        self._depth_flow = make_flow(o.flow) if self.asynchronous or o.depth_in_worker \
            else self.flow  # (its own: flows may run side by side, one object each)
        self._pool = None
        self._pending: _PendingEstimate | None = None
        self._estimate: coarse.CoarseEstimate | None = None
        self._candidate: coarse.CoarseEstimate | None = None  # a disagreeing estimate, held back
        # the held-still images' matches, while the entry found no pose (the camera holds still)
        self._held: coarse.MatchPool | None = None
        self._steps = 0
        self._failures = 0  # coarse estimates failed in a row
        self._fine_best, self._fine_since = np.nan, 0  # the dense phase's progress
        # the flow to the goal the last dense step predicted for this image (consistency_factor)
        self._flow_prediction: np.ndarray | None = None
        self._goal_features_full = None
        self._depth_pipeline = DepthPipeline(self._depth_update, self._flow_image) \
            if o.depth_in_worker and o.depth != "true" else None
        if o.front_end != "flow":
            if self.asynchronous and not (0 < o.coarse_scale <= 1 and o.coarse_latency >= 0
                                          and o.coarse_hold_images >= 1) \
                    or not 0 < o.match_ratio <= 1:
                raise ValueError(f"coarse_scale {o.coarse_scale} must be in (0, 1], "
                                 f"coarse_latency {o.coarse_latency} >= 0 and "
                                 f"coarse_hold_images {o.coarse_hold_images} >= 1, "
                                 f"match_ratio {o.match_ratio} in (0, 1]")
            if not all(sigma > 0 for sigma in o.goal_blur_sigmas):
                raise ValueError(f"goal_blur_sigmas must be > 0 px, got {o.goal_blur_sigmas}")
            name, _, _ = o.front_end.partition("-")
            self._detect, self._norm = coarse.make_detector(name, o.features,
                                                            o.contrast_threshold,
                                                            o.min_keypoints)
            # full-resolution matching (the hold, a failed estimate's retry, every image of
            # the synchronous front end): with colour_features, the colour channels too
            self._detect_full = coarse.make_detector(
                name, o.features, o.contrast_threshold, o.min_keypoints, True)[0] \
                if o.colour_features else self._detect
            if not self.asynchronous:
                self._detect = self._detect_full
            scale = o.coarse_scale if self.asynchronous else 1.0
            small = goal_image if scale == 1.0 else cv2.resize(
                goal_image, None, fx=scale, fy=scale, interpolation=cv2.INTER_AREA)
            self._goal_features = coarse.goal_features(
                small, self._detect, [scale * sigma for sigma in o.goal_blur_sigmas])
            if self.asynchronous:  # (before the loop: the entry's first match waits on them)
                self._full_goal_features()
            self.phase = "coarse"
        self.previous: np.ndarray | None = None
        self._previous_flow_image: np.ndarray | None = None
        self.last_step: np.ndarray | None = None  # the commanded step (m, rad) since previous
        self.last_inverse_depth: np.ndarray | None = None
        self._flow_depth = AccumulatedInverseDepth(o.depth_memory)  # before normalisation
        self._L_unit = interaction_matrix(intrinsics, self.rows, self.cols,
                                          np.ones(len(self.rows)))

    def __getstate__(self):
        state = self.__dict__.copy()
        state["_pool"] = None
        if self._pending is not None:
            state["_pending"] = dataclasses.replace(
                self._pending, job=_Resolved(self._pending.job.result()),
                moves=list(self._pending.moves), image=self._pending.image.copy())
        return state

    def _workers(self):
        """The worker threads (two: the coarse pose, and a flow beside the loop's)."""
        if self._pool is None:
            from concurrent.futures import ThreadPoolExecutor

            self._pool = ThreadPoolExecutor(2, thread_name_prefix="rtvs-front-end")
        return self._pool

    def _goal_flow_first(self, flow_image):
        """(The flow to the goal as a job, or None: computed in :meth:`prepare`; the seconds it
        took here.) In the dense phase, it is computed in a worker beside the loop's depth flow
        (the asynchronous front end, the depth in the step), or before the depth is collected
        (``depth_in_worker``: the worker's depth job has until then)."""
        if self.phase != "fine" or self.options.depth == "true":
            return None, 0.0
        if self.options.depth_in_worker:
            start = time.perf_counter()
            flow = self.flow(flow_image, self._goal_flow_image)
            return _Resolved(flow), time.perf_counter() - start
        if self.asynchronous:
            return self._workers().submit(self.flow, flow_image, self._goal_flow_image), 0.0
        return None, 0.0

    def __call__(self, image, depth=None) -> tuple[np.ndarray, dict]:
        """The velocity in [-1, 1]^6 for ``image`` and the step's figures (``t_flow``,
        ``t_control``, ``loss``, ``motion_px``: the image motion to the goal the law sees,
        ``motion_from_pose``: whether it is a coarse pose's bound (the dense flow's otherwise),
        ``lost``: whether it found no usable measurement, ``t_worker``: with
        ``depth_in_worker``, the seconds the worker took over the latest depth job collected,
        repeated on a coarse-phase step that collected none)."""
        v, info = self._step(image, depth)
        if self._depth_pipeline is not None:  # this image's depth, while the next one comes
            info["t_worker"] = self._depth_pipeline.worker_seconds
            self._depth_pipeline.start()
        return v, info

    def wait_for_worker(self) -> None:
        """Waits for the flow depth the worker is computing (``depth_in_worker``), without
        using it: the simulated loop calls it before the next image is rendered, as the worker
        has the period on its own core, where the simulator's renderer would share it."""
        if self._depth_pipeline is not None:
            self._depth_pipeline.wait()

    def _step(self, image, depth) -> tuple[np.ndarray, dict]:
        self._steps += 1
        start = time.perf_counter()
        pipeline = self._depth_pipeline
        # (in the coarse phase the worker prepares the image its depth flow compares)
        flow_image = None if pipeline is not None and self.phase == "coarse" \
            else self._flow_image(image)
        if self.asynchronous and self.phase == "fine":
            self._fine_recheck()
        goal_flow, t_goal = self._goal_flow_first(flow_image)
        depth_of = self._depth_of(image, flow_image, depth)
        lost = False
        if self.phase == "coarse":
            self._flow_prediction = None
            step = self.coarse_step(image, depth_of)
            if step is not None:
                v, info = step
                info["t_flow"] = time.perf_counter() - start  # (the front end, the depth)
                self.previous, self._previous_flow_image = image, flow_image
                return self.record_step(v), info
            lost = self._lost
            if flow_image is None:  # handed over: the dense flow compares this image's
                flow_image = self._flow_image(image)
                pipeline.request(image, flow_image, self.last_step)
        rho = depth_of()
        L_grid, target_grid, t_flow = self.prepare(flow_image, rho, goal_flow)
        L, target = L_grid, target_grid
        if self.options.consistency_factor > 0 and self._flow_prediction is not None:
            rows = np.repeat(consistent_points(target_grid, self._flow_prediction,
                                               self.options.consistency_factor), 2)
            L, target = L[rows], target[rows]
        if self.options.outlier_factor > 0:
            L, target = explained_points(L, target, self.options.outlier_factor)
        t_flow += depth_of.seconds + t_goal
        if self.asynchronous:
            t_flow = time.perf_counter() - start
        self.previous, self._previous_flow_image = image, flow_image
        motion = float(np.median(np.hypot(target[0::2], target[1::2])))
        if self.options.front_end != "flow" and motion > 2 * self.options.handover_px:
            self.phase = "coarse"
        elif self.asynchronous:
            self._fine_progress(image, rho, motion)
        start = time.perf_counter()
        v, loss = self.fine_step(L, target)
        v = self.record_step(v)
        if self.options.consistency_factor > 0 and self.phase == "fine":
            self._flow_prediction = target_grid - L_grid @ v
        return v, {"t_flow": t_flow, "t_control": time.perf_counter() - start,
                   "loss": loss, "motion_px": motion, "lost": lost}

    def _depth_of(self, image, flow_image, depth) -> _StepDepth:
        """This step's inverse depth on the grid, on demand (see :class:`_StepDepth`)."""
        if self._depth_pipeline is None:
            rho, seconds = self.inverse_depth(flow_image, depth)
            self.last_inverse_depth = rho
            return _StepDepth(lambda: rho, seconds)
        self._depth_pipeline.request(image, flow_image, self.last_step)

        def collected():
            rho = self._depth_pipeline.collect()
            if rho is None:
                rho = np.full(len(self.rows), self.options.initial_inverse_depth)
            self.last_inverse_depth = rho
            return rho

        return _StepDepth(collected)

    def fine_step(self, L: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, float]:
        """The law on the dense flow: (velocity, flow loss) from L and the target flow."""
        raise NotImplementedError

    def coarse_step(self, image, inverse_depth) -> tuple[np.ndarray, dict] | None:
        """A pose-based step from sparse matches to the goal, or None (the law hands over to the
        dense flow) once the pose's image motion is within the flow's reach, or when no pose
        is found (``_lost``); ``inverse_depth()``: the step's depth, fetched when needed."""
        if self.asynchronous:
            return self._coarse_step_async(image, inverse_depth)
        start = time.perf_counter()
        features = self._detect(image)
        current_px, goal_px = coarse.match(features, self._goal_features, self._norm,
                                           self.options.match_ratio)
        pose = coarse.relative_pose(current_px, goal_px, self.intrinsics,
                                    planar_fraction=self.options.planar_fraction)
        self._lost = pose is None
        if pose is None:
            self.phase = "fine"
            return None
        depth_at = self._depth_at(1.0 / np.maximum(inverse_depth(), 1e-6))
        distance = coarse.goal_distance(pose, depth_at)
        k = self.intrinsics
        motion = coarse.pose_motion_px(pose, distance, float(np.median(depth_at(pose.pixels))),
                                       0.5 * (k.fx + k.fy))
        if motion < self.options.handover_px:
            self.phase = "fine"
            return None
        step = coarse.coarse_step(pose, distance, self.options.coarse_gain)
        v = clamp_velocity(step / self.step_scale)
        return v, {"t_flow": time.perf_counter() - start, "t_control": 0.0, "loss": np.nan,
                   "motion_px": motion, "motion_from_pose": True, "lost": False}

    def _full_goal_features(self) -> coarse.Features:
        if self._goal_features_full is None:
            self._goal_features_full = coarse.goal_features(self.goal, self._detect_full,
                                                            self.options.goal_blur_sigmas)
        return self._goal_features_full

    def _estimate_job(self, image, full: bool = False):
        k, o = self.intrinsics, self.options
        if full:
            return coarse.estimate_pose(image, self._detect_full, self._full_goal_features(),
                                        self._norm, k, 1.0, o.match_ratio, o.planar_fraction)
        return coarse.estimate_pose(image, self._detect, self._goal_features, self._norm, k,
                                    o.coarse_scale, o.match_ratio, o.planar_fraction)

    def _held_job(self, pool: coarse.MatchPool, image):
        """(``pool`` with ``image``'s full-resolution matches, the pose of the pool)."""
        pool = pool.added(*coarse.matched_pixels(image, self._detect_full,
                                                 self._full_goal_features(), self._norm,
                                                 ratio=self.options.match_ratio))
        return pool, pool.pose(self.intrinsics, self.options.planar_fraction)

    def _coarse_estimate(self, pose, inverse_depth, moves) -> coarse.CoarseEstimate | None:
        """The estimate of ``pose`` (its distance from ``inverse_depth`` of its image), moved by
        the steps commanded since; None (lost) without a pose."""
        if pose is None:
            return None
        depth_at = self._depth_at(1.0 / np.maximum(inverse_depth, 1e-6))
        estimate = coarse.CoarseEstimate.from_pose(
            pose, coarse.goal_distance(pose, depth_at), float(np.median(depth_at(pose.pixels))))
        for move in moves:
            estimate = estimate.moved(move)
        return estimate

    def _accept(self, estimate: coarse.CoarseEstimate | None) -> None:
        """Takes a new estimate; a failed one (None) keeps the carried one and counts; one that
        disagrees with the carried one waits for a second (``LawOptions.coarse_consistency``)."""
        if estimate is None:
            self._failures += 1
            self._lost = True
            return
        self._failures, self._lost = 0, False
        if self._estimate is None or self._agrees(self._estimate, estimate) or (
                self._candidate is not None and self._agrees(self._candidate, estimate)):
            self._estimate, self._candidate = estimate, None
        else:
            self._candidate = estimate

    def _checked_estimate(self, pose: coarse.CoarsePose | None, pending: _PendingEstimate
                          ) -> coarse.CoarseEstimate | None:
        """The estimate of ``pose`` (from ``pending``'s image, carried to this one); where it
        disagrees with the carried estimate and the carried pose explains its matches as well
        (``LawOptions.carried_support``), the carried pose's geometry measured on them."""
        estimate = self._coarse_estimate(pose, pending.inverse_depth, pending.moves)
        fraction, carried = self.options.carried_support, self._estimate
        if fraction <= 0 or estimate is None or carried is None or pose.matched is None \
                or self._agrees(carried, estimate):
            return estimate
        T = carried.T_CG  # carried back to pose's image: T_img = exp(m_1) ... exp(m_n) T_now
        for move in reversed(pending.moves):
            T = se3_exp(np.asarray(move, float)) @ T
        if not np.linalg.norm(T[:3, 3]) > 1e-9:
            return estimate
        k = self.intrinsics
        new = coarse.pose_on_matches(pose.rotation, pose.direction, *pose.matched, k)
        kept = coarse.pose_on_matches(T[:3, :3], T[:3, 3] / np.linalg.norm(T[:3, 3]),
                                      *pose.matched, k)
        if kept is not None and (new is None or kept.inliers >= fraction * new.inliers):
            return self._coarse_estimate(kept, pending.inverse_depth, pending.moves)
        return estimate

    def _agrees(self, carried: coarse.CoarseEstimate, new: coarse.CoarseEstimate) -> bool:
        o, k = self.options, self.intrinsics
        if o.coarse_consistency <= 0:
            return True
        focal = 0.5 * (k.fx + k.fy)
        return carried.disagreement_px(new, focal) <= max(
            o.handover_px, o.coarse_consistency * carried.motion_px(focal))

    def _coarse_step_async(self, image, inverse_depth) -> tuple[np.ndarray, dict] | None:
        """The asynchronous coarse phase (see :data:`FRONT_ENDS`): a step toward the latest
        estimate, carried to this image; a new estimate started whenever none is pending. On
        entering the phase without one, the camera holds still while the worker matches the
        full-resolution image, and while no pose is found, the matches of up to
        ``coarse_hold_images`` images are pooled, an image at a time
        (:class:`~drake_rtvs.perception.coarse.MatchPool`); a failed estimate keeps the carried
        one, and :data:`COARSE_FAILURES` failed in a row hand over to the dense flow."""
        o, k = self.options, self.intrinsics
        self._lost = False
        pending = self._pending
        if pending is not None:
            arrived, pose = self._arrived(wait=self._estimate is None and self._held is None)
            if arrived:
                self._accept(self._checked_estimate(pose, pending))
        if self._estimate is None and self._pending is None and self._held is None:
            self._held = coarse.MatchPool.empty()  # entering: the hold starts at this image
        if self._held is not None and self._estimate is None:
            if self._pending is None and self._held.images < o.coarse_hold_images:
                # this image (the entry image first), its matches pooled, off the loop
                self._pending = _PendingEstimate(
                    self._workers().submit(self._held_job, self._held, image), self._steps,
                    inverse_depth().copy(), [], image, full=True, held=True)
            if self._pending is not None:  # holding still (not lost: the hold is bounded)
                return np.zeros(6), {"t_flow": 0.0, "t_control": 0.0, "loss": np.nan,
                                     "motion_px": np.nan, "lost": False}
        self._held = None
        if self._estimate is None or self._failures >= COARSE_FAILURES:
            self.phase, self._estimate, self._pending = "fine", None, None
            self._candidate = None
            self._fine_best, self._fine_since = np.nan, 0
            return None
        if self._pending is None:
            self._submit_estimate(image, inverse_depth())
        motion = self._estimate.motion_px(0.5 * (k.fx + k.fy))
        if motion < o.handover_px:
            self.phase, self._estimate, self._pending = "fine", None, None
            self._candidate = None
            self._fine_best, self._fine_since = np.nan, 0
            return None
        v = clamp_velocity(self._estimate.step(o.coarse_gain) / self.step_scale)
        self._estimate = self._estimate.moved(np.clip(v, -1.0, 1.0) * self.step_scale)
        if self._candidate is not None:
            self._candidate = self._candidate.moved(np.clip(v, -1.0, 1.0) * self.step_scale)
        return v, {"t_flow": 0.0, "t_control": 0.0, "loss": np.nan, "motion_px": motion,
                   "motion_from_pose": True, "lost": self._lost}

    def _submit_estimate(self, image, inverse_depth) -> None:
        self._pending = _PendingEstimate(self._workers().submit(self._estimate_job, image),
                                         self._steps, inverse_depth.copy(), [], image)

    def _arrived(self, wait: bool = False):
        """(True, pose) once the pending estimate is due (its latency, twice that for a
        full-resolution retry) or at once with ``wait``; (False, None) before. A failed
        half-resolution estimate is retried at full resolution (still pending)."""
        pending, o = self._pending, self.options
        due = self._steps - pending.step >= o.coarse_latency * (2 if pending.full else 1)
        if not (due or wait):
            return False, None
        pose = pending.job.result()
        if pending.held:
            self._held, pose = pose
        if pose is None and not pending.full:
            self._pending = dataclasses.replace(
                pending, job=self._workers().submit(self._estimate_job, pending.image, True),
                step=self._steps, full=True)
            if not wait:
                return False, None
            pose = self._pending.job.result()
        self._pending = None
        return True, pose

    def _fine_recheck(self) -> None:
        """The dense phase's check on itself: an estimate started after it stalled (see
        ``LawOptions.coarse_recheck_steps``) that finds the goal far (beyond twice the handover
        motion) sends the law back to the coarse phase, carried to this image."""
        pending, o = self._pending, self.options
        if pending is None:
            return
        arrived, pose = self._arrived()
        if not arrived:
            return
        estimate = self._coarse_estimate(pose, pending.inverse_depth, pending.moves)
        k = self.intrinsics
        if estimate is not None and estimate.motion_px(0.5 * (k.fx + k.fy)) \
                > 2 * o.handover_px:
            self.phase, self._estimate, self._failures = "coarse", estimate, 0
        self._fine_since = 0

    def _fine_progress(self, image, inverse_depth, motion: float) -> None:
        """Counts the dense phase's steps without a 10% smaller image motion; after
        ``coarse_recheck_steps`` of them, starts a coarse estimate (:meth:`_fine_recheck`)."""
        o = self.options
        if not motion >= 0.9 * self._fine_best:  # (true while the best is nan)
            self._fine_best, self._fine_since = motion, 0
        else:
            self._fine_since += 1
        if o.coarse_recheck_steps > 0 and self._fine_since >= o.coarse_recheck_steps \
                and self._pending is None:
            self._submit_estimate(image, inverse_depth)

    def _depth_at(self, grid_depth: np.ndarray):
        """Nearest-grid-point lookup of ``grid_depth`` (on the stride grid) at pixels (M, 2)."""
        stride = self.options.stride
        shape = (len(np.unique(self.rows)), len(np.unique(self.cols)))
        grid = grid_depth.reshape(shape)

        def at(pixels: np.ndarray) -> np.ndarray:
            r = np.clip(np.rint(pixels[:, 1] / stride).astype(int), 0, shape[0] - 1)
            c = np.clip(np.rint(pixels[:, 0] / stride).astype(int), 0, shape[1] - 1)
            return grid[r, c]

        return at

    def inverse_depth(self, image, depth) -> tuple[np.ndarray, float]:
        """Inverse-depth proxy on the grid (1/m), computed in the step, and the flow seconds it
        took (``image`` as the flow sees it)."""
        o = self.options
        if o.depth == "true":
            k = self.intrinsics
            return inverse_depth_from_image(np.asarray(depth)[self.rows, self.cols], k.near,
                                            k.far), 0.0
        start = time.perf_counter()
        rho = self._depth_update(self._previous_flow_image, image, self.last_step)
        seconds = time.perf_counter() - start
        if rho is not None:
            return rho, seconds
        if self.last_inverse_depth is not None:
            return self.last_inverse_depth, seconds
        return np.full(len(self.rows), o.initial_inverse_depth), seconds

    def _depth_update(self, previous, image, step) -> np.ndarray | None:
        """The flow depth after the ``step`` (m, rad) from the flow image ``previous`` to
        ``image``; None (the last one stands) before two views or without a translation."""
        if previous is None or step is None or not np.linalg.norm(step[:3]) > 1e-6:
            return None
        flow_prev = sample_flow(self._depth_flow(previous, image), self.rows, self.cols)
        rho = self._flow_depth.update(flow_prev, self._L_unit, step)
        return normalise(rho) if self.options.depth == "flow-normalised" else rho

    def record_step(self, v: np.ndarray) -> np.ndarray:
        """Remembers the commanded step of velocity ``v`` (for the next two-view depth, and
        to carry a pending coarse estimate to the current image)."""
        v = np.clip(v, -1.0, 1.0)
        self.last_step = v * self.step_scale
        if self._pending is not None:
            self._pending.moves.append(self.last_step)
        return v

    def prepare(self, image, inverse_depth: np.ndarray, goal_flow=None):
        """(L in pixels per unit velocity per step at ``inverse_depth``, target flow on the
        grid, flow seconds) for ``image`` (as the flow sees it: :attr:`LawOptions.flow_input`);
        ``goal_flow``: the flow to the goal being computed (a job)."""
        start = time.perf_counter()
        flow = self.flow(image, self._goal_flow_image) if goal_flow is None \
            else goal_flow.result()
        target = sample_flow(flow, self.rows, self.cols)
        t_flow = time.perf_counter() - start
        L = interaction_matrix(self.intrinsics, self.rows, self.cols,
                               inverse_depth) * self.step_scale
        return L, target, t_flow


class RtvsLaw(FlowLaw):
    """The method: DirectionNN + DCEM against the flow-depth interaction matrix."""

    name = "rtvs"

    def __init__(self, *args, **kwargs):
        super().__init__(*args, **kwargs)
        self.dcem = DcemController(self.options.dcem or DcemOptions(seed=self.options.seed))

    def fine_step(self, L, target):
        return self.dcem.step(L, target)


class DfvsLaw(FlowLaw):
    """DFVS: v = lambda (H + mu diag(H))^-1 L^T F, H = L^T L (Levenberg-Marquardt IBVS on flow)."""

    name = "dfvs"

    def __init__(self, *args, gain: float = 0.1, mu: float = 0.01, **kwargs):
        super().__init__(*args, **kwargs)
        self.gain, self.mu = gain, mu

    def fine_step(self, L, target):
        v = clamp_velocity(self.gain * levenberg_marquardt_matrix(L, self.mu) @ target)
        return v, float(np.mean((L @ v - target) ** 2))
