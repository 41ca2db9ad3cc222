"""Executors built on IK solutions of every target: joint-space lines between chosen solutions.

* ``multi-ik``: several IK solutions per target, the nearest, joint-space line (IK-Fast analogue);
* ``robotsp``: several IK solutions per target, shortest path through the layers (Dijkstra);
* ``oracle``: one program over one configuration per target minimising the total joint distance.
"""

from __future__ import annotations

import numpy as np

from drake_base.robots import Robot
from drake_pickplace.execution.legs import (
    ExecutionError,
    ExecutorSettings,
    Legs,
    joint_line,
    path_arc_length,
)
from drake_pickplace.ik.joint_space import nearest_solution, periodic_equivalents
from drake_pickplace.ik.solutions import ik_solutions_for


def _solutions(robot, targets, settings, accept=None) -> list[np.ndarray]:
    """Each target's IK solutions (only those ``accept`` takes, e.g. collision-free)."""
    layers = []
    for k, x in enumerate(targets):
        sols = ik_solutions_for(robot, x, settings)
        if accept is not None and len(sols):
            sols = sols[[accept(q) for q in sols]]
        if len(sols) == 0:
            what = "collision-free " if accept is not None else ""
            raise ExecutionError(k, f"no {what}IK solution for {np.round(x, 4).tolist()}")
        layers.append(sols)
    return layers


def multi_ik(robot: Robot, q0, targets, settings: ExecutorSettings,
             accept=None) -> list[np.ndarray]:
    """``accept`` (optional, e.g. collision-free) filters the IK samples."""
    legs, q = [], np.asarray(q0, float)
    for sols in _solutions(robot, targets, settings, accept):
        best = nearest_solution(sols, q, robot.position_lower, robot.position_upper)
        legs.append(joint_line(q, best))
        q = best
    return legs


def shortest_layered_path(q0: np.ndarray, layers: list[np.ndarray]) -> list[np.ndarray]:
    """Shortest path from q0 through one node per layer, edge weight = joint distance.

    On this layered DAG Dijkstra's search reduces to one relaxation per layer, done here as a
    vectorised min over the distance matrix (memory O(nodes^2) per layer, not a heap of every
    edge: with 2 pi equivalents a UR5e layer has ~1000 nodes)."""
    cost = np.linalg.norm(layers[0] - q0, axis=1)
    parents = []
    for prev, layer in zip(layers[:-1], layers[1:]):
        total = cost[:, None] + np.linalg.norm(prev[:, None, :] - layer[None, :, :], axis=2)
        parents.append(np.argmin(total, axis=0))
        cost = total[parents[-1], np.arange(len(layer))]
    index = int(np.argmin(cost))
    path = [layers[-1][index]]
    for k in range(len(layers) - 1, 0, -1):
        index = int(parents[k - 1][index])
        path.append(layers[k - 1][index])
    return path[::-1]


def _with_equivalents(robot, layers):
    """Each layer's solutions plus their 2 pi equivalents within the limits (wide-range joints)."""
    return [periodic_equivalents(sols, robot.position_lower, robot.position_upper)
            for sols in layers]


def robotsp(robot: Robot, q0, targets, settings: ExecutorSettings,
            accept=None) -> list[np.ndarray]:
    """``accept`` (optional, e.g. collision-free) filters the IK samples."""
    q0 = np.asarray(q0, float)
    # (a 2 pi equivalent is the same pose of the arm: accepted with its solution)
    configs = shortest_layered_path(q0, _with_equivalents(
        robot, _solutions(robot, targets, settings, accept)))
    return [joint_line(a, b) for a, b in zip([q0] + configs[:-1], configs)]


def oracle(robot: Robot, q0, targets, settings: ExecutorSettings,
           accept=None) -> list[np.ndarray]:
    """min sum_k ||q_k - q_{k-1}|| (smoothed) over one configuration per target, FK(q_k) = x_k,
    from the RoboTSP path: the lower bound the executors are measured against. ``accept``
    (optional, e.g. collision-free) filters the IK samples of its start, and its solution
    falls back to that start where ``accept`` refuses a configuration of it."""
    from pydrake.multibody.inverse_kinematics import PositionConstraint
    from pydrake.solvers import MathematicalProgram, SnoptSolver
    from pydrake.symbolic import sqrt

    q0 = np.asarray(q0, float)
    init = np.array(shortest_layered_path(
        q0, _with_equivalents(robot, _solutions(robot, targets, settings, accept))))
    K, n = init.shape
    plant = robot.plant
    prog = MathematicalProgram()
    q = prog.NewContinuousVariables(K, n, "q")
    contexts = [plant.CreateDefaultContext() for _ in range(K)]
    for k in range(K):
        x = np.asarray(targets[k], float)
        prog.AddConstraint(PositionConstraint(plant, plant.world_frame(), x, x,
                                              robot.end_effector_frame(), np.zeros(3),
                                              contexts[k]), q[k])
        prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, q[k])
    eps = 1e-8  # smooths the norm at zero (a leg between coincident targets)
    # Symbolic object arrays trip numpy's floating-point flags without any float being wrong.
    with np.errstate(invalid="ignore"):
        for k in range(K):
            d = q[k] - (q0 if k == 0 else q[k - 1])
            prog.AddCost(sqrt(d.dot(d) + eps))
    prog.SetInitialGuess(q, init)
    result = SnoptSolver().Solve(prog)
    best = result.GetSolution(q)
    reached = np.linalg.norm(robot.fk(best) - np.asarray(targets), axis=1) <= settings.tolerance
    # Every fallback to the RoboTSP path is recorded (plans copy the stats to their meta).
    fallback = None
    if not result.is_success():
        fallback = f"snopt: {result.get_solution_result().name}"
    elif not reached.all() or not robot.within_limits(best):
        fallback = "snopt solution misses a target or a limit"
    elif (path_arc_length([np.vstack([q0[None], best])])
          > path_arc_length([np.vstack([q0[None], init])])):
        fallback = "snopt solution longer than its start"
    elif accept is not None and not all(accept(q) for q in best):
        fallback = "snopt solution not accepted (in collision)"
    if fallback is not None:
        best = init
    legs = [joint_line(a, b) for a, b in zip(np.vstack([q0[None], best[:-1]]), best)]
    return Legs(legs, {"oracle_fallback": fallback or "none"})
