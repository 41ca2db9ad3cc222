"""``drake-rtvs``: real-time flow-based visual servoing (RTVS) in Drake."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from drake_base.atomic_io import check_writable
from drake_base.cli_support import (
    add_subcommand,
    apply_robots_files,
    nonnegative_float,
    positive_float,
    positive_int,
    run_main,
)
from drake_base.progress import progress_bar
from drake_base.reproduce import add_reproduce_arguments, results_folder, run_stages

#: The command's name.
PROG = "drake-rtvs"


def _quiet_torch() -> None:
    import torch

    torch.set_num_threads(1)  # the controller's tensors are tiny: threads only add overhead


def _cmd_scenes(args) -> int:
    from drake_rtvs.scenes.scene import SCENE_KINDS, load_scene, shipped_scenes
    from drake_rtvs.se3 import pose_error

    for kind in SCENE_KINDS:
        print(f"{kind} camera:")
        for name in shipped_scenes(kind):
            scene = load_scene(name)
            t, r = pose_error(scene.X_WC_initial, scene.X_WC_goal)
            robot = "" if scene.arm is None else f"[{scene.arm.robot}] "
            print(f"  {name:<18} {t:5.2f} m {r:5.1f} deg  {robot}{scene.config.description}")
    return 0


def _cmd_make_scenes(args) -> int:
    from pathlib import Path

    from drake_rtvs.scenes.make_scenes import make_scenes

    for path in make_scenes(Path(args.out_dir)):
        print(f"wrote {path}")
    return 0


def _cmd_make_rooms(args) -> int:
    from pathlib import Path

    from drake_rtvs.scenes.random_rooms import write_random_rooms

    paths = write_random_rooms(args.count, args.seed, Path(args.out_dir))
    for path in paths:
        print(f"wrote {path}")
    if args.sheet:
        from drake_rtvs.scenes.random_rooms import write_view_sheet

        print(f"wrote {write_view_sheet(paths, Path(args.sheet))} (goal and start views)")
    return 0


def _cmd_make_eye_in_hand_scene(args) -> int:
    from drake_base.cli_options import from_args
    from drake_rtvs.scenes.eye_in_hand_scene import EyeInHandSceneConfig, write_eye_in_hand_scene
    from drake_rtvs.scenes.scene import load_scene

    config = from_args(EyeInHandSceneConfig, args)
    check_writable(config.out)
    path, numbers = write_eye_in_hand_scene(config)
    load_scene(str(path))  # the written scene loads
    print(f"wrote {path} (and its textures/): q_goal {numbers['q_goal']}, look-at "
          f"{[round(v, 4) for v in numbers['look_at']]}, start {100 * numbers['distance_m']:.1f} "
          f"cm, {numbers['angle_deg']:.1f} deg from the goal camera")
    return 0


def _cmd_servo(args) -> int:
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.servo import ServoOptions, run_servo

    _quiet_torch()
    scene = load_scene(args.scene)
    check_writable(args.out)
    if args.html:
        check_writable(args.html, "--html")
    if args.video:
        from drake_rtvs.reports.video import check_video_path

        check_writable(check_video_path(args.video, "--video"), "--video")
    options = ServoOptions(controller=args.controller, depth=args.depth, flow=args.flow,
                           flow_input=args.flow_input, outlier_factor=args.outlier_factor,
                           consistency_factor=args.consistency_factor,
                           depth_in_worker=args.depth_in_worker, max_steps=args.max_steps,
                           noise=args.noise, seed=args.seed,
                           front_end=args.front_end, dcem_velocity=args.dcem_velocity,
                           coarse_hold_images=args.coarse_hold_images,
                           match_ratio=args.match_ratio,
                           goal_blur_sigmas=tuple(args.goal_blur_sigmas),
                           contrast_threshold=args.contrast_threshold,
                           min_keypoints=args.min_keypoints,
                           colour_features=args.colour_features,
                           planar_fraction=args.planar_fraction,
                           carried_support=args.carried_support,
                           settle_steps=args.settle_steps, depth_memory=args.depth_memory,
                           dcem_precondition=args.dcem_precondition,
                           dcem_iterations=args.dcem_iterations, dt=args.dt,
                           arm_centring=args.arm_centring, arm_dampers=args.arm_dampers,
                           arm_steering=args.arm_steering,
                           limit_stop_seconds=args.limit_stop_seconds,
                           **perturbation_options(args))
    bar = progress_bar(total=args.max_steps, desc=f"{args.controller} on {scene.name}",
                       unit="step")

    def progress(n, error):
        bar.set_postfix(photometric=f"{error:.0f}", refresh=False)
        bar.update(n - bar.n)  # redraws no more often than the bar's interval

    run = run_servo(scene, options, progress)
    bar.close()
    # The replay and the video first, the run file last: a failure leaves no run file behind.
    if args.html:
        from drake_rtvs.reports.replay import write_run_html

        try:
            write_run_html(scene, run.X_WC, args.html, options.dt, q=run.q)
        except RuntimeError as e:  # Drake refusing the scene's models: name them, no traceback
            raise ValueError(f"--html: the replay of scene {scene.name!r} could not be built "
                             f"(nothing written): {e}") from None
    if args.video:
        from drake_rtvs.reports.video import write_run_video

        written = write_run_video(scene, args.video, run.X_WC, run.photometric_error, q=run.q)
        print(f"wrote {written}")
    run.save(args.out)
    control_ms = 1e3 * float(_median(run.t_control))
    flow_ms = 1e3 * float(_median(run.t_flow))
    reason = f" ({run.meta['stop_reason']})" if run.status == "diverged" else ""
    print(f"{run.status}{reason} after {run.steps} steps: final error "
          f"{100 * run.final_translation_error:.1f} cm, {run.final_rotation_error_deg:.2f} deg "
          f"(from {run.initial_translation_error:.2f} m, {run.initial_rotation_error_deg:.1f} deg);"
          f" controller median {control_ms:.2f} ms, flow {flow_ms:.1f} ms; wrote {args.out}")
    if run.q is not None:
        events = ", ".join(f"{k} {v}" for k, v in run.meta["arm_events"].items())
        print(f"arm {scene.arm.robot}: within joint limits {run.meta['within_joint_limits']}; "
              f"{events}; smallest Jacobian singular value {run.meta['min_singular_value']:.3f}")
    return 0 if run.status == "converged" else 3


def perturbation_options(args) -> dict:
    """The ``ServoOptions`` fields of :func:`add_perturbation_arguments`' flags."""
    return {"perturb": args.perturb, "perturb_seed": args.perturb_seed,
            "focal_error": args.focal_error, "principal_error": args.principal_error,
            "hand_eye_error": args.hand_eye_error}


