"""The one per-process cache of drake_pickplace: objects that are costly to build and safe to
reuse, by kind.

Every entry is a pure function of its key, so a hit returns what a fresh build would (the IK
solutions are seeded from the target and the settings, never from the call order); each worker
process of a parallel run has its own. The kinds:

* ``ik_programs``: :class:`~drake_pickplace.ik.solutions.IkSolutions` per (robot, starts): one
  ``InverseKinematics`` program re-targeted per point;
* ``ik_solutions``: the IK solutions of one target per (robot, starts, seed, target), which the
  executors and sequencers that visit the same targets share (at most ``IK_SOLUTIONS_MAX``, then
  cleared);
* ``refiners``: :class:`~drake_pickplace.ik.refine.CostToGoSolver` per robot (value-ik) or per
  (robot, ik_starts, refine_starts) (the cost-to-go datasets);
* ``lookaheads``: :class:`~drake_pickplace.execution.value_ik.LookaheadProgram` per (robot,
  horizon);
* ``arc_length_solvers``: :class:`~drake_pickplace.ground_truth.arc_length.ArcLengthSolver` per
  (robot, solver, starts, ik_seeds) (the arc-length datasets);
* ``costs``: the learned costs and networks loaded from checkpoints, per (robot, kind or path).

``CACHE.clear()`` empties every kind (tests that count builds use it).
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from typing import Any

#: Entries of ``ik_solutions`` kept before that kind is cleared (memory, not correctness).
IK_SOLUTIONS_MAX = 20000


class ProcessCache:
    """Built objects by (kind, key): :meth:`get` builds on a miss, ``limits`` caps a kind."""

    def __init__(self, limits: dict[str, int] | None = None):
        self._entries: dict[str, dict[Hashable, Any]] = {}
        self._limits = dict(limits or {})

    def get(self, kind: str, key: Hashable, build: Callable[[], Any]) -> Any:
        entries = self._entries.setdefault(kind, {})
        if key not in entries:
            if len(entries) > self._limits.get(kind, float("inf")):
                entries.clear()
            entries[key] = build()
        return entries[key]

    def __contains__(self, kind_key: tuple[str, Hashable]) -> bool:
        kind, key = kind_key
        return key in self._entries.get(kind, {})

    def clear(self, kind: str | None = None) -> None:
        if kind is None:
            self._entries.clear()
        else:
            self._entries.pop(kind, None)


#: The process's cache (see the module docstring for what it holds).
CACHE = ProcessCache({"ik_solutions": IK_SOLUTIONS_MAX})
