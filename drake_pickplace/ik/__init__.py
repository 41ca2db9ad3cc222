"""The run-time inverse-kinematics toolbox the executors and the ground-truth generators share.

* :mod:`~drake_pickplace.ik.seeds`: batched damped-least-squares projection onto a point (seeds,
  reachability);
* :mod:`~drake_pickplace.ik.solutions`: several IK solutions per target (Drake
  ``InverseKinematics``, multi-start), memoised for the executors;
* :mod:`~drake_pickplace.ik.joint_space`: 2 pi equivalents of revolute joints, the nearest
  solution;
* :mod:`~drake_pickplace.ik.refine`: the nearest configuration that reaches a point
  (:class:`~drake_pickplace.ik.refine.CostToGoSolver`);
* :mod:`~drake_pickplace.ik.solvers`: the nonlinear solvers with the project's tolerances.
"""
