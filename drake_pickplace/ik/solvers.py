"""The nonlinear solvers of the IK and arc-length programs, with the project's tolerances."""

from __future__ import annotations

from pydrake.solvers import IpoptSolver, SnoptSolver, SolverOptions

SOLVERS = ("snopt", "ipopt")
#: A point counts as reached when FK is this close (m).
POSITION_TOLERANCE = 1e-6


def make_solver(name: str):
    if name == "snopt":
        solver = SnoptSolver()
        options = SolverOptions()
        options.SetOption(solver.solver_id(), "Major feasibility tolerance", 1e-10)
        options.SetOption(solver.solver_id(), "Major optimality tolerance", 1e-8)
    elif name == "ipopt":
        solver = IpoptSolver()
        options = SolverOptions()
        options.SetOption(solver.solver_id(), "tol", 1e-10)
        options.SetOption(solver.solver_id(), "print_level", 0)
    else:
        raise ValueError(f"unknown solver {name!r}; choose one of {', '.join(SOLVERS)}")
    if not solver.available() or not solver.enabled():
        raise RuntimeError(f"solver {name!r} is not available in this Drake build")
    return solver, options
