"""The random-start protocol (``drake-rtvs protocol``): convergence over many seeded starts.

Per scene, N starts around the goal: the distance uniform in a range (default 0.3-2.0 m) in a
uniformly random direction, the rotation uniform in a range (default 5-30 degrees) about a
uniformly random axis, kept only when at least ``min_overlap`` (default 40%) of the goal view's
surface (its rendered depth, back-projected) projects into the start camera's image in front of
it, and, in a room (the goal inside the scene's boxes' bounds), inside the room and outside every
box. A scene may set its own ranges (``protocol:`` in its YAML). The starts depend on the seed
and the scene's name only.

In an eye-in-hand scene (the camera on an arm's flange) a start is an arm configuration: the
camera pose is drawn the same way (default 5-25 cm and 10-35 degrees), the configuration that
puts the camera there is solved by Drake's ``InverseKinematics`` nearest the goal configuration,
at least ``ARM_START_LIMIT_MARGIN`` inside every joint limit, and kept only when its camera
Jacobian's smallest singular value is at least ``ARM_START_SINGULAR_MARGIN``, the arm is
collision-free (with itself and the scene's boxes, :mod:`drake_rtvs.scenes.arm_collisions`), the
camera is clear of every box and the overlap rule holds.

Every controller runs from every start; a run converged when its final pose is within 2 cm and
1 degree of the goal (eye-in-hand: 1 cm and 0.5 degree; the status is reported beside it: a
failed run should be flagged ``diverged``, not have spent its budget). The tables give the rate
with its Wilson 95% interval, overall, by distance x angle bins and (eye-in-hand) per robot,
and the in-run step time (``t_flow + t_control``: all of a step's computation but the
rendering) as its median, 99th percentile and maximum. Runs resume from
``OUT_DIR/protocol.parts/`` (also with another ``--starts``: a scene's first starts are the same
for any count) and run on the local cores or a dask cluster, start by start over the scenes, so
that an interrupted call's finished runs cover every scene alike.
"""

from __future__ import annotations

import dataclasses
import pickle
import shutil
import zlib
from pathlib import Path

import numpy as np

from drake_base.statistics import wilson_interval
from drake_base.tables import write_table
from drake_rtvs.control.registry import VARIANTS
from drake_rtvs.eye_in_hand import ARM_EVENTS
from drake_rtvs.se3 import rotation_about

#: The protocol's defaults: distance (m) and rotation (degrees) ranges, overlap, tolerance.
DISTANCE_M = (0.3, 2.0)
ANGLE_DEG = (5.0, 30.0)
MIN_OVERLAP = 0.4
TOLERANCE = (0.02, 1.0)  # m, degrees
#: The eye-in-hand defaults: camera distance (m) and rotation (degrees) ranges, tolerance.
ARM_DISTANCE_M = (0.05, 0.25)
ARM_ANGLE_DEG = (10.0, 35.0)
ARM_TOLERANCE = (0.01, 0.5)
#: An arm start keeps this far (rad) inside every joint limit ...
ARM_START_LIMIT_MARGIN = 0.02
#: ... and this far from a singular configuration (the camera Jacobian's smallest singular
#: value, as ``eye_in_hand.SINGULAR_TOLERANCE``).
ARM_START_SINGULAR_MARGIN = 0.05
CONTROLLERS = ("rtvs", "rtvs-thesis", "dfvs", "photovs")
#: Bins of the report per range (equal widths).
BINS = 4
#: Clearance (m) a start keeps from the room's bounds and from every box.
CLEARANCE = 0.1
PARTS = "protocol.parts"


def random_start(X_WC_goal: np.ndarray, rng: np.random.Generator, distance_m, angle_deg
                 ) -> np.ndarray:
    """A camera pose ``distance`` from the goal's position in a uniformly random direction and
    rotated by ``angle`` about a uniformly random axis (of the goal's frame), both uniform in
    their ranges."""
    direction = rng.normal(size=3)
    axis = rng.normal(size=3)
    distance = rng.uniform(*distance_m)
    angle = np.deg2rad(rng.uniform(*angle_deg))
    X = np.eye(4)
    X[:3, :3] = X_WC_goal[:3, :3] @ rotation_about(axis, angle)
    X[:3, 3] = X_WC_goal[:3, 3] + distance * direction / np.linalg.norm(direction)
    return X


