"""Shared pieces of both toolkits: the robot registry, kinematics, tables and replays.

Public API (stable)::

    from drake_base import get_robot, known_robots, Robot, to_markdown, write_table
"""

from drake_base._lazy import lazy_api

_API = {
    "Robot": "drake_base.robots",
    "get_robot": "drake_base.robots",
    "known_robots": "drake_base.robots",
    "to_markdown": "drake_base.tables",
    "write_table": "drake_base.tables",
}
__all__ = sorted(_API)
__getattr__, __dir__ = lazy_api(__name__, _API)
