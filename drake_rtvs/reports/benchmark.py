"""The RTVS benchmark (thesis Tables 3.1-3.4, Figs. 3.3 and 3.6): every controller on the same
scenes, camera, flow and stopping rule, scenes in parallel processes.

Rows are the :data:`VARIANTS` (``rtvs``, the default loop; ``rtvs-thesis``, the thesis's
configuration; one row per addition and per depth ablation; the baselines). Runs that do not
converge are reported with their status, never dropped. ``iterations`` counts the steps until
the run stopped (settled); ``iterations_to_500`` those until the error first fell below the
threshold, the thesis's count.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np

from drake_base.parallel import run_parallel, run_resumable
from drake_base.tables import finite_mean as _mean
from drake_base.tables import to_markdown, write_table
from drake_rtvs.control.registry import VARIANTS
from drake_rtvs.perception.photometric import CONVERGED


def servo_job(scene_name: str, variant: str, noise: float, max_steps: int, seed: int,
              perturbation: dict | None = None) -> dict:
    import torch

    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.servo import ServoOptions, render_at, render_goal, run_servo

    torch.set_num_threads(1)
    if variant not in VARIANTS:
        raise ValueError(f"unknown controller {variant!r}; choose from {', '.join(VARIANTS)}")
    scene = load_scene(scene_name)
    run = run_servo(scene, ServoOptions(**VARIANTS[variant], noise=noise, max_steps=max_steps,
                                        seed=seed, **(perturbation or {})))
    below = np.flatnonzero(run.photometric_error < CONVERGED)
    final = render_at(scene, run.X_WC[-1]) if run.q is None else render_at(scene, q=run.q[-1])
    arm = {} if run.q is None else {
        "q": run.q, "within_limits": run.meta["within_joint_limits"], **run.meta["arm_events"]}
    return {"scene": scene_name, "controller": variant, "noise": noise, "status": run.status,
            "steps": run.steps,
            "steps_to_threshold": int(below[0]) if len(below) else float("nan"),
            "t_control": run.t_control, "t_flow": run.t_flow,
            "photometric_error": run.photometric_error, "X_WC": run.X_WC,
            "initial_t": run.initial_translation_error, "initial_r": run.initial_rotation_error_deg,
            "final_t": run.final_translation_error, "final_r": run.final_rotation_error_deg,
            "length": run.trajectory_length, "velocity": run.velocity, "loss": run.loss,
            # Fig. 3.5: the images at termination and at the goal (half resolution)
            "final_image": final[0][::2, ::2], "goal_image": render_goal(scene)[0][::2, ::2],
            **arm}


def depth_mse_job(scene_name: str) -> dict:
    """Table 3.1: scale-aligned MSE of the two-view inverse-depth proxy against the truth, raw
    and normalised, for a small known step from the scene's initial pose (eye-in-hand: the
    arm's differential-IK step for that twist, and the camera motion it delivers)."""
    from drake_rtvs.perception.flow import make_flow
    from drake_rtvs.perception.flow_depth import (
        inverse_depth_from_image,
        normalise,
        scale_aligned_mse,
        two_view_inverse_depth,
    )
    from drake_rtvs.perception.interaction import interaction_matrix, pixel_grid, sample_flow
    from drake_rtvs.scenes.scene import load_scene
    from drake_rtvs.scenes.scene_builder import intrinsics
    from drake_rtvs.se3 import apply_twist
    from drake_rtvs.servo import render_at

    scene = load_scene(scene_name)
    k = intrinsics(scene)
    step = np.array([0.03, 0.01, 0.02, 0.0, 0.01, 0.0])
    if scene.arm is None:
        first, _ = render_at(scene, scene.X_WC_initial)
        second, depth = render_at(scene, apply_twist(scene.X_WC_initial, step, 1.0))
    else:
        from drake_rtvs.eye_in_hand import camera_kinematics

        arm = camera_kinematics(scene.arm.robot, scene.arm.X_FC)
        q0 = scene.arm.q_initial
        dt = 0.1
        moved = arm.step(q0, np.zeros_like(q0), step / dt, dt)
        X, J = arm.pose_and_jacobian(q0)
        V = J @ moved.v * dt  # [w; v] in world, the motion the arm delivers (first order)
        step = np.r_[X[:3, :3].T @ V[3:], X[:3, :3].T @ V[:3]]
        first, _ = render_at(scene, q=q0)
        second, depth = render_at(scene, q=moved.q_next)
    rows, cols = pixel_grid(k)
    flow = sample_flow(make_flow("dis")(first, second), rows, cols)
    rho = two_view_inverse_depth(flow, interaction_matrix(k, rows, cols, np.ones(len(rows))),
                                 step)
    truth = inverse_depth_from_image(depth[rows, cols], k.near, k.far)
    return {"scene": scene_name, "raw": scale_aligned_mse(rho, truth),
            "normalised": scale_aligned_mse(normalise(rho), truth)}


