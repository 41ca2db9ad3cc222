"""Pieces both command lines share: argument checks that fail before any long work."""

from __future__ import annotations

import argparse
import math
import shlex
import sys


def positive_int(text: str) -> int:
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not an integer") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"{text!r} must be at least 1")
    return value


def finite_float(text: str) -> float:
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"{text!r} is not a number") from None
    if not math.isfinite(value):
        raise argparse.ArgumentTypeError(f"{text!r} is not a finite number")
    return value


def nonnegative_float(text: str) -> float:
    value = finite_float(text)
    if value < 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be >= 0")
    return value


def positive_float(text: str) -> float:
    value = finite_float(text)
    if value <= 0:
        raise argparse.ArgumentTypeError(f"{text!r} must be > 0")
    return value


class HelpFormatter(argparse.HelpFormatter):
    """Appends each option's default to its help line (unless it has none or says it already)."""

    def _get_help_string(self, action: argparse.Action) -> str:
        text = action.help or ""
        if ("%(default)" in text or "default" in text or action.default in (None, False)
                or action.default is argparse.SUPPRESS or action.required):
            return text
        return f"{text} (default: %(default)s)"


def add_subcommand(subparsers, name: str, help: str) -> argparse.ArgumentParser:
    """A subcommand parser that shows every option's default."""
    return subparsers.add_parser(name, help=help, description=help, formatter_class=HelpFormatter)


def run_main(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parses and dispatches to ``args.func``; input errors exit 2 with one clear line."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    # the command as given (provenance of what it writes), also when called as main(argv)
    args.command_line = shlex.join([parser.prog, *argv])
    if not hasattr(args, "func"):
        parser.print_help()
        return 0
    try:
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    except KeyboardInterrupt:
        parser.exit(130, f"{parser.prog}: interrupted\n")
