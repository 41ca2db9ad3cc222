"""The method's convergence measure and run status."""

from __future__ import annotations

import enum

import numpy as np

#: Converged below this photometric error (thesis section 3.3).
CONVERGED = 500.0
#: Diverged once the error exceeds this multiple of the initial error (it grows without bound,
#: or the goal has left the view), checked after ``DIVERGE_AFTER`` steps.
DIVERGE_FACTOR = 2.0
DIVERGE_AFTER = 10
#: Diverged, too, once the law has found no measurement of the goal (too few feature matches)
#: for this many steps in a row, or the image motion to the goal it sees (median flow or match
#: displacement, px) exceeds ``DIVERGE_FACTOR`` times its initial value: what the controller
#: sees, not the pose, which it does not know.
LOST_STEPS = 10
#: Settling: an improvement counts when the error falls below (1 - SETTLE_GAIN) times the error
#: at the previous improvement.
SETTLE_GAIN = 0.1


class ServoStatus(enum.IntEnum):
    """Where a servo run stands; the integer is what the controller keeps in its state."""

    RUNNING = 0
    CONVERGED = 1
    DIVERGED = 2
    BUDGET = 3

    @property
    def label(self) -> str:
        """The lower-case name written to run files and tables ("converged", ...)."""
        return self.name.lower()


def photometric_error(image: np.ndarray, goal: np.ndarray) -> float:
    """Sum of squared RGB differences over all pixels and channels, divided by H * W."""
    a = np.asarray(image[..., :3], np.float32)
    b = np.asarray(goal[..., :3], np.float32)
    return float(np.sum((a - b) ** 2) / (a.shape[0] * a.shape[1]))


def settle_update(error: float, reference: float, stall: int, gain: float = SETTLE_GAIN,
                  threshold: float = CONVERGED) -> tuple[float, int]:
    """(reference, stall) after ``error``: from the first error below ``threshold`` on, the
    error at the latest improvement by ``gain`` (a fraction) and the steps since it (the count
    goes on while noise lifts the error above the threshold again); before it, (nan, 0)."""
    started = np.isfinite(reference)
    if not started and error >= threshold:
        return float("nan"), 0
    if not started or error < (1.0 - gain) * reference:
        return float(error), 0
    return float(reference), stall + 1


def run_status(error: float, initial_error: float, steps: int, max_steps: int, *,
               stall: int = 0, settle_steps: int = 0, lost_steps: int = 0,
               motion: float = np.nan, initial_motion: float = np.nan,
               flow_converged_px: float = 0.0, motion_stall: int = 0) -> ServoStatus:
    """The status after ``steps`` control steps whose latest error is ``error``.

    Converged below :data:`CONVERGED` once the error has stopped improving (``stall`` >=
    ``settle_steps`` steps without a :data:`SETTLE_GAIN` gain; 0 stops at the first crossing,
    as the thesis); or, with ``flow_converged_px`` > 0, once the law's image ``motion`` to the
    goal is below it and has stopped improving the same way (``motion_stall``): what the
    controller sees when the photometric error cannot fall (the light changed, a patch occludes
    the view, sensor noise). Diverged as the photometric error doubles, or from the law's view
    of the goal (``lost_steps`` without a measurement, or the image ``motion`` to the goal
    doubling)."""
    if error < CONVERGED and stall >= settle_steps:
        return ServoStatus.CONVERGED
    if flow_converged_px > 0 and motion < flow_converged_px and motion_stall >= settle_steps:
        return ServoStatus.CONVERGED
    if steps > DIVERGE_AFTER and (error > DIVERGE_FACTOR * initial_error
                                  or lost_steps >= LOST_STEPS
                                  or motion > DIVERGE_FACTOR * initial_motion):
        return ServoStatus.DIVERGED
    if steps > max_steps:
        return ServoStatus.BUDGET
    return ServoStatus.RUNNING