def video_job(scene_name: str, path: str, X_WC, photometric_error, q) -> str:
    """The video of one finished run (:func:`drake_rtvs.reports.video.write_run_video`)."""
    from drake_rtvs.reports.video import write_run_video
    from drake_rtvs.scenes.scene import load_scene

    return str(write_run_video(load_scene(scene_name), path, X_WC, photometric_error, q=q))


def run_benchmark(scenes, controllers, out_dir, noise: float | list[float] = 0.1,
                  max_steps: int = 3000, workers: int | None = None, seed: int = 0,
                  kind: str = "free", noise_controllers=("rtvs",), videos: bool = True,
                  perturbation: dict | None = None) -> dict:
    """Runs every controller on every scene (and those of ``noise_controllers`` among them with
    each actuation ``noise`` sigma > 0, Table 3.4), writes the tables and figures into
    ``out_dir``, and with ``videos`` the first row's run on each scene as a video of the
    camera's view (``videos/SCENE_ROW.mp4``). ``perturbation`` (``ServoOptions`` fields:
    ``perturb``, ``perturb_seed``, ``focal_error``, ``principal_error``) applies to every run.
    Without ``scenes``, the shipped scenes of ``kind`` ("free" or "eye-in-hand")."""
    from drake_rtvs.scenes.scene import load_scene, shipped_scenes

    scenes = list(scenes or shipped_scenes(kind))
    for name in scenes:
        load_scene(name)  # bad names fail before any work
    for c in [*controllers, *noise_controllers]:
        if c not in VARIANTS:
            raise ValueError(f"unknown controller {c!r}; choose from {', '.join(VARIANTS)}")
    absent = [c for c in noise_controllers if c not in controllers]
    if absent and any(sigma > 0 for sigma in np.atleast_1d(noise).tolist()):
        raise ValueError(f"noise controllers {absent} are not among the controllers "
                         f"{list(controllers)}: a noisy row needs its noise-free row")
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    perturbation = dict(perturbation or {})
    if perturbation:
        from drake_rtvs.servo import ServoOptions

        ServoOptions(**perturbation)  # bad names fail before any work
    jobs = [(servo_job, (s, c, 0.0, max_steps, seed, perturbation)) for c in controllers
            for s in scenes]
    sigmas = [sigma for sigma in np.atleast_1d(noise).tolist() if sigma > 0]
    jobs += [(servo_job, (s, c, sigma, max_steps, seed, perturbation)) for c in noise_controllers
             if c in controllers for sigma in sigmas for s in scenes]
    settings = {"max_steps": max_steps, "seed": seed, "perturbation": perturbation}
    runs = _resumable_runs(jobs, workers, out / PARTS, settings)
    depth = run_parallel([(depth_mse_job, (s,)) for s in scenes], workers, "flow depth")
    _tables(runs, depth, controllers, scenes, noise, out, noise_controllers)
    _figures(runs, controllers, scenes, out)
    if videos:
        first = [next(r for r in runs if r["scene"] == s and r["noise"] == 0.0) for s in scenes]
        run_parallel([(video_job, (r["scene"], str(out / "videos" / f"{Path(r['scene']).stem}_"
                                                    f"{r['controller']}.mp4"),
                                   r["X_WC"], r["photometric_error"], r.get("q")))
                      for r in first], workers, "videos")
    shutil.rmtree(out / PARTS, ignore_errors=True)
    return {"runs": runs, "depth": depth}


