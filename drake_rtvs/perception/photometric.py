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


def run_status(error: float, initial_error: float, steps: int, max_steps: int) -> ServoStatus:
    """The status after ``steps`` control steps whose latest error is ``error``."""
    if error < CONVERGED:
        return ServoStatus.CONVERGED
    if steps > DIVERGE_AFTER and error > DIVERGE_FACTOR * initial_error:
        return ServoStatus.DIVERGED
    if steps > max_steps:
        return ServoStatus.BUDGET
    return ServoStatus.RUNNING
