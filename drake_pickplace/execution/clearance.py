"""Collision avoidance inside a velocity step: linearised signed distances as velocity dampers.

For every pair within the influence distance of the arm (with its load) and anything else, with
signed distance phi (the collision model's padding already taken off) and its Jacobian J with
respect to the arm's joints, a step qdot over one period dt keeps

    phi + J qdot dt >= phi - DAMPER_GAIN (phi - SAFETY_DISTANCE),

so it closes at most ``DAMPER_GAIN`` of the gap beyond the safety distance a period, and pushes
out once the gap is negative (Faverjon and Tournassoud's velocity damper; Drake's
``DifferentialInverseKinematicsSystem`` ``CollisionConstraint`` is the same with the gain 1).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

#: The distance (m, beyond the collision model's padding) a step keeps from everything else.
SAFETY_DISTANCE = 0.005
#: The fraction of the gap beyond the safety distance one period may close.
DAMPER_GAIN = 0.3
#: Pairs farther apart than this (m) do not constrain a step.
INFLUENCE_DISTANCE = 0.1
#: At most this many pairs (the nearest) constrain a step.
MAX_ROWS = 64


class ClearanceRows(Protocol):
    """``rows(q) -> (phi (K,), J (K, n))``: the signed distances within
    :data:`INFLUENCE_DISTANCE` at arm configuration q and their Jacobians; ``max_rows`` bounds
    K; ``collision_free(q)`` checks one configuration."""

    max_rows: int

    def __call__(self, q: np.ndarray) -> tuple[np.ndarray, np.ndarray]: ...

    def collision_free(self, q: np.ndarray) -> bool: ...


def damper_rows(phi: np.ndarray, J: np.ndarray, dt: float, max_rows: int = MAX_ROWS,
                gain: float = DAMPER_GAIN, safety: float = SAFETY_DISTANCE
                ) -> tuple[np.ndarray, np.ndarray]:
    """(A, b) of the velocity dampers A qdot >= b, ``max_rows`` rows: one for each of the
    ``max_rows`` smallest distances ``phi`` (Jacobians ``J``), the rest 0 >= -inf."""
    phi, J = np.asarray(phi, float).reshape(-1), np.asarray(J, float)
    if J.ndim != 2 or len(J) != len(phi):
        raise ValueError(f"J: need one row per distance ({len(phi)}), got shape {J.shape}")
    n = J.shape[1]
    A = np.zeros((max_rows, n))
    b = np.full(max_rows, -np.inf)
    nearest = np.argsort(phi)[:max_rows]
    A[:len(nearest)] = J[nearest] * dt
    b[:len(nearest)] = -gain * (phi[nearest] - safety)
    return A, b


class DampedQp:
    """min 0.5 qd^T P qd + g^T qd over [lower, upper] with the dampers A qd >= b: one small
    program built once and updated in place, solved by ``solver`` (Drake's Clarabel by
    default: the dampers' rows change every step, which an interior-point solver takes in its
    stride)."""

    def __init__(self, n: int, max_rows: int = MAX_ROWS, solver: str = "clarabel"):
        from pydrake.solvers import ClarabelSolver, MathematicalProgram, OsqpSolver, SolverOptions

        prog = MathematicalProgram()
        self._qd = prog.NewContinuousVariables(n, "qdot")
        self._cost = prog.AddQuadraticCost(np.eye(n), np.zeros(n), self._qd, is_convex=True)
        self._bounds = prog.AddBoundingBoxConstraint(-np.ones(n), np.ones(n), self._qd)
        self._rows = prog.AddLinearConstraint(np.zeros((max_rows, n)), np.full(max_rows, -np.inf),
                                              np.full(max_rows, np.inf), self._qd)
        self._prog = prog
        self._solver = ClarabelSolver() if solver == "clarabel" else OsqpSolver()
        self._options = SolverOptions()
        if solver != "clarabel":
            sid = self._solver.solver_id()
            for name, value in (("eps_abs", 1e-7), ("eps_rel", 1e-7), ("polishing", 0),
                                ("verbose", 0), ("max_iter", 4000)):
                self._options.SetOption(sid, name, value)

    def solve(self, P: np.ndarray, g: np.ndarray, lower: np.ndarray, upper: np.ndarray,
              A: np.ndarray, b: np.ndarray) -> np.ndarray | None:
        """The minimiser, or None where the program fails (e.g. infeasible)."""
        self._cost.evaluator().UpdateCoefficients(P, g, 0.0, is_convex=True)
        self._bounds.evaluator().set_bounds(lower, upper)
        self._rows.evaluator().UpdateCoefficients(A, b, np.full(len(b), np.inf))
        result = self._solver.Solve(self._prog, None, self._options)
        return result.GetSolution(self._qd) if result.is_success() else None