def add_perturbation_arguments(p) -> None:
    """``--perturb``, ``--perturb-seed``, ``--focal-error``, ``--principal-error``."""
    from drake_rtvs.perception.perturbations import ALL, PERTURBATIONS, parse_perturbations

    def perturbations(text: str) -> tuple[str, ...]:
        try:
            return parse_perturbations(text)
        except ValueError as e:
            raise argparse.ArgumentTypeError(str(e)) from None

    p.add_argument("--perturb", type=perturbations, default=(), metavar="NAME[,NAME...]",
                   help=f"perturb the current image (the goal stays clean): "
                        f"{', '.join(PERTURBATIONS)}, or {ALL}")
    p.add_argument("--perturb-seed", type=int, default=0,
                   help="seed of the perturbations' draws (and of the calibration errors' "
                        "directions)")
    p.add_argument("--focal-error", type=float, default=0.0,
                   help="the controller's focal length is off by this fraction (e.g. 0.1)")
    p.add_argument("--principal-error", type=nonnegative_float, default=0.0,
                   help="the controller's principal point is off by this many pixels")

    def metres_degrees(text: str) -> tuple[float, float]:
        parts = text.split(",")
        if len(parts) != 2:
            raise argparse.ArgumentTypeError(f"{text!r} must be M,DEG (e.g. 0.01,1)")
        return nonnegative_float(parts[0]), nonnegative_float(parts[1])

    p.add_argument("--hand-eye-error", type=metres_degrees, default=(0.0, 0.0), metavar="M,DEG",
                   help="eye-in-hand: the camera mount the arm's differential IK uses is off by "
                        "M metres and DEG degrees")


def _unit_fraction(text: str) -> float:
    value = nonnegative_float(text)
    if value > 1.0:
        raise argparse.ArgumentTypeError(f"{text!r} must be in [0, 1]")
    return value


def _nonnegative_int(text: str) -> int:
    return 0 if text.strip() == "0" else positive_int(text)


def _median(values):
    import numpy as np

    return np.median(values) if len(values) else float("nan")


