"""The thesis's RTVS figures that need their own plot: Fig. 3.4 (one run's errors and velocity
against the MPC step) and Fig. 3.5 (the photometric-error image at termination for every scene
and controller). Each writes a PNG beside the CSV of its numbers
(:func:`drake_base.figures.save_figure`)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from drake_base.figures import new_figure, save_figure
from drake_rtvs.perception.photometric import CONVERGED


def fig_3_4(photometric_error: np.ndarray, loss: np.ndarray, velocity: np.ndarray, stem,
            title: str = "") -> Path:
    """Left: photometric error and flow loss against the MPC step (both falling together);
    right: the applied translational and rotational speed (shrinking near the goal)."""
    steps = np.arange(len(velocity))
    speed = np.linalg.norm(velocity[:, :3], axis=1)
    rate = np.linalg.norm(velocity[:, 3:], axis=1)
    fig, (left, right) = new_figure(1, 2, figsize=(12, 4))
    left.plot(np.arange(len(photometric_error)), photometric_error, label="photometric error")
    left.plot(steps, loss, label="flow loss")
    left.axhline(CONVERGED, color="k", ls="--", lw=0.8, label=f"convergence ({CONVERGED:g})")
    left.set_yscale("log")
    left.set_xlabel("MPC step")
    left.legend()
    right.plot(steps, speed, label="|v| (m/s)")
    right.plot(steps, rate, label="|omega| (rad/s)")
    right.set_xlabel("MPC step")
    right.legend()
    fig.suptitle(title or "Fig. 3.4: errors and velocity of one RTVS run")
    fig.tight_layout()
    rows = [[k, float(photometric_error[k]), float(loss[k]), float(speed[k]), float(rate[k])]
            for k in steps]
    return save_figure(fig, stem, ["step", "photometric_error", "flow_loss", "speed_m_s",
                                   "rate_rad_s"], rows, "Fig. 3.4: one RTVS run")


def error_image(final: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """|I_final - I_goal| summed over the colour channels, scaled to [0, 1] (3 x 255 = 1)."""
    diff = np.abs(np.asarray(final, float)[..., :3] - np.asarray(goal, float)[..., :3])
    return diff.sum(axis=2) / (3 * 255.0)


#: Fig. 3.5's longest side in pixels.
FIG_3_5_MAX_PX = 1600


def fig_3_5(finals: dict[tuple[str, str], tuple[np.ndarray, np.ndarray, float]], stem,
            title: str = "") -> Path:
    """``finals``: (scene, controller) -> (final image, goal image, final photometric error).
    A grid, one row per scene and one column per controller, of the error images with the final
    error written under each."""
    scenes = list(dict.fromkeys(s for s, _ in finals))
    controllers = list(dict.fromkeys(c for _, c in finals))
    fig, axes = new_figure(len(scenes), len(controllers), squeeze=False,
                           figsize=(2.4 * len(controllers), 2.1 * len(scenes)))
    rows = []
    for i, scene in enumerate(scenes):
        for j, controller in enumerate(controllers):
            ax = axes[i][j]
            ax.set_xticks([])
            ax.set_yticks([])
            if (scene, controller) not in finals:
                ax.set_xlabel("not run", fontsize=7)
                continue
            final, goal, error = finals[(scene, controller)]
            ax.imshow(error_image(final, goal), cmap="magma", vmin=0.0, vmax=0.5)
            ax.set_xlabel(f"{error:.0f}" + (" (converged)" if error < CONVERGED else ""),
                          fontsize=7)
            rows.append([scene, controller, float(error)])
            if i == 0:
                ax.set_title(controller, fontsize=8)
            if j == 0:
                ax.set_ylabel(scene, fontsize=8)
    fig.suptitle(title or "Fig. 3.5: |I_final - I_goal| at termination, final error below")
    fig.tight_layout()
    # At most FIG_3_5_MAX_PX on the long side: a grid of error images compresses poorly.
    dpi = min(110, int(FIG_3_5_MAX_PX / max(fig.get_size_inches())))
    return save_figure(fig, stem, ["scene", "controller", "final_photometric_error"], rows,
                       "Fig. 3.5: final photometric error per scene and controller", dpi=dpi)
