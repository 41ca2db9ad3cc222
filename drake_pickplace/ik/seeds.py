"""Many inverse-kinematics seeds at once: batched, joint-limit-projected damped least squares.

This is a seed generator, not the solver of record: it turns random joint configurations into
configurations whose end effector lies on a target point, vectorised over hundreds of seeds, so
that the Drake programs in :mod:`drake_pickplace.ground_truth.arc_length` start from good,
diverse guesses.
"""

from __future__ import annotations

import numpy as np

from drake_base.robots import Robot


def project_to_point(robot: Robot, q0: np.ndarray, target: np.ndarray, iterations: int = 60,
                     damping: float = 1e-2, tolerance: float = 1e-7
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Moves each row of ``q0`` (S, n) until FK hits ``target`` (3,) or (S, 3).

    Returns the configurations and their remaining position error (S,), in metres. Rows leave
    the batch once within ``tolerance``, so the cost falls as they converge.
    """
    q = np.clip(np.array(q0, float), robot.position_lower, robot.position_upper)
    target = np.array(np.broadcast_to(np.asarray(target, float), (q.shape[0], 3)))
    eye = np.eye(3) * damping**2
    active = np.arange(q.shape[0])
    error = np.full(q.shape[0], np.inf)
    for _ in range(iterations):
        qa = q[active]
        p, J = robot.fk_jacobian(qa)
        e = target[active] - p
        err = np.linalg.norm(e, axis=1)
        error[active] = err
        moving = err > tolerance
        active, qa, J, e = active[moving], qa[moving], J[moving], e[moving]
        if active.size == 0:
            break
        # dq = J^T (J J^T + lambda^2 I)^-1 e, batched; steps capped to keep the model valid.
        Jt = J.transpose(0, 2, 1)
        step = (Jt @ np.linalg.solve(J @ Jt + eye, e[..., None]))[..., 0]
        norm = np.linalg.norm(step, axis=1, keepdims=True)
        step *= np.minimum(1.0, 0.5 / np.maximum(norm, 1e-12))
        q[active] = np.clip(qa + step, robot.position_lower, robot.position_upper)
    if active.size:
        error[active] = np.linalg.norm(target[active] - robot.fk(q[active]), axis=1)
    return q, error


def distinct_solutions(q: np.ndarray, tolerance: float = 1e-2) -> np.ndarray:
    """Rows of ``q`` with near-duplicates (max-norm below ``tolerance``) removed, order kept."""
    if len(q) < 2:
        return q
    close = np.max(np.abs(q[:, None, :] - q[None, :, :]), axis=2) < tolerance
    # Keep row i unless an earlier row is close to it.
    duplicate = np.any(np.tril(close, k=-1), axis=1)
    return q[~duplicate]


def reachable(robot: Robot, points: np.ndarray, seeds: int = 64, tolerance: float = 1e-5,
              rng: np.random.Generator | None = None) -> np.ndarray:
    """Whether each of ``points`` (P, 3) has an IK solution within the joint limits (P,) bool,
    by multi-start projection from the nominal pose and ``seeds`` random configurations."""
    rng = np.random.default_rng(0) if rng is None else rng
    points = np.atleast_2d(np.asarray(points, float))
    q0 = np.concatenate([robot.nominal_q[None], robot.random_configurations(seeds, rng)])
    rows = np.repeat(np.arange(len(points)), len(q0))
    _, error = project_to_point(robot, np.tile(q0, (len(points), 1)), points[rows])
    return np.array([np.any(error[rows == p] < tolerance) for p in range(len(points))])
