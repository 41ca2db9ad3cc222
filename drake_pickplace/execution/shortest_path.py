"""The shortest collision-free joint path between two configurations of a cell, locally: the
collision-aware oracle's transits.

A path found collision-free (the straight line where it is free, else a planner's path: OMPL's
AORRTC in the oracle) is resampled into waypoints at equal arc length, and one SNOPT program
shortens it: minimise sum_i ||q_i - q_(i-1)|| over the interior waypoints inside the joint
limits, with Drake's ``MinimumDistanceLowerBoundConstraint`` on the cell's
``SceneGraphCollisionChecker`` (its padding, the objects' state and the held object included) at
every waypoint. The result is kept only where the audit of the straight pieces between the
waypoints passes and it is shorter; otherwise the path it started from is returned. Joint arc
length is Euclidean, as everywhere in the project
(:func:`~drake_pickplace.execution.legs.path_arc_length`).
"""

from __future__ import annotations

import numpy as np

from drake_base.paths import path_length

#: Waypoints of the shortened path, its ends included.
WAYPOINTS = 24
#: The clearance (m) each waypoint keeps beyond the checker's padding: the straight pieces
#: between waypoints cut corners by a few millimetres.
MARGIN = 0.01
#: The joint planner's attempts at a colliding piece of the shortened path.
REPAIR_ITERATIONS = 500
#: SNOPT's major iterations (the program stops with its best point so far).
MAJOR_ITERATIONS = 200
#: How far beyond MARGIN the distance constraint looks (m).
INFLUENCE_OFFSET = 0.05
#: The clearance (m) free end configurations keep beyond the checker's padding.
END_MARGIN = 0.001
#: Free ends: the tool centre point within this of its position (m), the hand's axis within
#: this of straight down (rad); the checks after solving allow ten times as much.
END_TOLERANCE = (1e-4, 1e-3)


def resample(path: np.ndarray, count: int) -> np.ndarray:
    """``count`` configurations at equal arc length along the piecewise-linear ``path`` (K, n),
    its ends included."""
    path = np.atleast_2d(np.asarray(path, float))
    arc = np.r_[0.0, np.cumsum(np.linalg.norm(np.diff(path, axis=0), axis=1))]
    if arc[-1] <= 0:
        return np.repeat(path[:1], count, axis=0)
    s = np.linspace(0.0, arc[-1], count)
    return np.column_stack([np.interp(s, arc, path[:, j]) for j in range(path.shape[1])])


class HandDownEnds:
    """The constraints that free end configurations of a path keep: ``robot``'s tool centre
    point at ``x_start`` / ``x_goal`` (m, world), its z axis pointing down, any yaw."""

    def __init__(self, robot, x_start, x_goal):
        self.robot = robot
        self.x_start, self.x_goal = np.asarray(x_start, float), np.asarray(x_goal, float)
        self._context = robot.plant.CreateDefaultContext()

    def constrain(self, prog, q, x: np.ndarray) -> None:
        """Adds to ``prog`` the TCP at ``x`` with the hand down, on the variables ``q``."""
        from pydrake.multibody.inverse_kinematics import (
            AngleBetweenVectorsConstraint,
            PositionConstraint,
        )

        robot, plant = self.robot, self.robot.plant
        X_ET = robot.X_ET
        tol_p, tol_r = END_TOLERANCE
        frame = robot.end_effector_frame()
        prog.AddConstraint(PositionConstraint(plant, plant.world_frame(), x - tol_p, x + tol_p,
                                              frame, X_ET[:3, 3], self._context), q)
        prog.AddConstraint(AngleBetweenVectorsConstraint(
            plant, plant.world_frame(), np.array([0.0, 0.0, -1.0]), frame, X_ET[:3, 2], 0.0,
            tol_r, self._context), q)

    def reaches(self, q: np.ndarray, x: np.ndarray) -> bool:
        """Whether ``q`` puts the TCP at ``x`` with the hand down (10x the tolerances)."""
        from drake_pickplace.ik.grasps import hand_down_error

        (position, angle), (tol_p, tol_r) = hand_down_error(self.robot, q, x), END_TOLERANCE
        return position <= 10 * tol_p and angle <= 10 * tol_r


