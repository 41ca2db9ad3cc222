"""The actuation-noise floor of the pe < 500 criterion: ``python benchmarks/rtvs_noise_floor.py
[--sigmas 0.01 0.02 0.05 0.1] [--samples 40] [--out-dir out/rtvs_noise_floor]``.

A perfect controller would put the camera back on the goal after every step, and the noise of
the next control period (sigma per axis, m/s and rad/s; ``--dt``, by default the loop's) would
move it off again: its error after each step is one period of noise from the goal. This renders
the goal image moved by ``--samples`` such draws per scene and sigma and reports the
photometric error's median and the share of draws below the convergence threshold. Where that
share is small, no controller converges by the threshold at that noise, whatever its gain."""

from __future__ import annotations

import argparse

import numpy as np

from drake_base.tables import to_markdown, write_table
from drake_rtvs.perception.photometric import CONVERGED, photometric_error
from drake_rtvs.scenes.scene import load_scene, shipped_scenes
from drake_rtvs.se3 import apply_twist
from drake_rtvs.servo import ServoOptions, render_at


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--sigmas", type=float, nargs="+", default=[0.01, 0.02, 0.05, 0.1])
    parser.add_argument("--samples", type=int, default=40)
    parser.add_argument("--scenes", nargs="+", default=None)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--dt", type=float, default=ServoOptions().dt,
                        help="control period (s): one period of noise moves the camera")
    parser.add_argument("--out-dir", default="out/rtvs_noise_floor")
    args = parser.parse_args()
    dt = args.dt
    rng = np.random.default_rng(args.seed)
    rows = []
    for name in args.scenes or shipped_scenes():
        scene = load_scene(name)
        goal, _ = render_at(scene, scene.X_WC_goal)
        for sigma in args.sigmas:
            pe = np.array([photometric_error(render_at(scene, apply_twist(
                scene.X_WC_goal, sigma * rng.standard_normal(6), dt))[0], goal)
                for _ in range(args.samples)])
            rows.append([name, sigma, float(np.median(pe)), float(np.mean(pe < CONVERGED))])
            print(f"{name:16s} sigma {sigma:5.2f}: median pe {rows[-1][2]:7.0f}, "
                  f"share below {CONVERGED:.0f}: {rows[-1][3]:.2f}", flush=True)
    for sigma in args.sigmas:
        sel = [r for r in rows if r[1] == sigma]
        rows.append(["(all scenes)", sigma, float(np.median([r[2] for r in sel])),
                     float(np.mean([r[3] for r in sel]))])
    header = ["scene", "sigma", "median_pe_one_step_of_noise", "share_below_500"]
    write_table(f"{args.out_dir}/noise_floor", header, rows,
                f"pe of the goal moved by one control period ({dt} s) of actuation noise, "
                f"{args.samples} draws per scene and sigma")
    print(to_markdown(header, rows[-len(args.sigmas):]))


if __name__ == "__main__":
    main()