#: Finished runs of an interrupted benchmark, one file a run, kept until every table is written.
PARTS = "benchmark.parts"


def _resumable_runs(jobs, workers, parts: Path, settings: dict) -> list[dict]:
    """The servo runs of ``jobs``, each kept in ``parts`` as it finishes, so a rerun after an
    interruption (or a crash of one run) runs only the missing ones. Runs are keyed by scene,
    controller and noise; ``settings`` (budget, seed) must match those the folder holds."""
    import pickle

    from drake_base.atomic_io import atomic_path
    from drake_base.chunked_output import claim_parts

    claim_parts(parts, settings)

    def save(path: Path, run: dict) -> None:
        with atomic_path(path) as tmp:
            tmp.write_bytes(pickle.dumps(run))

    files = {parts / f"{Path(args[0]).stem}__{args[1]}__{args[2]:g}.pkl": (fn, args)
             for fn, args in jobs}
    run_resumable(files, save, workers, desc="servo runs")
    return [pickle.loads(path.read_bytes()) for path in files]


def _tables(runs, depth, controllers, scenes, noise, out: Path,
            noise_controllers=("rtvs",)) -> None:
    clean = [r for r in runs if r["noise"] == 0.0]
    header = ["controller", "time_wo_flow_s", "time_w_flow_s", "iterations", "iterations_to_500",
              "total_time_s", "converged"]
    rows_32, rows_33 = [], []
    for c in controllers:
        sel = [r for r in clean if r["controller"] == c]
        # The controller's time over the steps it ran (a coarse-phase step has none: its
        # pose estimate from the matches is the front end's, in t_flow).
        t_ctl = (np.concatenate([r["t_control"][r["t_control"] > 0] for r in sel]) if sel
                 else np.zeros(0))
        t_all = np.concatenate([r["t_control"] + r["t_flow"] for r in sel]) if sel else t_ctl
        converged = [r for r in sel if r["status"] == "converged"]
        rows_32.append([c, float(np.median(t_ctl)) if len(t_ctl) else float("nan"),
                        float(np.median(t_all)) if len(t_all) else float("nan"),
                        _mean([r["steps"] for r in converged]),
                        _mean([r["steps_to_threshold"] for r in converged]),
                        _mean([np.sum(r["t_control"] + r["t_flow"]) for r in converged]),
                        f"{len(converged)}/{len(sel)}"])
        rows_33.append([c, _mean([r["initial_t"] for r in sel]),
                        _mean([r["initial_r"] for r in sel]),
                        _mean([r["final_t"] for r in converged]),
                        _mean([r["final_r"] for r in converged]),
                        _mean([r["length"] for r in converged]), f"{len(converged)}/{len(sel)}"])
    write_table(out / "table_3_2", header, rows_32,
                "Table 3.2: per-step time (median, s; without flow: over the steps the "
                "controller ran), iterations and total time (mean over converged scenes), "
                "converged scenes")
    header_33 = ["controller", "initial_t_m", "initial_r_deg", "final_t_m", "final_r_deg",
                 "trajectory_m", "converged"]
    write_table(out / "table_3_3", header_33, rows_33,
                "Table 3.3: pose errors and trajectory length (mean over converged scenes)")
    per_scene = [[r["scene"], r["controller"], r["noise"], r["status"], r["steps"],
                  r["steps_to_threshold"], r["initial_t"], r["initial_r"], r["final_t"],
                  r["final_r"], float(np.sum(r["t_control"])), float(np.sum(r["t_flow"]))]
                 for r in runs]
    write_table(out / "runs", ["scene", "controller", "noise", "status", "steps", "steps_to_500",
                               "initial_t_m", "initial_r_deg", "final_t_m", "final_r_deg",
                               "control_s", "flow_s"], per_scene, "Every run")
    arm_runs = [r for r in runs if "q" in r]
    if arm_runs:
        from drake_rtvs.eye_in_hand import ARM_EVENTS

        write_table(out / "arm_events", ["scene", "controller", "noise", "status",
                                         "within_joint_limits", *ARM_EVENTS],
                    [[r["scene"], r["controller"], r["noise"], r["status"], r["within_limits"],
                      *(r[e] for e in ARM_EVENTS)] for r in arm_runs],
                    "Eye-in-hand runs: steps at a joint limit, near a singular configuration, "
                    "with the twist scaled down and refused by differential IK")
    rows_34 = []
    for c, sigma in [(c, sigma) for c in noise_controllers if c in controllers
                     for sigma in sorted({r["noise"] for r in runs if r["controller"] == c})]:
        sel = [r for r in runs if r["controller"] == c and r["noise"] == sigma]
        converged = [r for r in sel if r["status"] == "converged"]
        rows_34.append([c, sigma, _mean([r["steps"] for r in converged]),
                        _mean([r["steps_to_threshold"] for r in converged]),
                        _mean([np.sum(r["t_control"] + r["t_flow"]) for r in converged]),
                        _mean([r["final_t"] for r in converged]),
                        _mean([r["final_r"] for r in converged]), f"{len(converged)}/{len(sel)}"])
    write_table(out / "table_3_4", ["controller", "noise_sigma", "iterations", "iterations_to_500",
                                    "total_time_s", "final_t_m", "final_r_deg", "converged"],
                rows_34, f"Table 3.4: without and with actuation noise (sigma = {noise})")
    _write_rows(runs, controllers, out)
    _write_time_breakdown(clean, controllers, out)
    rows_31 = [[d["scene"], d["raw"], d["normalised"]] for d in depth]
    write_table(out / "table_3_1", ["scene", "mse_flow_depth", "mse_normalised"], rows_31,
                "Table 3.1: scale-aligned MSE of the inverse-depth proxy (1/m^2)")
    for title, head, rows in (("Table 3.2", header, rows_32), ("Table 3.3", header_33, rows_33),
                              ("Table 3.4", ["controller", "sigma", "iters", "iters_500",
                                             "total_s", "t_m", "r_deg", "converged"], rows_34),
                              ("Table 3.1", ["scene", "raw", "normalised"], rows_31)):
        print(f"\n{title}\n" + to_markdown(head, rows))