def view_overlap(goal_depth: np.ndarray, k, X_WC_goal: np.ndarray, X_WC: np.ndarray,
                 stride: int = 8) -> float:
    """The share of the goal view's surface (pixels of ``goal_depth`` with a surface, on a
    ``stride`` grid) that projects into the image of a camera at ``X_WC`` (intrinsics ``k``)
    in front of it."""
    rows, cols = np.mgrid[0:goal_depth.shape[0]:stride, 0:goal_depth.shape[1]:stride]
    z = goal_depth[rows, cols]
    surface = np.isfinite(z) & (z > k.near) & (z < 0.98 * k.far)
    if not surface.any():
        return 0.0
    z, u, v = z[surface], cols[surface], rows[surface]
    p_G = np.stack([(u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z])
    p_W = X_WC_goal[:3, :3] @ p_G + X_WC_goal[:3, 3:4]
    p_C = X_WC[:3, :3].T @ (p_W - X_WC[:3, 3:4])
    front = p_C[2] > k.near
    depth = np.where(front, p_C[2], 1.0)
    x, y = k.fx * p_C[0] / depth + k.cx, k.fy * p_C[1] / depth + k.cy
    # (pixel centres at integers: the image spans [-0.5, width - 0.5])
    inside = front & (x >= -0.5) & (x < k.width - 0.5) & (y >= -0.5) & (y < k.height - 0.5)
    return float(inside.mean())


def inside_boxes(scene, point: np.ndarray, margin: float) -> bool:
    """Whether ``point`` lies within ``margin`` of one of the scene's boxes."""
    from drake_rtvs.se3 import pose_from_xyz_rpy

    for obj in scene.config.objects:
        if obj.box is None:
            continue
        X = pose_from_xyz_rpy(obj.xyz, obj.rpy_deg)
        local = X[:3, :3].T @ (point - X[:3, 3])
        if np.all(np.abs(local) <= np.asarray(obj.box) / 2 + margin):
            return True
    return False


def default_ranges(kind: str) -> tuple[tuple, tuple]:
    """The default distance and angle ranges of a scene kind (``Scene.kind``)."""
    return (ARM_DISTANCE_M, ARM_ANGLE_DEG) if kind == "eye-in-hand" else (DISTANCE_M, ANGLE_DEG)


def tolerance_of(kind: str) -> tuple[float, float]:
    """The convergence tolerance (m, degrees) of a scene kind."""
    return ARM_TOLERANCE if kind == "eye-in-hand" else TOLERANCE


def scene_ranges(scene, distance_m=None, angle_deg=None) -> tuple[tuple, tuple]:
    """The distance and angle ranges for ``scene``: the scene's own (``protocol:``), else the
    given ones, else the defaults of its kind."""
    own = scene.config.protocol
    default_distance, default_angle = default_ranges(scene.kind)
    distance = (own.distance_m if own is not None and own.distance_m is not None
                else distance_m or default_distance)
    angle = own.angle_deg if own is not None and own.angle_deg is not None else angle_deg \
        or default_angle
    return tuple(map(float, distance)), tuple(map(float, angle))


@dataclasses.dataclass(frozen=True)
class Start:
    scene: str
    index: int
    X_WC: np.ndarray
    distance_m: float
    angle_deg: float
    overlap: float
    q: np.ndarray | None = None  # the arm's configuration (eye-in-hand)


def sample_starts(scene, count: int, seed: int, distance_m=None, angle_deg=None,
                  min_overlap: float = MIN_OVERLAP, max_tries: int = 2000) -> list[Start]:
    """``count`` starts for ``scene`` (see the module's docstring), from ``seed`` and the
    scene's name; a clear error when the ranges leave too few valid poses."""
    from drake_rtvs.scenes.scene import scene_bounds
    from drake_rtvs.scenes.scene_builder import intrinsics
    from drake_rtvs.se3 import pose_error
    from drake_rtvs.servo import render_goal

    distance, angle = scene_ranges(scene, distance_m, angle_deg)
    k = intrinsics(scene)
    goal_depth = render_goal(scene)[1]
    bounds = scene_bounds(scene)
    goal = scene.X_WC_goal
    room = scene.arm is None and bounds is not None and np.all(
        (goal[:3, 3] > bounds[0]) & (goal[:3, 3] < bounds[1]))
    arm = None if scene.arm is None else _ArmStarts(scene)
    rng = np.random.default_rng([seed, zlib.crc32(scene.name.encode())])
    starts: list[Start] = []
    tries = 0
    while len(starts) < count:
        tries += 1
        if tries > max_tries * count:
            raise ValueError(f"scene {scene.name!r}: only {len(starts)} of {count} starts in "
                             f"{tries - 1} draws meet the overlap {min_overlap:g} within "
                             f"{distance} m and {angle} deg; widen the ranges")
        X = random_start(goal, rng, distance, angle)
        p = X[:3, 3]
        if room and not (np.all(p > bounds[0] + CLEARANCE) and np.all(p < bounds[1] - CLEARANCE)):
            continue
        if inside_boxes(scene, p, CLEARANCE if arm is None else ARM_CLEARANCE):
            continue
        q = None
        if arm is not None:
            q = arm.configuration(X)
            if q is None:
                continue
            X = arm.camera.pose(q)
        overlap = view_overlap(goal_depth, k, goal, X)
        if overlap < min_overlap:
            continue
        t, r = pose_error(X, goal)
        starts.append(Start(scene.name, len(starts), X, t, r, overlap, q))
    return starts


#: Clearance (m) an eye-in-hand start's camera keeps from every box.
ARM_CLEARANCE = 0.03


class _ArmStarts:
    """The arm configuration of an eye-in-hand start (see the module's docstring)."""

    def __init__(self, scene):
        from drake_rtvs.eye_in_hand import camera_kinematics
        from drake_rtvs.scenes.arm_collisions import ArmSceneCollisions

        self.scene = scene
        self.camera = camera_kinematics(scene.arm.robot, scene.arm.X_FC)
        self.collisions = ArmSceneCollisions(scene)

    def configuration(self, X_WC: np.ndarray) -> np.ndarray | None:
        q = self.camera.configuration_at(X_WC, self.scene.arm.q_goal, ARM_START_LIMIT_MARGIN)
        if q is None:
            return None
        sigma_min = np.linalg.svd(self.camera.pose_and_jacobian(q)[1], compute_uv=False)[-1]
        if sigma_min < ARM_START_SINGULAR_MARGIN or not self.collisions.collision_free(q):
            return None
        return q


def run_seed(seed: int, scene: str, index: int) -> int:
    """The perturbations' seed of one start (from the protocol's ``perturb_seed``)."""
    return int(np.random.SeedSequence([seed, zlib.crc32(scene.encode()), index])
               .generate_state(1)[0])


def protocol_job(scene_name: str, index: int, X_WC: np.ndarray, variant: str, max_steps: int,
                 seed: int, perturbation: dict, q: np.ndarray | None = None) -> dict:
    """One run of the protocol: ``variant`` from start ``X_WC`` of scene ``scene_name`` (from
    the arm configuration ``q`` in an eye-in-hand scene)."""
    import torch

    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.servo import ServoOptions, run_servo

    torch.set_num_threads(1)
    scene = dataclasses.replace(load_scene(scene_name), X_WC_initial=np.asarray(X_WC, float))
    if scene.arm is not None:
        scene = dataclasses.replace(scene, arm=dataclasses.replace(
            scene.arm, q_initial=np.asarray(q, float)))
    tolerance = tolerance_of(scene.kind)
    options = dict(perturbation)
    if "perturb_seed" in options:
        options["perturb_seed"] = run_seed(options["perturb_seed"], scene.name, index)
    run = run_servo(scene, ServoOptions(**VARIANTS[variant], max_steps=max_steps, seed=seed,
                                        **options))
    step_ms = 1e3 * (run.t_flow + run.t_control)
    arm = {} if scene.arm is None else {"robot": scene.arm.robot,
                                        "arm_events": run.meta["arm_events"],
                                        "min_singular_value": run.meta["min_singular_value"]}
    return {"scene": scene.name, "start": index, "controller": variant, "status": run.status,
            "reason": run.meta["stop_reason"], **arm,
            "steps": run.steps, "converged": bool(run.final_translation_error < tolerance[0]
                                                  and run.final_rotation_error_deg < tolerance[1]),
            "initial_t": run.initial_translation_error, "initial_r": run.initial_rotation_error_deg,
            "final_t": run.final_translation_error, "final_r": run.final_rotation_error_deg,
            "step_ms": step_ms.astype(np.float32),
            "worker_ms": (1e3 * run.t_worker).astype(np.float32)}


def run_protocol(scenes, controllers=CONTROLLERS, out_dir="out/rtvs_protocol", starts: int = 25,
                 seed: int = 0, distance_m=None, angle_deg=None,
                 min_overlap: float = MIN_OVERLAP, max_steps: int = 3000,
                 workers: int | None = None, engine: str = "local", scheduler: str | None = None,
                 perturbation: dict | None = None, kind: str = "free") -> dict:
    """Samples ``starts`` starts per scene, runs every controller from each, writes the tables
    and the figure into ``out_dir``; returns {"starts", "runs"}. Without ``scenes``, every
    shipped scene of ``kind`` ("free" or "eye-in-hand"); the scenes must be of one kind."""
    from drake_base.atomic_io import atomic_path
    from drake_base.chunked_output import claim_parts
    from drake_base.parallel import check_engine, run_resumable
    from drake_rtvs.scenes.scene import load_scene, shipped_scenes
    from drake_rtvs.servo import ServoOptions

    check_engine(engine)
    if starts < 1:
        raise ValueError(f"starts must be at least 1, got {starts}")
    for c in controllers:
        if c not in VARIANTS:
            raise ValueError(f"unknown controller {c!r}; choose from {', '.join(VARIANTS)}")
    for name, r in (("distance", distance_m), ("angle", angle_deg)):
        if r is not None and not (len(r) == 2 and 0 <= r[0] <= r[1]):
            raise ValueError(f"{name} range must be LOW HIGH with 0 <= LOW <= HIGH, got {r}")
    if not 0 <= min_overlap <= 1:
        raise ValueError(f"min_overlap must be in [0, 1], got {min_overlap}")
    perturbation = dict(perturbation or {})
    ServoOptions(**perturbation)  # bad perturbations fail before any work
    loaded = [load_scene(s) for s in (scenes or shipped_scenes(kind))]
    kinds = sorted({scene.kind for scene in loaded})
    if len(kinds) > 1:
        raise ValueError("the protocol's scenes must be of one kind: "
                         + "; ".join(f"{k}: " + ", ".join(s.name for s in loaded if s.kind == k)
                                     for k in kinds))
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    # (not the count: a scene's first N starts are the same for any count, so an interrupted
    # run resumes with more starts, or fewer, keeping the runs it finished)
    settings = {"seed": seed, "max_steps": max_steps,
                "distance_m": distance_m, "angle_deg": angle_deg, "min_overlap": min_overlap,
                "perturbation": perturbation}
    parts = claim_parts(out / PARTS, settings)
    sampled = [s for scene in loaded
               for s in sample_starts(scene, starts, seed, distance_m, angle_deg, min_overlap)]
    names = {scene.name: str(scene.path) for scene in loaded}
    paths = {(s.scene, s.index, c): parts / f"{s.scene}__{s.index:04d}__{c}.pkl"
             for s in sampled for c in controllers}
    # Start by start over the scenes (each scene's first start, then each one's second, ...):
    # the parts of an interrupted call cover every scene alike. Rows side by side: one
    # machine state.
    jobs = {paths[s.scene, s.index, c]:
            (protocol_job, (names[s.scene], s.index, s.X_WC, c, max_steps, seed, perturbation,
                            s.q))
            for s in sorted(sampled, key=lambda s: s.index) for c in controllers}

    def save(path: Path, run: dict) -> None:
        with atomic_path(path) as tmp:
            tmp.write_bytes(pickle.dumps(run))

    run_resumable(jobs, save, workers, engine, scheduler, desc="protocol runs")
    runs = sorted((pickle.loads(path.read_bytes()) for path in paths.values()),
                  key=lambda run: controllers.index(run["controller"]))  # (by row, then start)
    write_report(sampled, runs, controllers, out, loaded, distance_m, angle_deg)
    shutil.rmtree(parts, ignore_errors=True)
    return {"starts": sampled, "runs": runs}


def bin_edges(low: float, high: float, count: int = BINS) -> np.ndarray:
    return np.linspace(low, high, count + 1)


def bin_index(value: float, edges: np.ndarray) -> int:
    return int(np.clip(np.searchsorted(edges, value, side="right") - 1, 0, len(edges) - 2))


def rate_row(runs: list[dict]) -> list:
    """[runs, converged, rate %, Wilson low %, high %] of ``runs``."""
    n, k = len(runs), sum(r["converged"] for r in runs)
    low, high = wilson_interval(k, n)
    return [n, k, 100 * k / n if n else float("nan"), 100 * low, 100 * high]


def write_report(starts: list[Start], runs: list[dict], controllers, out: Path, scenes,
                 distance_m=None, angle_deg=None) -> None:
    """The protocol's tables (``starts``, ``runs``, ``summary``, ``bins``, ``scenes``) and its
    figure (``convergence``)."""
    from drake_base.figures import new_figure, save_figure

    kind = scenes[0].kind
    tolerance = tolerance_of(kind)
    arm = kind == "eye-in-hand"
    write_table(out / "starts", ["scene", "start", "distance_m", "angle_deg", "overlap",
                                 "x", "y", "z"] + (["q"] if arm else []),
                [[s.scene, s.index, s.distance_m, s.angle_deg, s.overlap, *s.X_WC[:3, 3]]
                 + ([" ".join(f"{x:.6f}" for x in s.q)] if arm else [])
                 for s in starts], "The protocol's starts")
    write_table(out / "runs", ["scene", "start", "controller", "initial_m", "initial_deg",
                               "status", "reason", "converged", "steps", "final_cm",
                               "final_deg", "step_ms_p50", "step_ms_p99", "step_ms_max"],
                [[r["scene"], r["start"], r["controller"], r["initial_t"], r["initial_r"],
                  r["status"], r["reason"], r["converged"], r["steps"], 100 * r["final_t"],
                  r["final_r"],
                  *_times(r["step_ms"])] for r in runs], "Every run of the protocol")
    header = ["controller", "runs", "converged", "rate_%", "wilson95_low_%", "wilson95_high_%",
              "diverged", "budget", "failed_not_diverged", "mean_steps_converged",
              "step_ms_p50", "step_ms_p99", "step_ms_max", "worker_ms_p99"]
    rows = []
    for c in controllers:
        mine = [r for r in runs if r["controller"] == c]
        failed = [r for r in mine if not r["converged"]]
        steps = [r["steps"] for r in mine if r["converged"]]
        times = np.concatenate([r["step_ms"] for r in mine]) if mine else np.zeros(0)
        # (the worker's time beside the step; runs saved before it was recorded have none)
        worker = np.concatenate([r.get("worker_ms", np.zeros(0)) for r in mine] + [[]])
        rows.append([c, *rate_row(mine), sum(r["status"] == "diverged" for r in mine),
                     sum(r["status"] == "budget" for r in mine),
                     sum(r["status"] != "diverged" for r in failed),
                     float(np.mean(steps)) if steps else float("nan"), *_times(times),
                     float(np.percentile(worker, 99)) if len(worker) else float("nan")])
    write_table(out / "summary", header, rows,
                f"Converged within {100 * tolerance[0]:g} cm / {tolerance[1]:g} deg over "
                f"{len(starts)} random starts ({len(scenes)} scenes), Wilson 95% intervals")
    if arm:
        robots = sorted({r["robot"] for r in runs})
        write_table(out / "robots", ["controller", "robot", "runs", "converged", "rate_%",
                                     "wilson95_low_%", "wilson95_high_%", "diverged",
                                     "joint_limit_steps", "singular_steps", "scaled_steps",
                                     "refused_steps"],
                    [[c, robot, *rate_row(mine), sum(r["status"] == "diverged" for r in mine),
                      *[sum(r["arm_events"][e] for r in mine) for e in ARM_EVENTS]]
                     for c in controllers for robot in robots
                     for mine in [[r for r in runs if r["controller"] == c
                                   and r["robot"] == robot]]],
                    "Convergence per robot; the arm's events summed over its runs (steps at a "
                    "joint limit, near a singular configuration, with the twist scaled down, "
                    "refused)")
    write_table(out / "scenes", ["controller", "scene", "runs", "converged", "rate_%",
                                 "wilson95_low_%", "wilson95_high_%"],
                [[c, scene.name, *rate_row([r for r in runs if r["controller"] == c
                                            and r["scene"] == scene.name])]
                 for c in controllers for scene in scenes], "Convergence per scene")
    default_distance, default_angle = default_ranges(kind)
    distance, angle = (distance_m or default_distance), (angle_deg or default_angle)
    d_edges, a_edges = bin_edges(*distance), bin_edges(*angle)
    by_start = {(s.scene, s.index): s for s in starts}
    cells = []
    for c in controllers:
        for i in range(BINS):
            for j in range(BINS):
                mine = [r for r in runs if r["controller"] == c
                        and bin_index(by_start[r["scene"], r["start"]].distance_m, d_edges) == i
                        and bin_index(by_start[r["scene"], r["start"]].angle_deg, a_edges) == j]
                cells.append([c, f"{d_edges[i]:.2f}-{d_edges[i + 1]:.2f}",
                              f"{a_edges[j]:.1f}-{a_edges[j + 1]:.1f}", *rate_row(mine)])
    write_table(out / "bins", ["controller", "distance_m", "angle_deg", "runs", "converged",
                               "rate_%", "wilson95_low_%", "wilson95_high_%"], cells,
                "Convergence by distance x angle bin (a scene's own ranges bin into the "
                "default ones)")
    fig, axes = new_figure(1, 2, figsize=(11, 4))
    plotted = []
    for axis, (label, edges, key) in zip(axes, (("distance to the goal (m)", d_edges,
                                                 "distance_m"),
                                                ("rotation from the goal (deg)", a_edges,
                                                 "angle_deg"))):
        centres = (edges[:-1] + edges[1:]) / 2
        for c in controllers:
            values = []
            for i in range(BINS):
                mine = [r for r in runs if r["controller"] == c and bin_index(
                    getattr(by_start[r["scene"], r["start"]], key), edges) == i]
                n, k, rate, low, high = rate_row(mine)
                values.append((rate, low, high))
                plotted.append([c, key, centres[i], n, rate, low, high])
            rate, low, high = np.array(values).T
            # (the interval's ends can sit a rounding error inside a 0% or 100% rate)
            below, above = np.maximum(rate - low, 0), np.maximum(high - rate, 0)
            axis.errorbar(centres, rate, yerr=[np.nan_to_num(below), np.nan_to_num(above)],
                          capsize=3, marker="o", label=c)
        axis.set_xlabel(label)
        axis.set_ylabel("converged (%)")
        axis.set_ylim(0, 102)
        axis.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    save_figure(fig, out / "convergence", ["controller", "binned_by", "bin_centre", "runs",
                                           "rate_%", "wilson95_low_%", "wilson95_high_%"],
                plotted, "Convergence rate against displacement (Wilson 95% intervals)")


def _times(step_ms: np.ndarray) -> list[float]:
    if len(step_ms) == 0:
        return [float("nan")] * 3
    return [float(np.median(step_ms)), float(np.percentile(step_ms, 99)), float(np.max(step_ms))]
