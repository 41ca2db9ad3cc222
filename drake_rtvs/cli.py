"""``drake-rtvs``: real-time flow-based visual servoing (RTVS) in Drake."""

from __future__ import annotations

import argparse

from drake_base.cli_support import run_main


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="drake-rtvs", description=__doc__)
    parser.add_subparsers(title="subcommands", metavar="COMMAND")
    return parser


def main(argv=None) -> int:
    return run_main(build_parser(), argv)