#: The final pose error each run is held to (m, deg): the thesis's mean, 2 cm / 0.59 deg,
#: rounded up.
WITHIN = (0.02, 1.0)


def _write_rows(runs, controllers, out: Path) -> None:
    """``rows``: each row and sigma at a glance: runs converged, runs ending within
    :data:`WITHIN` of the goal (converged or not), mean steps to settle and to the first
    pe < 500 and the worst final error over the converged runs."""
    rows = []
    for c in controllers:
        for sigma in sorted({r["noise"] for r in runs if r["controller"] == c}):
            sel = [r for r in runs if r["controller"] == c and r["noise"] == sigma]
            converged = [r for r in sel if r["status"] == "converged"]
            within = [r for r in sel if r["final_t"] <= WITHIN[0] and r["final_r"] <= WITHIN[1]]
            rows.append([c, sigma, f"{len(converged)}/{len(sel)}", f"{len(within)}/{len(sel)}",
                         _mean([r["steps"] for r in converged]),
                         _mean([r["steps_to_threshold"] for r in converged]),
                         max((r["final_t"] for r in converged), default=float("nan")),
                         max((r["final_r"] for r in converged), default=float("nan"))])
    write_table(out / "rows", ["controller", "noise", "converged", "within_2cm_1deg",
                               "steps", "steps_to_500", "worst_final_t_m", "worst_final_r_deg"],
                rows, "Every row: runs converged, runs within 2 cm and 1 deg of the goal, mean "
                      "steps (converged), worst final error (converged)")


def phase_times(t_flow: np.ndarray, t_control: np.ndarray, loss: np.ndarray) -> dict:
    """One run's compute time by phase: a coarse-phase step (feature matches and the pose
    estimate) is one without a flow loss (NaN), a dense-flow step one with it; a step's time is
    ``t_flow + t_control`` (all of it but the rendering)."""
    coarse = np.isnan(loss)
    dense = ~coarse
    return {"coarse_steps": int(coarse.sum()),
            "coarse_s": float((t_flow[coarse] + t_control[coarse]).sum()),
            "dense_steps": int(dense.sum()), "dense_flow_s": float(t_flow[dense].sum()),
            "dense_control_s": float(t_control[dense].sum()),
            "total_s": float(t_flow.sum() + t_control.sum())}