def _cmd_benchmark(args) -> int:
    from drake_rtvs.reports.benchmark import run_benchmark

    _quiet_torch()
    run_benchmark(args.scenes, args.controllers, args.out_dir, noise=args.noise,
                  max_steps=args.max_steps, workers=args.workers, seed=args.seed,
                  kind="eye-in-hand" if args.eye_in_hand else "free",
                  noise_controllers=args.noise_controllers, videos=args.videos,
                  perturbation=perturbation_options(args))
    return 0


def _cmd_protocol(args) -> int:
    from drake_rtvs.reports.protocol import run_protocol

    _quiet_torch()
    result = run_protocol(args.scenes, args.controllers, args.out_dir, starts=args.starts,
                          seed=args.seed, distance_m=args.distance, angle_deg=args.angle,
                          min_overlap=args.min_overlap, max_steps=args.max_steps,
                          workers=args.workers, engine=args.engine, scheduler=args.scheduler,
                          perturbation=perturbation_options(args),
                          kind="eye-in-hand" if args.eye_in_hand else "free")
    print((Path(args.out_dir) / "summary.md").read_text())
    print(f"{len(result['runs'])} runs; tables and convergence.png in {args.out_dir}")
    return 0


def _cmd_demo(args) -> int:
    from drake_rtvs.reports.demo import run_demo

    _quiet_torch()
    run_demo(args.out_dir, scene=args.scene)
    return 0


def _cmd_reproduce(args) -> int:
    from drake_rtvs.reports.reproduce import stages

    return run_stages(main, stages(args.quick), results_folder(args.out_dir, args.quick),
                      args.quick)


