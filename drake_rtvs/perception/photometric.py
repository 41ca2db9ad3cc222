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
#: Why a run diverged (the run file's ``stop_reason``), by code; 0: it did not.
DIVERGE_REASONS = ("", "photometric error doubled", "goal lost", "image motion doubled",
                   "stalled", "arm held at a limit while the error grew")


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
    import cv2

    a = np.ascontiguousarray(image[..., :3], np.uint8)
    b = np.ascontiguousarray(goal[..., :3], np.uint8)
    # (exact, in double precision, and a hundred times faster than the float32 numpy sum)
    return float(cv2.norm(a, b, cv2.NORM_L2SQR) / (a.shape[0] * a.shape[1]))


def divergence_motion_reference(reference: float, from_pose: bool, motion: float,
                                motion_from_pose: bool) -> tuple[float, bool]:
    """The image motion a run's divergence is judged against, and whether it is a coarse pose's
    bound: the first motion the law measured, replaced once by the first coarse pose's bound
    when the first came from the dense flow (beyond the flow's reach its motion is too small,
    and the pose's bound the measure of record)."""
    if not np.isfinite(motion):
        return reference, from_pose
    if not np.isfinite(reference) or (motion_from_pose and not from_pose):
        return motion, motion_from_pose
    return reference, from_pose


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


def progress_update(error: float, motion: float, best_error: float, best_motion: float,
                    since: int, gain: float = SETTLE_GAIN) -> tuple[float, float, int]:
    """(best error, best motion, steps since either improved by ``gain``) after a step with
    photometric ``error`` and image ``motion`` (nan where the law measured none)."""
    improved = False
    if not error >= (1.0 - gain) * best_error:  # (true when best_error is nan)
        best_error, improved = error, True
    if np.isfinite(motion) and not motion >= (1.0 - gain) * best_motion:
        best_motion, improved = motion, True
    return float(best_error), float(best_motion), 0 if improved else since + 1


def limit_update(at_limit: bool, error: float, motion: float, steps: int, reference_error: float,
                 reference_motion: float) -> tuple[int, float, float]:
    """(steps at the limit, the photometric error and image motion as the arm got there)
    after a step with the arm ``at_limit`` (a joint at its position limit or the Jacobian
    near-singular) or not: the count restarts whenever the arm leaves the limit."""
    if not at_limit:
        return 0, float("nan"), float("nan")
    if steps == 0:
        return 1, float(error), float(motion)
    return steps + 1, float(reference_error), float(reference_motion)


def grew_at_limit(limit_steps: int, limit_stop: int, error: float, motion: float,
                  reference_error: float, reference_motion: float,
                  gain: float = SETTLE_GAIN) -> bool:
    """Whether the arm has been at a limit for ``limit_stop`` (> 0) steps or more while both
    the photometric error and the image motion (unmeasured counts as grown) rose by more than
    ``gain`` since it got there: what the controller sees of a twist the arm cannot follow."""
    return (limit_stop > 0 and limit_steps >= limit_stop
            and error > (1.0 + gain) * reference_error
            and not motion <= (1.0 + gain) * reference_motion)


def divergence_reason(error: float, initial_error: float, steps: int, *, lost_steps: int = 0,
                      motion: float = np.nan, initial_motion: float = np.nan,
                      since_progress: int = 0, stall_limit: int = 0,
                      limit_grew: bool = False) -> int:
    """The :data:`DIVERGE_REASONS` code of a run after ``steps`` steps (0: not diverged):
    the photometric error doubled, the law lost the goal (``lost_steps`` without a
    measurement), the image ``motion`` to the goal doubled, with ``stall_limit`` > 0,
    neither the error nor the motion improved by :data:`SETTLE_GAIN` for ``stall_limit``
    steps (``since_progress``), or the arm is held at a limit while the error grows
    (``limit_grew``, :func:`grew_at_limit`)."""
    if steps <= DIVERGE_AFTER:
        return 0
    if error > DIVERGE_FACTOR * initial_error:
        return 1
    if lost_steps >= LOST_STEPS:
        return 2
    if motion > DIVERGE_FACTOR * initial_motion:
        return 3
    if stall_limit > 0 and since_progress >= stall_limit:
        return 4
    if limit_grew:
        return 5
    return 0


def run_status(error: float, initial_error: float, steps: int, max_steps: int, *,
               stall: int = 0, settle_steps: int = 0, lost_steps: int = 0,
               motion: float = np.nan, initial_motion: float = np.nan,
               flow_converged_px: float = 0.0, motion_stall: int = 0,
               since_progress: int = 0, stall_limit: int = 0,
               limit_grew: bool = False) -> ServoStatus:
    """The status after ``steps`` control steps whose latest error is ``error``.

    Converged below :data:`CONVERGED` once the error has stopped improving (``stall`` >=
    ``settle_steps`` steps without a :data:`SETTLE_GAIN` gain; 0 stops at the first crossing,
    as the thesis); or, with ``flow_converged_px`` > 0, once the law's image ``motion`` to the
    goal is below it and has stopped improving the same way (``motion_stall``): what the
    controller sees when the photometric error cannot fall (the light changed, a patch occludes
    the view, sensor noise). Diverged as the photometric error doubles, or from the law's view
    of the goal (``lost_steps`` without a measurement, or the image ``motion`` to the goal
    doubling, or the arm held at a limit while the error grows, ``limit_grew``)."""
    if error < CONVERGED and stall >= settle_steps:
        return ServoStatus.CONVERGED
    if flow_converged_px > 0 and motion < flow_converged_px and motion_stall >= settle_steps:
        return ServoStatus.CONVERGED
    if divergence_reason(error, initial_error, steps, lost_steps=lost_steps, motion=motion,
                         initial_motion=initial_motion, since_progress=since_progress,
                         stall_limit=stall_limit, limit_grew=limit_grew):
        return ServoStatus.DIVERGED
    if steps > max_steps:
        return ServoStatus.BUDGET
    return ServoStatus.RUNNING