def _write_time_breakdown(clean, controllers, out: Path) -> None:
    """``time_breakdown``: where each row's compute time went, summed over its noise-free runs
    on the scenes every row converged on (:func:`phase_times`)."""
    both = set.intersection(*({r["scene"] for r in clean if r["controller"] == c
                               and r["status"] == "converged"} for c in controllers))
    columns = ["coarse_steps", "coarse_s", "dense_steps", "dense_flow_s", "dense_control_s",
               "total_s"]
    rows = []
    for c in controllers:
        sel = [r for r in clean if r["controller"] == c and r["scene"] in both]
        times = [phase_times(r["t_flow"], r["t_control"], r["loss"]) for r in sel]
        rows.append([c, len(sel), *(sum(t[k] for t in times) for k in columns)])
    write_table(out / "time_breakdown", ["controller", "scenes", *columns], rows,
                f"Compute time over the {len(both)} scenes every row converged on (noise-free)")


def _figures(runs, controllers, scenes, out: Path) -> None:
    from drake_rtvs.reports.figures import fig_3_4, fig_3_5

    clean = [r for r in runs if r["noise"] == 0.0]
    fig_3_5({(r["scene"], r["controller"]): (r["final_image"], r["goal_image"],
                                             float(r["photometric_error"][-1])) for r in clean},
            out / "fig_3_5_error_images")
    # Fig. 3.4: the method's run on the first scene where it converged (else on the first scene).
    method = [r for r in clean if r["controller"] == "rtvs"]
    if method:
        shown = next((r for r in method if r["status"] == "converged"), method[0])
        fig_3_4(shown["photometric_error"], shown["loss"], shown["velocity"],
                out / "fig_3_4_rtvs_run", f"Fig. 3.4: RTVS on {shown['scene']} "
                                          f"({shown['status']}, {shown['steps']} steps)")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    clean = [r for r in runs if r["noise"] == 0.0]
    palette = plt.get_cmap("tab10" if len(controllers) <= 10 else "tab20")
    color = {c: palette(i % palette.N) for i, c in enumerate(controllers)}  # one per row
    shown = scenes[:2]
    fig, axes = plt.subplots(1, len(shown), figsize=(6 * len(shown), 4), squeeze=False)
    for ax, scene in zip(axes[0], shown):
        for r in clean:
            if r["scene"] != scene:
                continue
            t = np.concatenate([[0.0], np.cumsum(r["t_control"] + r["t_flow"])])
            e = r["photometric_error"][: len(t)]
            ax.plot(t[: len(e)], e, label=f"{r['controller']} ({r['status']})",
                    color=color.get(r["controller"]))
        ax.axhline(CONVERGED, color="k", ls="--", lw=0.8)
        ax.set_xlabel("controller + flow time (s)")
        ax.set_ylabel("photometric error")
        ax.set_yscale("log")
        ax.set_title(f"Fig. 3.3: {scene}")
        ax.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(out / "fig_3_3_error_vs_time.png", dpi=110)
    plt.close(fig)
    cols = min(4, len(scenes))
    rows = int(np.ceil(len(scenes) / cols))
    fig = plt.figure(figsize=(4.5 * cols, 4 * rows))
    for i, scene in enumerate(scenes):
        ax = fig.add_subplot(rows, cols, i + 1, projection="3d")
        for r in clean:
            if r["scene"] == scene:
                p = r["X_WC"][:, :3, 3]
                ax.plot(p[:, 0], p[:, 1], p[:, 2], label=r["controller"], lw=1,
                        color=color.get(r["controller"]))
        ax.set_title(scene, fontsize=9)
        if i == 0:
            ax.legend(fontsize=6)
    fig.suptitle("Fig. 3.6: camera trajectories")
    fig.tight_layout()
    fig.savefig(out / "fig_3_6_trajectories.png", dpi=110)
    plt.close(fig)