def build_parser() -> argparse.ArgumentParser:
    from drake_base.cli_options import add_options
    from drake_rtvs.control.dcem import APPLY_MODES
    from drake_rtvs.control.laws import FRONT_ENDS
    from drake_rtvs.control.registry import (
        BENCHMARK_ROWS,
        CONTROLLER_NAMES,
        EARLIER_ROWS,
        VARIANTS,
    )
    from drake_rtvs.perception.flow import FLOW_INPUTS
    from drake_rtvs.perception.flow_depth import DEPTH_MODES
    from drake_rtvs.scenes.eye_in_hand_scene import EyeInHandSceneConfig
    from drake_rtvs.servo import ServoOptions

    defaults = ServoOptions()
    parser = argparse.ArgumentParser(prog=PROG, description=__doc__)
    sub = parser.add_subparsers(title="subcommands", metavar="COMMAND")
    p = add_subcommand(sub, "scenes", "list the shipped scenes")
    p.set_defaults(func=_cmd_scenes)

    p = add_subcommand(sub, "make-scenes", "regenerate the shipped scenes and their textures")
    p.add_argument("--out-dir", default="models/scenes", help="folder for the scene files")
    p.set_defaults(func=_cmd_make_scenes)

    p = add_subcommand(sub, "make-rooms",
                       "write random textured rooms, textures and starts the shipped scenes "
                       "never use, for held-out evaluation (scene files for servo, benchmark "
                       "and protocol)")
    p.add_argument("--count", type=int, default=8, help="rooms to write")
    p.add_argument("--seed", type=int, default=0, help="seed of the rooms and their starts")
    p.add_argument("--out-dir", default="out/rooms", help="folder for the scene files")
    p.add_argument("--sheet", metavar="PNG", help="also write every room's goal and start "
                                                  "views into this picture")
    p.set_defaults(func=_cmd_make_rooms)

    p = add_subcommand(sub, "make-eye-in-hand-scene",
                       "write an eye-in-hand scene for any arm: a desk under the goal camera "
                       "(from a goal configuration or a look-at point), the start displaced")
    add_options(p, EyeInHandSceneConfig)
    p.set_defaults(func=_cmd_make_eye_in_hand_scene)

    p = add_subcommand(sub, "servo", "servo the camera to a scene's goal image")
    p.add_argument("--scene", required=True,
                   help="a shipped scene's name or a YAML path (free camera or eye-in-hand)")
    p.add_argument("--controller", default="rtvs", choices=CONTROLLER_NAMES,
                   help="control law (rtvs is the method)")
    p.add_argument("--depth", choices=DEPTH_MODES, default=defaults.depth,
                   help="flow depth with eq. 3.7 (the method), raw flow depth, or true depth")
    p.add_argument("--flow", default=defaults.flow,
                   help="optical flow: dis, dis-light, dis-ultrafast, dis-medium, farneback, or "
                        "module:function")
    p.add_argument("--flow-input", choices=FLOW_INPUTS, default=defaults.flow_input,
                   help="the images the flow compares: normalised (smoothed, locally "
                        "contrast-normalised: robust to gain, shading, noise and blur) or grey "
                        "(as they are, the thesis)")
    p.add_argument("--outlier-factor", type=nonnegative_float, default=defaults.outlier_factor,
                   help="leave out the grid points whose flow residual, after a least-squares "
                        "fit of the camera motion, exceeds this many times the median "
                        "(occluders, depth outliers); 0: every point, the thesis")
    p.add_argument("--consistency-factor", type=nonnegative_float,
                   default=defaults.consistency_factor,
                   help="leave out the grid points whose flow to the goal moved from its "
                        "prediction (the last flow less the commanded step's image motion) by "
                        "more than this many times the median: an occluder's guessed flow "
                        "jumps; 0: every point, the thesis")
    p.add_argument("--depth-in-worker", action=argparse.BooleanOptionalAction,
                   default=defaults.depth_in_worker,
                   help="compute each image's flow depth in a worker thread and use it from "
                        "the next step on, off the step's critical path (--no-depth-in-worker: "
                        "in the step, the thesis)")
    p.add_argument("--arm-centring", type=nonnegative_float, default=defaults.arm_centring,
                   help="eye-in-hand: joint centring in the differential IK's null space, the "
                        "joints drifting to the middle of their ranges at this rate (1/s; a "
                        "redundant arm); 0: none")
    p.add_argument("--arm-dampers", type=nonnegative_float, default=defaults.arm_dampers,
                   help="eye-in-hand: within this distance (rad) of a position limit a joint "
                        "slows toward it, arriving at rest; 0: none")
    p.add_argument("--arm-steering", action=argparse.BooleanOptionalAction,
                   default=defaults.arm_steering,
                   help="eye-in-hand: every twist becomes the joint velocity within the limits "
                        "whose camera velocity is nearest it (steered), not the twist scaled "
                        "down")
    p.add_argument("--limit-stop-seconds", type=nonnegative_float,
                   default=defaults.limit_stop_seconds,
                   help="eye-in-hand: stop a run, diverged, once the arm has been held at a "
                        "joint limit or near a singular configuration this long (s) while the "
                        "image error grows; 0: never")
    p.add_argument("--out", required=True, help="RUN.npz to write")
    p.add_argument("--html", default=None, help="also write a Meshcat replay")
    p.add_argument("--video", default=None,
                   help="also write a video of the camera's view (goal | current | difference "
                        "per step): .mp4, .avi, or an animated .gif / .png")
    p.add_argument("--max-steps", type=positive_int, default=defaults.max_steps,
                   help="control-step budget")
    p.add_argument("--noise", type=nonnegative_float, default=defaults.noise,
                   help="actuation noise sigma per axis (m/s, rad/s)")
    p.add_argument("--seed", type=int, default=defaults.seed,
                   help="seed of the controller and the noise")
    p.add_argument("--front-end", choices=FRONT_ENDS, default=defaults.front_end,
                   help="flow: dense flow alone (the thesis); sift-async / orb-async: a "
                        "pose-based phase on feature matches first, handing over to the flow "
                        "near the goal, estimated in a worker thread from half-resolution "
                        "images; sift-coarse / orb-coarse: the same from every full-resolution "
                        "image, in the loop")
    p.add_argument("--coarse-hold-images", type=positive_int,
                   default=defaults.coarse_hold_images,
                   help="sift-async / orb-async: entering the coarse phase without a pose, the "
                        "camera holds still for up to this many images, their feature matches "
                        "pooled, before handing over to the dense flow (1: the entry image "
                        "alone)")
    p.add_argument("--match-ratio", type=float, default=defaults.match_ratio,
                   help="sift-* / orb-*: Lowe's ratio of the coarse phase's feature matches, in "
                        "(0, 1]; higher keeps more matches (and more wrong ones)")
    p.add_argument("--goal-blur-sigmas", type=positive_float, nargs="*",
                   default=list(defaults.goal_blur_sigmas), metavar="SIGMA",
                   help="sift-* / orb-*: also detect the goal's features on copies of it "
                        "blurred by Gaussians of these sigmas (px), which a blurred or "
                        "defocused image matches (none: the goal image alone)")
    p.add_argument("--contrast-threshold", type=positive_float,
                   default=defaults.contrast_threshold,
                   help="sift-*: SIFT's contrast threshold in the coarse phase (lower keeps "
                        "the weaker keypoints of a blurred, noisy or dim image)")
    p.add_argument("--min-keypoints", type=_nonnegative_int, default=defaults.min_keypoints,
                   help="sift-*: an image on which SIFT finds fewer keypoints is detected again "
                        "at half and a quarter of the contrast threshold (0: once)")
    p.add_argument("--colour-features", action=argparse.BooleanOptionalAction,
                   default=defaults.colour_features,
                   help="sift-*: the coarse phase's full-resolution matching (the hold, a "
                        "failed estimate's retry) also on the opponent colour channels, "
                        "matched channel by channel (a hue pattern of little brightness "
                        "contrast)")
    p.add_argument("--planar-fraction", type=_unit_fraction, default=defaults.planar_fraction,
                   help="sift-*: the coarse pose from a plane's homography where one explains "
                        "at least this fraction of the essential matrix's inliers (0: never)")
    p.add_argument("--carried-support", type=_unit_fraction, default=defaults.carried_support,
                   help="sift-async: a new coarse pose that disagrees with the carried one is "
                        "dropped where the carried pose explains at least this fraction of the "
                        "matches the new one explains (its geometry kept, its scale measured "
                        "again; 0: every new pose taken)")
    p.add_argument("--dcem-velocity", choices=APPLY_MODES, default=defaults.dcem_velocity,
                   help="rtvs's applied velocity: mean (the DCEM mean's direction, scaled to the "
                        "flow loss's minimum) or best (the best sample, the thesis)")
    p.add_argument("--settle-steps", type=_nonnegative_int, default=defaults.settle_steps,
                   help="stop below the photometric threshold once the error has not improved "
                        "by 10%% for this many steps; 0 stops at the first crossing, the "
                        "thesis (steps)")
    p.add_argument("--dcem-precondition", action=argparse.BooleanOptionalAction,
                   default=defaults.dcem_precondition,
                   help="rtvs: sample and train DCEM in whitened velocity coordinates, so one "
                        "Adam step gains on every mode of the flow loss alike (--no-...: plain "
                        "DCEM, the thesis)")
    p.add_argument("--dcem-iterations", type=positive_int, default=defaults.dcem_iterations,
                   help="rtvs: DCEM's sample-and-train iterations per control step before the "
                        "velocity is read off (1: the thesis)")
    p.add_argument("--dt", type=positive_float, default=defaults.dt,
                   help="control period (s); the thesis's loop ran at about 0.1")
    p.add_argument("--depth-memory", type=nonnegative_float, default=defaults.depth_memory,
                   help="flow depth over the recent steps, forgotten as the camera moves this "
                        "fraction of the scene depth (e.g. 0.05); 0: the last two images alone, "
                        "the thesis")
    add_perturbation_arguments(p)
    p.set_defaults(func=_cmd_servo)

    p = add_subcommand(sub, "benchmark", "Tables 3.1-3.4 and Figs. 3.3-3.6. Resumes: each "
                       "finished run is kept in OUT_DIR/benchmark.parts/ until every table is "
                       "written, and a rerun with the same --max-steps and --seed runs only the "
                       "missing ones (other settings are refused)")
    p.add_argument("--scenes", nargs="+", default=None,
                   help="scene names or YAML paths (default: every shipped free-camera scene, "
                        "or with --eye-in-hand every shipped eye-in-hand scene)")
    p.add_argument("--eye-in-hand", action="store_true",
                   help="without --scenes: the shipped eye-in-hand scenes (camera on an arm)")
    p.add_argument("--controllers", nargs="+", default=list(BENCHMARK_ROWS),
                   choices=list(VARIANTS),
                   help="benchmark rows (rtvs-raw / rtvs-true: depth ablations; "
                        f"{', '.join(EARLIER_ROWS)}: rows of earlier results, not run by "
                        "default)")
    p.add_argument("--out-dir", default="out/rtvs_benchmark",
                   help="folder for the tables and figures")
    p.add_argument("--noise", type=nonnegative_float, nargs="+", default=[0.05, 0.1],
                   help="sigmas of the Table 3.4 noisy RTVS runs, one row each (m/s, rad/s "
                        "per axis)")
    p.add_argument("--noise-controllers", nargs="+", default=["rtvs"], choices=list(VARIANTS),
                   help="rows that also run with each --noise sigma (among --controllers)")
    p.add_argument("--max-steps", type=positive_int, default=defaults.max_steps,
                   help="control-step budget per run")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="parallel processes (default: all cores)")
    p.add_argument("--seed", type=int, default=0, help="seed of the controllers and the noise")
    p.add_argument("--videos", action=argparse.BooleanOptionalAction, default=True,
                   help="a video of the camera's view of the first row's run on each scene "
                        "(OUT_DIR/videos/SCENE_ROW.mp4)")
    add_perturbation_arguments(p)
    p.set_defaults(func=_cmd_benchmark)

    from drake_base.parallel import ENGINES
    from drake_rtvs.reports.protocol import (
        ANGLE_DEG,
        ARM_ANGLE_DEG,
        ARM_DISTANCE_M,
        ARM_TOLERANCE,
        CONTROLLERS,
        DISTANCE_M,
        MIN_OVERLAP,
    )

    p = add_subcommand(sub, "protocol", "convergence over seeded random starts around each "
                       "scene's goal, with Wilson intervals, by distance x angle; resumes from "
                       "OUT_DIR/protocol.parts/ (other settings are refused)")
    p.add_argument("--scenes", nargs="+", default=None,
                   help="scene names or YAML paths, all free-camera or all eye-in-hand "
                        "(default: every shipped one of the kind)")
    p.add_argument("--eye-in-hand", action="store_true",
                   help="the shipped eye-in-hand scenes by default: starts are arm "
                        f"configurations, {ARM_DISTANCE_M[0]:g}-{ARM_DISTANCE_M[1]:g} m and "
                        f"{ARM_ANGLE_DEG[0]:g}-{ARM_ANGLE_DEG[1]:g} deg, converged within "
                        f"{100 * ARM_TOLERANCE[0]:g} cm / {ARM_TOLERANCE[1]:g} deg")
    p.add_argument("--controllers", nargs="+", default=list(CONTROLLERS), choices=list(VARIANTS),
                   help="benchmark rows to run from every start")
    p.add_argument("--starts", type=positive_int, default=25, help="random starts per scene")
    p.add_argument("--seed", type=int, default=0, help="seed of the starts and the controllers")
    p.add_argument("--distance", type=nonnegative_float, nargs=2, default=None,
                   metavar=("LOW", "HIGH"),
                   help=f"start distance range (m; default {DISTANCE_M[0]:g} {DISTANCE_M[1]:g}, "
                        "or the scene's own protocol.distance_m)")
    p.add_argument("--angle", type=nonnegative_float, nargs=2, default=None,
                   metavar=("LOW", "HIGH"),
                   help=f"start rotation range (deg; default {ANGLE_DEG[0]:g} {ANGLE_DEG[1]:g}, "
                        "or the scene's own protocol.angle_deg)")
    p.add_argument("--min-overlap", type=nonnegative_float, default=MIN_OVERLAP,
                   help="share of the goal view's surface the start image must see (0-1)")
    p.add_argument("--max-steps", type=positive_int, default=defaults.max_steps,
                   help="control-step budget per run")
    p.add_argument("--out-dir", default="out/rtvs_protocol", help="folder for the tables")
    p.add_argument("--workers", type=positive_int, default=None,
                   help="parallel processes (default: all cores)")
    p.add_argument("--engine", default="local", choices=ENGINES,
                   help="local process pool or a dask.distributed cluster")
    p.add_argument("--scheduler", default=None,
                   help="dask scheduler address (default: $DASK_SCHEDULER_ADDRESS or a local "
                        "cluster)")
    add_perturbation_arguments(p)
    p.set_defaults(func=_cmd_protocol)

    p = add_subcommand(sub, "reproduce", "every RTVS table and figure, stage by stage (resumes)")
    add_reproduce_arguments(p, "two scenes, rtvs and dfvs, a short budget")
    p.set_defaults(func=_cmd_reproduce)

    p = add_subcommand(sub, "demo", "RTVS and DFVS on one scene: comparison, replay, error plot")
    p.add_argument("--scene", default="gallery_easy", help="a shipped scene's name or YAML path")
    p.add_argument("--out-dir", default="out/rtvs_demo", help="folder for the outputs")
    p.set_defaults(func=_cmd_demo)
    return parser


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    apply_robots_files(PROG, argv)
    return run_main(build_parser(), argv)
