"""Every control law by name: the one list the CLI, the run and the benchmark read."""

from __future__ import annotations

from drake_rtvs.perception.coarse import CONTRAST_THRESHOLD, PLANAR_FRACTION

#: The controllers; ``rtvs`` is the method, the others the thesis's baselines (Table 3.2).
CONTROLLER_NAMES = ("rtvs", "dfvs", "deepmpcvs", "mpcnn", "photovs")

#: The thesis's configuration of the loop: dense flow alone, plain DCEM with its best sample
#: applied, the depth from the last two images, a 0.1 s period, and stopping at the first
#: photometric error below the threshold, the flow on the grey images, every grid point used.
THESIS = {"front_end": "flow", "dcem_velocity": "best", "settle_steps": 0, "dt": 0.1,
          "dcem_precondition": False, "depth_memory": 0.0, "flow_converged_px": 0.0,
          "stall_seconds": 0.0, "flow_input": "grey", "outlier_factor": 0.0,
          "limit_stop_seconds": 0.0, "depth_in_worker": False, "dcem_iterations": 1,
          "consistency_factor": 0.0, "colour_features": False, "carried_support": 0.0}

#: The default before the coarse phase's colour features and carried pose (grey features
#: alone, every new coarse pose taken): the rows measured on it keep it.
GREY_UNCARRIED = {"colour_features": False, "carried_support": 0.0}

#: The benchmark's rows, as ``ServoOptions`` fields: each controller with the defaults (a 0.02 s
#: control period, coarse phase on half-resolution SIFT matches in a worker thread (the goal's
#: features also from blurred copies of it), DCEM whitened, three of its iterations a step and
#: its mean velocity applied, the multi-view flow depth, settling, a settled image motion
#: converging too, the flow on normalised images, the points the interaction model cannot
#: explain or whose flow jumps from its prediction left out), the thesis's RTVS and DFVS (0.1 s,
#: dense flow alone, plain DCEM's best sample trained one iteration a step, two-view depth, the
#: first photometric crossing, the arm's limits outside the loop), one row per addition, each
#: the default without it (``rtvs-10hz``: a 0.1 s period; ``rtvs-no-precond``: plain DCEM;
#: ``rtvs-one-iteration``: one DCEM iteration a step, not three;
#: ``rtvs-two-view`` / ``dfvs-two-view``: the depth from the last two images; ``rtvs-no-coarse``:
#: no coarse phase; ``rtvs-best``: the best sample applied; ``rtvs-orb``: the coarse phase on ORB
#: instead of SIFT matches; ``rtvs-sift-sync``: the coarse pose from every full-resolution
#: image in the loop, the accuracy reference of the worker thread's; ``rtvs-grey-flow``: the
#: flow on the grey images as they are; ``rtvs-all-points``: every grid point in the law;
#: ``rtvs-no-consistency``: the points whose flow jumped from its prediction kept;
#: ``rtvs-depth-in-step``: the flow depth computed in the step, not one step late in a worker;
#: ``rtvs-light-flow``: DIS with 2 variational refinement iterations, not 5 (``dis-light``);
#: ``rtvs-short-hold``: entering the coarse phase without a pose, the camera holds still for
#: one more image, not 7 more with their matches pooled; ``rtvs-ratio-0.75``: the coarse
#: phase's matches by Lowe's ratio 0.75, not 0.8 (fewer matches under perturbed images);
#: ``rtvs-no-goal-blur``: the goal's features from the goal image alone, not also from copies
#: of it blurred by 0.75 and 1.5 px, at SIFT's default contrast threshold, not half of it;
#: ``rtvs-grey-features``: the coarse phase's full-resolution matching (the hold, a failed
#: estimate's retry) on the grey image alone, not also on the opponent colour channels
#: matched channel by channel (hue patterns of little brightness contrast);
#: ``rtvs-no-carried-pose``: every new coarse pose taken, not one that disagrees with the
#: carried pose kept out where the carried pose explains 80% as many of its matches (a
#: plane's twin solution of the essential matrix); ``rtvs-adaptive-contrast`` (an addition to
#: the earlier default, grey features and every pose taken, not the default): an image on
#: which the coarse phase's SIFT finds fewer than 400 of its 1000 keypoints detected again at
#: half and a quarter of the contrast threshold (plain, low-contrast views);
#: ``rtvs-planar`` (an addition to the earlier default): the coarse pose from a plane's
#: homography where one explains most of the essential matrix's inliers (a wall seen alone);
#: ``rtvs-no-limit-stop``: an arm held at a limit never stops the run), the arm's limits in
#: the loop, eye-in-hand (``rtvs-arm-centring``: joint centring in the null space;
#: ``rtvs-arm-dampers``: joint-limit velocity dampers; ``rtvs-arm-steering``: every twist
#: steered to the nearest feasible one; ``rtvs-arm``: all three), and
#: the depth ablations (raw flow depth without eq. 3.7, true depth, an oracle).
VARIANTS = {name: {"controller": name} for name in CONTROLLER_NAMES}
VARIANTS.update({
    "rtvs-thesis": {"controller": "rtvs", **THESIS},
    "rtvs-no-coarse": {"controller": "rtvs", "front_end": "flow"},
    "rtvs-best": {"controller": "rtvs", "dcem_velocity": "best"},
    "rtvs-orb": {"controller": "rtvs", "front_end": "orb-async"},
    "rtvs-sift-sync": {"controller": "rtvs", "front_end": "sift-coarse"},
    "rtvs-grey-flow": {"controller": "rtvs", "flow_input": "grey"},
    "rtvs-all-points": {"controller": "rtvs", "outlier_factor": 0.0},
    "rtvs-no-consistency": {"controller": "rtvs", "consistency_factor": 0.0},
    "rtvs-depth-in-step": {"controller": "rtvs", "depth_in_worker": False},
    "rtvs-light-flow": {"controller": "rtvs", "flow": "dis-light"},
    "rtvs-short-hold": {"controller": "rtvs", "coarse_hold_images": 2},
    "rtvs-ratio-0.75": {"controller": "rtvs", "match_ratio": 0.75},
    "rtvs-no-goal-blur": {"controller": "rtvs", "goal_blur_sigmas": (),
                          "contrast_threshold": CONTRAST_THRESHOLD},
    "rtvs-grey-features": {"controller": "rtvs", "colour_features": False},
    "rtvs-no-carried-pose": {"controller": "rtvs", "carried_support": 0.0},
    "rtvs-adaptive-contrast": {"controller": "rtvs", **GREY_UNCARRIED, "min_keypoints": 400},
    "rtvs-planar": {"controller": "rtvs", **GREY_UNCARRIED,
                    "planar_fraction": PLANAR_FRACTION},
    "dfvs-thesis": {"controller": "dfvs", **THESIS},
    "rtvs-10hz": {"controller": "rtvs", "dt": 0.1},
    "rtvs-no-precond": {"controller": "rtvs", "dcem_precondition": False},
    "rtvs-one-iteration": {"controller": "rtvs", "dcem_iterations": 1},
    "rtvs-two-view": {"controller": "rtvs", "depth_memory": 0.0},
    "dfvs-two-view": {"controller": "dfvs", "depth_memory": 0.0},
    "rtvs-arm-centring": {"controller": "rtvs", "arm_centring": 1.0},
    "rtvs-arm-dampers": {"controller": "rtvs", "arm_dampers": 0.2},
    "rtvs-arm-steering": {"controller": "rtvs", "arm_steering": True},
    "rtvs-arm": {"controller": "rtvs", "arm_centring": 1.0, "arm_dampers": 0.2,
                 "arm_steering": True},
    "rtvs-no-limit-stop": {"controller": "rtvs", "limit_stop_seconds": 0.0},
    "rtvs-raw": {"controller": "rtvs", "depth": "flow"},
    "rtvs-true": {"controller": "rtvs", "depth": "true"},
})

