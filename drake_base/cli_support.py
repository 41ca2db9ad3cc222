"""Pieces both command lines share: argument checks that fail before any long work, and the
options naming a user's robots file and models folder."""

from __future__ import annotations

import argparse
import math
import shlex
import sys
from dataclasses import dataclass

from drake_base.cli_options import add_options, option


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


def add_subcommand(subparsers, name: str, help: str, models_dir: bool = False
                   ) -> argparse.ArgumentParser:
    """A subcommand parser that shows every option's default, with ``--robots-file`` (and
    ``--models-dir`` when ``models_dir``: the commands that read or write networks)."""
    parser = subparsers.add_parser(name, help=help, description=help,
                                   formatter_class=HelpFormatter)
    add_model_sources(parser, models_dir)
    return parser


@dataclass
class ModelSources:
    """Where a user's robots and networks live, outside the package (every subcommand's
    ``--robots-file`` and, where networks are read or written, ``--models-dir``)."""

    robots_file: str | None = option(
        None, help="a robots YAML file whose entries join models/robots.yaml (a relative "
                   "model_url is read from the file's folder; several: $DRAKE_PLANNING_ROBOTS)",
        metavar="FILE")
    models_dir: str | None = option(
        None, help="folder searched for ROBOT_{delan,mlp,cost_to_go}.pt before the shipped "
                   "networks (also $DRAKE_PLANNING_MODELS_DIR)", metavar="DIR")


def add_model_sources(parser: argparse.ArgumentParser, models_dir: bool = True) -> None:
    """``--robots-file`` (and ``--models-dir``) on ``parser``."""
    add_options(parser, ModelSources, only=("robots_file", "models_dir") if models_dir
                else ("robots_file",))


def apply_robots_files(prog: str, argv) -> None:
    """Adds the ``--robots-file`` files anywhere in ``argv`` to the registry, before the
    parsers (whose robot choices they extend) are built; a bad file exits 2 naming it."""
    pre = argparse.ArgumentParser(prog=prog, add_help=False, allow_abbrev=False)
    add_model_sources(pre, models_dir=False)
    known, _ = pre.parse_known_args([a for a in argv if a not in ("-h", "--help")])
    from drake_base.robots import use_robots_file

    path = getattr(known, "robots_file", None)
    if path:
        try:
            use_robots_file(path)
        except (ValueError, FileNotFoundError) as e:
            pre.exit(2, f"{prog}: error: --robots-file: {e}\n")


def _apply_models_dir(args: argparse.Namespace) -> None:
    from drake_base.packages import use_models_dir

    if getattr(args, "models_dir", None):
        use_models_dir(args.models_dir, create=getattr(args, "creates_models_dir", False))


def run_main(parser: argparse.ArgumentParser, argv=None) -> int:
    """Parses and dispatches to ``args.func``; input errors exit 2 with one clear line. Build
    ``parser`` after :func:`apply_robots_files`."""
    argv = sys.argv[1:] if argv is None else list(argv)
    args = parser.parse_args(argv)
    # the command as given (provenance of what it writes), also when called as main(argv)
    args.command_line = shlex.join([parser.prog, *argv])
    if not hasattr(args, "func"):
        parser.print_help()
        return 0
    try:
        _apply_models_dir(args)
        return int(args.func(args) or 0)
    except (ValueError, FileNotFoundError) as e:
        parser.exit(2, f"{parser.prog}: error: {e}\n")
    except KeyboardInterrupt:
        parser.exit(130, f"{parser.prog}: interrupted\n")
