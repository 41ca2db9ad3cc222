"""DIS flow, RTVS controller (DCEM) and whole law step times at 512 x 384:
``python benchmarks/rtvs_step_time.py``.

The whole step is one call of the law on a camera image: for the dense-flow phase the flow to
the goal, the flow depth, the interaction matrix and the DCEM step (RTVS) or the
Levenberg-Marquardt solve (DFVS); the DCEM step alone plain (the thesis) and whitened (the
default); for the coarse phase SIFT detection, matching and the essential matrix instead of the
flow to the goal; the law with the default options (``ServoOptions``)."""

import time

import numpy as np
import torch

from drake_rtvs.control.dcem import DcemController, DcemOptions
from drake_rtvs.control.registry import make_law
from drake_rtvs.perception.flow import make_flow
from drake_rtvs.perception.interaction import interaction_matrix, pixel_grid
from drake_rtvs.scenes.scene import load_scene
from drake_rtvs.scenes.scene_builder import intrinsics
from drake_rtvs.servo import ServoOptions, render_at


def _median_ms(fn, repeats: int, warmup: int = 5) -> tuple[float, float]:
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return 1e3 * float(np.median(times)), 1e3 * float(np.percentile(times, 90))


def main() -> None:
    torch.set_num_threads(1)
    scene = load_scene("gallery_easy")
    k = intrinsics(scene)
    first, _ = render_at(scene, scene.X_WC_initial)
    goal, _ = render_at(scene, scene.X_WC_goal)
    for name in ("dis-ultrafast", "dis", "dis-medium"):
        flow = make_flow(name)
        median, _ = _median_ms(lambda flow=flow: flow(first, goal), 30)
        print(f"{name} flow 512x384: median {median:.2f} ms")
    rows, cols = pixel_grid(k)
    L = interaction_matrix(k, rows, cols, np.full(len(rows), 0.5)) * 0.05
    target = 10 * L @ np.array([0.1, -0.05, 0.2, 0.01, 0.02, -0.01])
    for precondition in (False, True):
        controller = DcemController(DcemOptions(precondition=precondition))
        median, p90 = _median_ms(lambda c=controller: c.step(L, target), 500, warmup=50)
        label = "whitened (the default)" if precondition else "plain (the thesis)"
        print(f"RTVS DCEM step, {label} ({len(rows)} grid points): median {median:.3f} ms, "
              f"p90 {p90:.3f} ms")
    scale = ServoOptions().step_scale
    for name in ("rtvs", "dfvs"):
        for front_end in ("flow", "sift-coarse"):
            law = make_law(name, k, goal, scale, ServoOptions(front_end=front_end).law_options())
            law(first)  # the first call has no previous image (no flow depth)
            law.last_step = scale * 0.2  # a move, so each timed call updates the flow depth

            def call(law=law, front_end=front_end):
                law.phase = "fine" if front_end == "flow" else "coarse"
                law(first)

            median, p90 = _median_ms(call, 50)
            phase = "dense-flow" if front_end == "flow" else "coarse (SIFT)"
            print(f"{name} whole step, {phase} phase: median {median:.2f} ms, p90 {p90:.2f} ms")


if __name__ == "__main__":
    main()