#: The rows of results/rtvs/{multiview,precond,rate50} and results/rtvs_protocol, measured
#: before their additions became the default, kept under their names so those commands still
#: reproduce them; not among :data:`BENCHMARK_ROWS` (``rtvs-50hz`` and
#: ``rtvs-colour-carried-pose`` are now ``rtvs`` itself; ``rtvs-blurred-goal`` is the
#: default before the colour features and the carried pose; ``rtvs-carried-pose`` and
#: ``rtvs-colour-features`` each its one addition, now ``rtvs-grey-features`` and
#: ``rtvs-no-carried-pose``).
EARLIER_ROWS = {
    "rtvs-multiview": {"controller": "rtvs", "dt": 0.1, "dcem_precondition": False},
    "dfvs-multiview": {"controller": "dfvs", "dt": 0.1},
    "rtvs-precond": {"controller": "rtvs", "dt": 0.1, "depth_memory": 0.0},
    "rtvs-50hz": {"controller": "rtvs"},
    "rtvs-blurred-goal": {"controller": "rtvs", **GREY_UNCARRIED},
    "rtvs-carried-pose": {"controller": "rtvs", "colour_features": False},
    "rtvs-colour-features": {"controller": "rtvs", "carried_support": 0.0},
    "rtvs-colour-carried-pose": {"controller": "rtvs"},
}
#: The benchmark's rows by default.
BENCHMARK_ROWS = tuple(VARIANTS)
VARIANTS.update(EARLIER_ROWS)


def law_class(name: str) -> type:
    """The class of controller ``name``."""
    if name not in CONTROLLER_NAMES:
        raise ValueError(f"unknown controller {name!r}; choose one of "
                         f"{', '.join(CONTROLLER_NAMES)}")
    from drake_rtvs.control import baselines, laws  # torch loads on demand (the CLI's --help)

    return {"rtvs": laws.RtvsLaw, "dfvs": laws.DfvsLaw, "deepmpcvs": baselines.HorizonMpcLaw,
            "mpcnn": baselines.MpcNnLaw, "photovs": baselines.PhotometricLaw}[name]


def make_law(name: str, *args, **kwargs):
    """The law ``name`` built with ``args`` (intrinsics, goal image, step scale, options)."""
    return law_class(name)(*args, **kwargs)
