"""The method's convergence measure and run status."""

from __future__ import annotations

import numpy as np

#: Converged below this photometric error (thesis section 3.3).
CONVERGED = 500.0
#: Diverged once the error exceeds this multiple of the initial error (it grows without bound,
#: or the goal has left the view), checked after ``DIVERGE_AFTER`` steps.
DIVERGE_FACTOR = 2.0
DIVERGE_AFTER = 10


def photometric_error(image: np.ndarray, goal: np.ndarray) -> float:
    """Sum of squared RGB differences over all pixels and channels, divided by H * W."""
    a = np.asarray(image[..., :3], np.float32)
    b = np.asarray(goal[..., :3], np.float32)
    return float(np.sum((a - b) ** 2) / (a.shape[0] * a.shape[1]))


def run_status(errors: list[float], max_steps: int) -> str | None:
    """"converged", "diverged", "budget" or None (keep going), from the errors so far."""
    if errors[-1] < CONVERGED:
        return "converged"
    if len(errors) > DIVERGE_AFTER and errors[-1] > DIVERGE_FACTOR * errors[0]:
        return "diverged"
    if len(errors) > max_steps:
        return "budget"
    return None