class ShortestPathProgram:
    """Shortens collision-free joint paths in ``model`` (a
    :class:`~drake_pickplace.cell_collisions.CellCollisionModel`), in the model's current object
    state at each call."""

    def __init__(self, model, waypoints: int = WAYPOINTS, margin: float = MARGIN):
        if waypoints < 3:
            raise ValueError(f"waypoints must be at least 3, got {waypoints}")
        self.model, self.waypoints, self.margin = model, waypoints, margin
        self._context = model.checker.MakeStandaloneModelContext()

    def shorten(self, path: np.ndarray, ends: HandDownEnds | None = None
                ) -> tuple[np.ndarray, str]:
        """(the shortened path, what happened: ``shortened``, ``straight`` where the straight
        line is free, or why the given path was kept). With ``ends`` the path's end
        configurations are free too, each on its tool centre point position with the hand
        pointing down (``path`` starts and ends there): the shortest path between any grasp
        configurations at the two positions, near the given ones."""
        from pydrake.multibody.inverse_kinematics import MinimumDistanceLowerBoundConstraint
        from pydrake.solvers import MathematicalProgram, SnoptSolver, SolverOptions
        from pydrake.symbolic import sqrt

        model = self.model
        path = np.atleast_2d(np.asarray(path, float))
        q_a, q_b = path[0], path[-1]
        if ends is None and model.edge_free(q_a, q_b):
            return np.array([q_a, q_b]), "straight"
        robot = model.robot
        init = resample(path, self.waypoints)
        n = init.shape[1]
        prog = MathematicalProgram()
        inner = prog.NewContinuousVariables(self.waypoints - 2, n, "q")
        if ends is not None:
            q_a, q_b = (prog.NewContinuousVariables(n, name) for name in ("q_start", "q_goal"))
            for q_end, x, guess in ((q_a, ends.x_start, path[0]), (q_b, ends.x_goal, path[-1])):
                prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, q_end)
                ends.constrain(prog, q_end, x)
                prog.SetInitialGuess(q_end, guess)
        fingers = model.full(path[0])[n:]
        f = prog.NewContinuousVariables(len(fingers), "fingers")
        if len(fingers):
            prog.AddBoundingBoxConstraint(fingers, fingers, f)
        distance = MinimumDistanceLowerBoundConstraint(
            model.checker, self.margin, self._context, None, INFLUENCE_OFFSET)
        for k in range(len(inner)):
            prog.AddBoundingBoxConstraint(robot.position_lower, robot.position_upper, inner[k])
            prog.AddConstraint(distance, np.r_[inner[k], f])
        if ends is not None:  # the ends themselves keep the checker's padding
            end_distance = MinimumDistanceLowerBoundConstraint(
                model.checker, END_MARGIN, self._context, None, INFLUENCE_OFFSET)
            for q_end in (q_a, q_b):
                prog.AddConstraint(end_distance, np.r_[q_end, f])
        eps = 1e-8  # smooths the norm at zero
        points = [q_a, *inner, q_b]
        # Symbolic object arrays trip numpy's floating-point flags without any float being wrong.
        with np.errstate(invalid="ignore"):
            for a, b in zip(points[:-1], points[1:]):
                d = b - a
                prog.AddCost(sqrt(d.dot(d) + eps))
        prog.SetInitialGuess(inner, init[1:-1])
        if len(fingers):
            prog.SetInitialGuess(f, fingers)
        options = SolverOptions()
        options.SetOption(SnoptSolver.id(), "Major iterations limit", MAJOR_ITERATIONS)
        result = SnoptSolver().Solve(prog, None, options)
        # SNOPT often stops short of its optimality test on the nonsmooth distance constraint
        # (a point it cannot improve): its point counts where the checks below pass.
        best = np.vstack([result.GetSolution(q_a) if ends is not None else q_a,
                          result.GetSolution(inner),
                          result.GetSolution(q_b) if ends is not None else q_b])
        if ends is not None and not (ends.reaches(best[0], ends.x_start)
                                     and ends.reaches(best[-1], ends.x_goal)):
            return path, "kept: the shortened path's ends leave their positions"
        if not robot.within_limits(best):
            return path, "kept: the shortened path leaves the limits"
        if path_length(best) >= path_length(path):
            return path, "kept: the shortened path is not shorter"
        if not model.audit(best).collision_free:
            best = self._repair(best)
            if best is None or path_length(best) >= path_length(path):
                return path, "kept: the shortened path collides between waypoints"
            return best, "shortened, repaired"
        return best, "shortened"

    def _repair(self, path: np.ndarray) -> np.ndarray | None:
        """``path`` with each straight piece that collides (the waypoints themselves keep
        their distance, a piece can cut a corner or pass a thin obstacle) replaced by the
        joint planner's path between its ends; None where one is not found."""
        from drake_pickplace.execution.joint_planner import rrt_connect

        model, robot = self.model, self.model.robot
        out = [path[0]]
        for a, b in zip(path[:-1], path[1:]):
            piece = rrt_connect(a, b, robot.position_lower, robot.position_upper,
                                model.edge_free, max_iterations=REPAIR_ITERATIONS)
            if piece is None:
                return None
            out += list(piece[1:])
        return np.array(out)
