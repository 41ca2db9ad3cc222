"""Time-optimal retiming of a joint path with Drake's Toppra (thesis Table 4.2).

When Toppra fails on a leg's knots (Drake logs e.g. "Toppra failed to find the maximum path
acceleration at knot 44/52"), the leg is retried on coarser knots (:data:`KNOT_SPACINGS`);
:func:`retime_leg_report` says which spacing retimed it and how many tries failed first (a plan
reports it in ``meta["retiming"]``), and those messages of Drake's are held back while it tries.
"""

from __future__ import annotations

import logging
from contextlib import contextmanager

import numpy as np
from pydrake.multibody.optimization import CalcGridPointsOptions, Toppra
from pydrake.trajectories import PiecewisePolynomial

from drake_base.robots import Robot

#: Toppra enforces the limits at grid points; this margin keeps the samples in between inside.
LIMIT_MARGIN = 0.98
#: A leg shorter than this (rad) takes one sample period, not a Toppra solve.
MIN_LENGTH = 1e-6
#: Knot spacings (rad along the path) tried in turn until Toppra finds a parameterisation; the
#: first three were the whole ladder before, so every leg they retime keeps its samples.
KNOT_SPACINGS = (0.01, 0.05, 0.15, 0.1, 0.25, 0.4)


def path_parameter(q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Cumulative joint distance along waypoints (duplicates dropped): (s, q)."""
    step = np.linalg.norm(np.diff(q, axis=0), axis=1)
    keep = np.concatenate([[True], step > 1e-9])
    q = q[keep]
    s = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(q, axis=0), axis=1))])
    return s, q


class RetimingError(RuntimeError):
    """Toppra found no time parameterisation for a leg on any knot spacing."""


class _HoldToppraMessages(logging.Filter):
    """Drops Drake's log lines of a failed Toppra solve (the caller retries and reports)."""

    def filter(self, record: logging.LogRecord) -> bool:
        return not record.getMessage().startswith("Toppra")


@contextmanager
def _toppra_messages_held():
    logger, held = logging.getLogger("drake"), _HoldToppraMessages()
    logger.addFilter(held)
    try:
        yield
    finally:
        logger.removeFilter(held)


def retime_leg(robot: Robot, waypoints: np.ndarray, sample_dt: float = 0.02
               ) -> tuple[np.ndarray, np.ndarray]:
    """Rest-to-rest time-optimal samples of one leg: (t (T,), q (T, n)), t from 0."""
    t, q, _ = retime_leg_report(robot, waypoints, sample_dt)
    return t, q


def retime_leg_report(robot: Robot, waypoints: np.ndarray, sample_dt: float = 0.02
                      ) -> tuple[np.ndarray, np.ndarray, dict]:
    """:func:`retime_leg` and how it went: ``{"knot_spacing": rad, "failed_tries": k}``
    (``failed_tries`` > 0: Toppra failed on the finer knots first). Raises
    :class:`RetimingError` when every spacing fails."""
    s, q = path_parameter(waypoints)
    if len(s) < 2:
        return np.zeros(1), q[:1], {"knot_spacing": KNOT_SPACINGS[0], "failed_tries": 0}
    if s[-1] < MIN_LENGTH:  # (Toppra aborts on so short a path): one sample period
        return (np.array([0.0, sample_dt]), q[[0, -1]],
                {"knot_spacing": KNOT_SPACINGS[0], "failed_tries": 0})
    # A dense, kinked path can defeat Toppra's acceleration bound at a knot (e.g. where a joint
    # stops at its position limit and the others go on): retry on coarser knots (the path keeps
    # every waypoint's neighbourhood within the spacing).
    with _toppra_messages_held():
        for tries, spacing in enumerate(KNOT_SPACINGS):
            keep = _thin(s, spacing)
            result = _solve(robot, s[keep], q[keep], sample_dt)
            if result is not None:
                return (*result, {"knot_spacing": spacing, "failed_tries": tries})
    raise RetimingError(f"Toppra found no time parameterisation for the leg on any knot "
                        f"spacing ({', '.join(map(str, KNOT_SPACINGS))} rad)")


def _thin(s: np.ndarray, spacing: float) -> np.ndarray:
    """Indices of knots at least ``spacing`` apart along s (first and last always kept)."""
    keep, last = [0], s[0]
    for i in range(1, len(s) - 1):
        if s[i] - last >= spacing:
            keep.append(i)
            last = s[i]
    return np.array(keep + [len(s) - 1])


def _solve(robot: Robot, s: np.ndarray, q: np.ndarray, sample_dt: float):
    if len(s) == 2:
        path = PiecewisePolynomial.FirstOrderHold(s, q.T)
    else:
        path = PiecewisePolynomial.CubicShapePreserving(s, q.T, zero_end_point_derivatives=False)
    options = CalcGridPointsOptions()
    options.min_points = int(np.clip(2 * len(s), 50, 150))
    options.max_iter = 6  # bounds Toppra's grid refinement (each pass may double the points)
    gridpoints = Toppra.CalcGridPoints(path, options)
    toppra = Toppra(path, robot.plant, gridpoints)
    v = LIMIT_MARGIN * robot.velocity_limit
    a = LIMIT_MARGIN * robot.acceleration_limit
    toppra.AddJointVelocityLimit(-v, v)
    toppra.AddJointAccelerationLimit(-a, a)
    s_of_t = toppra.SolvePathParameterization()
    if s_of_t is None or not np.isfinite(s_of_t.end_time()):
        return None
    duration = s_of_t.end_time()
    # A near-zero path speed somewhere gives a finite but absurd duration: treat it as failure
    # (the caller retries on coarser knots). Bound: 10x the time of the same length at the
    # slowest joint's limits, rest to rest.
    slowest = float(np.min(robot.velocity_limit))
    bound = 10.0 * (s[-1] / slowest + 2.0 * slowest / float(np.min(robot.acceleration_limit))) + 1.0
    if duration > bound:
        return None
    t = np.linspace(0.0, duration, max(2, int(np.ceil(duration / sample_dt)) + 1))
    s_t = np.clip([s_of_t.value(ti)[0, 0] for ti in t], s[0], s[-1])
    samples = np.array([path.value(si).ravel() for si in s_t])
    samples[-1] = q[-1]
    return t, samples
