"""``drake-rtvs demo``: RTVS and DFVS on one shipped scene; table, replay, video of the camera's
view and error plot."""

from __future__ import annotations

import time
from pathlib import Path

import numpy as np

from drake_base.tables import to_markdown, write_table
from drake_rtvs.perception.photometric import CONVERGED
from drake_rtvs.reports.replay import write_run_html
from drake_rtvs.reports.video import write_run_video
from drake_rtvs.scenes.scene import load_scene
from drake_rtvs.servo import ServoOptions, run_servo


def run_demo(out_dir, scene: str = "gallery_easy", max_steps: int = 800) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    start = time.perf_counter()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    sc = load_scene(scene)
    runs, rows = {}, []
    for controller in ("rtvs", "dfvs"):
        options = ServoOptions(controller=controller, max_steps=max_steps)
        run = run_servo(sc, options)
        runs[controller] = run
        run.save(out / f"run_{controller}.npz")
        rows.append([controller, run.status, run.steps, 100 * run.final_translation_error,
                     run.final_rotation_error_deg, 1e3 * float(np.median(run.t_control)),
                     1e3 * float(np.median(run.t_control + run.t_flow)),
                     float(np.sum(run.t_control + run.t_flow)), run.trajectory_length])
    header = ["controller", "status", "steps", "final_cm", "final_deg", "control_ms",
              "control+flow_ms", "compute_s", "path_m"]
    write_table(out / "comparison", header, rows, f"RTVS against DFVS on {scene}")
    print(to_markdown(header, rows))
    method = runs["rtvs"]
    write_run_html(sc, method.X_WC, out / "replay_rtvs.html", ServoOptions().dt, q=method.q)
    video = write_run_video(sc, out / "video_rtvs.mp4", method.X_WC, method.photometric_error,
                            q=method.q)
    fig, ax = plt.subplots(figsize=(7, 4))
    for name, run in runs.items():
        ax.plot(run.photometric_error, label=f"{name} ({run.status})")
    ax.axhline(CONVERGED, color="k", ls="--", lw=0.8, label=f"convergence ({CONVERGED:g})")
    ax.set_yscale("log")
    ax.set_xlabel("MPC step")
    ax.set_ylabel("photometric error")
    ax.legend()
    fig.tight_layout()
    fig.savefig(out / "photometric_error.png", dpi=110)
    plt.close(fig)
    print(f"wrote {out / 'replay_rtvs.html'}, {video} and {out / 'photometric_error.png'} "
          f"in {time.perf_counter() - start:.0f} s")
    return runs
