"""Executors: turn a start configuration and an ordered list of targets into joint paths.

Each executor returns one waypoint array per leg (current configuration -> a configuration whose
flange is within tolerance of the target). All are held to the same joint limits.

* ``metric-ik``: the method's DeLaN metric IK (:mod:`drake_pickplace.metric_ik`);
* ``jac-ik``: Drake's ``DoDifferentialInverseKinematics`` toward the target (ROS-KDL analogue);
* ``pybullet-ik``: PyBullet's ``calculateInverseKinematics`` along a straight Cartesian line;
* ``multi-ik``: several IK solutions per target, the nearest, joint-space line (IK-Fast analogue);
* ``robotsp``: several IK solutions per target, shortest path through the layers (Dijkstra);
* ``oracle``: one program over one configuration per target minimising the total joint distance.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drake_base.robots import Robot
from drake_pickplace.arc_length import nearest_equivalent, periodic_equivalents
from drake_pickplace.ik_solutions import IkSolutions
from drake_pickplace.metric_ik import MetricIkOptions, MetricIkStep, run_leg

EXECUTORS = ("metric-ik", "jac-ik", "pybullet-ik", "multi-ik", "robotsp", "oracle")
#: Straight joint-space legs are discretised at this spacing (rad).
LINE_STEP = 0.02
#: Differential IK's commanded flange speed is capped here (m/s).
MAX_FLANGE_SPEED = 1.0


class ExecutionError(RuntimeError):
    """A target the executor could not reach; names the target."""

    def __init__(self, target: int, reason: str):
        super().__init__(f"target {target}: {reason}")
        self.target = target


@dataclass
class ExecutorSettings:
    tolerance: float = 1e-3
    max_steps: int = 3000
    dt: float = 0.02
    w_rel: float = 3.0
    keep_pointing_down: bool = False
    ik_starts: int = 24
    seed: int = 0


def joint_line(q_a: np.ndarray, q_b: np.ndarray, step: float = LINE_STEP) -> np.ndarray:
    count = max(2, int(np.ceil(np.linalg.norm(q_b - q_a) / step)) + 1)
    s = np.linspace(0.0, 1.0, count)[:, None]
    return (1 - s) * q_a + s * q_b


def path_arc_length(legs: list[np.ndarray]) -> float:
    return float(sum(np.sum(np.linalg.norm(np.diff(leg, axis=0), axis=1)) for leg in legs))


# --- reactive executors -----------------------------------------------------------------------
def metric_ik(robot: Robot, q0, targets, settings: ExecutorSettings, metric) -> list[np.ndarray]:
    """``metric(x, x_goal) -> H``: the DeLaN metric (or any other, e.g. identity)."""
    step = MetricIkStep(robot, MetricIkOptions(dt=settings.dt, w_rel=settings.w_rel,
                                               tolerance=settings.tolerance,
                                               max_steps=settings.max_steps,
                                               keep_pointing_down=settings.keep_pointing_down))
    legs, q = [], np.asarray(q0, float)
    for k, x in enumerate(targets):
        leg = run_leg(step, metric, q, x)
        if not leg.reached:
            raise ExecutionError(k, f"metric IK did not reach {np.round(x, 4).tolist()} within "
                                    f"{settings.max_steps} steps")
        legs.append(leg.q)
        q = leg.q[-1]
    return legs


def jac_ik(robot: Robot, q0, targets, settings: ExecutorSettings) -> list[np.ndarray]:
    from pydrake.multibody.inverse_kinematics import (
        DifferentialInverseKinematicsParameters,
        DifferentialInverseKinematicsStatus,
        DoDifferentialInverseKinematics,
    )

    n = robot.num_positions
    params = DifferentialInverseKinematicsParameters(n, n)
    params.set_time_step(settings.dt)
    params.set_joint_position_limits((robot.position_lower, robot.position_upper))
    params.set_joint_velocity_limits((-robot.velocity_limit, robot.velocity_limit))
    params.set_joint_acceleration_limits((-robot.acceleration_limit, robot.acceleration_limit))
    legs, q, v = [], np.asarray(q0, float), np.zeros(n)
    for k, x in enumerate(targets):
        path = [q.copy()]
        for _ in range(settings.max_steps):
            p, J = robot.fk_jacobian(q)
            error = x - p
            if np.linalg.norm(error) <= settings.tolerance:
                break
            # eq. 4.7 with k = 1/dt (reach the target in one period), capped at a flange speed
            V = error / settings.dt
            V *= min(1.0, MAX_FLANGE_SPEED / np.linalg.norm(V))
            result = DoDifferentialInverseKinematics(q, v, V, J, params)
            if result.status == DifferentialInverseKinematicsStatus.kNoSolutionFound:
                v = np.zeros(n)
            else:
                v = np.asarray(result.joint_velocities).ravel()
            q = np.clip(q + v * settings.dt, robot.position_lower, robot.position_upper)
            path.append(q.copy())
        else:
            raise ExecutionError(k, "differential IK got stuck before "
                                    f"{np.round(x, 4).tolist()} ({settings.max_steps} steps)")
        legs.append(np.array(path))
    return legs


def pybullet_ik(robot: Robot, q0, targets, settings: ExecutorSettings) -> list[np.ndarray]:
    from drake_pickplace.pybullet_ik import PybulletIk

    return PybulletIk(robot).execute(q0, targets, settings.tolerance)


# --- IK-solution executors --------------------------------------------------------------------
_IK_CACHE: dict = {}
_IK_SOLVERS: dict = {}


def ik_solutions_for(robot, x, settings) -> np.ndarray:
    """IK solutions of one target, memoised: the random starts are seeded from the target and the
    settings' seed, so the result is the same whatever the call order (executors and sequencers
    that visit the same targets share the work)."""
    x = np.asarray(x, float)
    key = (robot.name, settings.ik_starts, settings.seed, tuple(np.round(x, 12)))
    if key not in _IK_CACHE:
        if len(_IK_CACHE) > 20000:
            _IK_CACHE.clear()
        digest = int(abs(hash(key[3])) % (2**31))
        solver_key = (robot.name, settings.ik_starts)
        if solver_key not in _IK_SOLVERS:  # one program per robot, re-targeted per point
            _IK_SOLVERS[solver_key] = IkSolutions(robot, starts=settings.ik_starts)
        solver = _IK_SOLVERS[solver_key]
        solver.reseed(settings.seed * 7919 + digest)
        _IK_CACHE[key] = solver.solve(x)
    return _IK_CACHE[key]


def _solutions(robot, targets, settings) -> list[np.ndarray]:
    layers = []
    for k, x in enumerate(targets):
        sols = ik_solutions_for(robot, x, settings)
        if len(sols) == 0:
            raise ExecutionError(k, f"no IK solution for {np.round(x, 4).tolist()}")
        layers.append(sols)
    return layers


def multi_ik(robot: Robot, q0, targets, settings: ExecutorSettings) -> list[np.ndarray]:
    legs, q = [], np.asarray(q0, float)
    for sols in _solutions(robot, targets, settings):
        near = nearest_equivalent(sols, q, robot.position_lower, robot.position_upper)
        best = near[np.argmin(np.linalg.norm(near - q, axis=1))]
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


def robotsp(robot: Robot, q0, targets, settings: ExecutorSettings) -> list[np.ndarray]:
    q0 = np.asarray(q0, float)
    configs = shortest_layered_path(q0, _with_equivalents(robot,
                                                          _solutions(robot, targets, settings)))
    return [joint_line(a, b) for a, b in zip([q0] + configs[:-1], configs)]


def oracle(robot: Robot, q0, targets, settings: ExecutorSettings) -> list[np.ndarray]:
    """min sum_k ||q_k - q_{k-1}|| (smoothed) over one configuration per target, FK(q_k) = x_k,
    from the RoboTSP path: the lower bound the executors are measured against."""
    from pydrake.multibody.inverse_kinematics import PositionConstraint
    from pydrake.solvers import MathematicalProgram, SnoptSolver
    from pydrake.symbolic import sqrt

    q0 = np.asarray(q0, float)
    init = np.array(shortest_layered_path(
        q0, _with_equivalents(robot, _solutions(robot, targets, settings))))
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
    best = result.GetSolution(q) if result.is_success() else init
    reached = np.linalg.norm(robot.fk(best) - np.asarray(targets), axis=1) <= settings.tolerance
    if not reached.all() or np.any(best < robot.position_lower - 1e-9) or np.any(
            best > robot.position_upper + 1e-9):
        best = init
    total = path_arc_length([np.vstack([q0[None], best])])
    if total > path_arc_length([np.vstack([q0[None], init])]):
        best = init
    return [joint_line(a, b) for a, b in zip(np.vstack([q0[None], best[:-1]]), best)]
