"""``drake-pickplace``: learned arc-length value functions for pick-and-place."""

from __future__ import annotations

import argparse

from drake_base.cli_support import run_main


def _cmd_robots(args: argparse.Namespace) -> int:
    from drake_base.robots import get_robot, known_robots

    names = [args.robot] if args.robot else known_robots()
    for name in names:
        print(get_robot(name).describe())
    return 0


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-pickplace", description=__doc__)
    sub = parser.add_subparsers(title="subcommands", metavar="COMMAND")
    p = sub.add_parser("robots", help="print each robot's joints and limits")
    p.add_argument("--robot", help="only this robot")
    p.set_defaults(func=_cmd_robots)
    return parser


def main(argv=None) -> int:
    return run_main(build_parser(), argv)
