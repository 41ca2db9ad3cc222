"""Regenerating results as a list of stages, each one command of a package's CLI into its own
folder; a finished stage leaves a marker with its arguments, so a rerun skips it and an
interrupted run resumes at the first unfinished stage (within a stage, commands that resume
by themselves, such as ``dataset``, do)."""

from __future__ import annotations

import json
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path

from drake_base.atomic_io import save_text

MARKER = ".stage.json"
#: Every file a quick run writes starts with this, so no quick figure passes for a full one.
QUICK_PREFIX = "QUICK_"


@dataclass(frozen=True)
class Stage:
    """``argv`` of the CLI writing ``folder``: ``{out}`` stands for that folder, ``{root}`` for
    the results folder and ``{quick}`` for the quick runs' file prefix (to read another
    stage's outputs)."""

    folder: str
    argv: tuple[str, ...]
    what: str
    #: arguments that change how the stage runs, not what it writes (workers, engine): appended
    #: to ``argv`` and left out of its marker, so a resume may change them
    run_argv: tuple[str, ...] = ()


def add_reproduce_arguments(parser, quick_help: str) -> None:
    """``--quick`` and ``--out-dir`` of a ``reproduce`` subcommand."""
    parser.add_argument("--quick", action="store_true",
                        help=f"{quick_help}; every file marked {QUICK_PREFIX}")
    parser.add_argument("--out-dir", default=None,
                        help="results folder (default: results, or out/reproduce_quick with "
                             "--quick)")


def results_folder(out_dir, quick: bool) -> Path:
    """``out_dir``, or the default results folder of the mode."""
    return Path(out_dir or ("out/reproduce_quick" if quick else "results"))


def stage_done(folder: Path, argv: Sequence[str], quick: bool) -> bool:
    """True when ``folder`` holds a stage finished with these arguments and mode."""
    marker = folder / MARKER
    return marker.is_file() and json.loads(marker.read_text()) == {"argv": list(argv),
                                                                   "quick": quick}


def mark_quick(folder: Path) -> None:
    """Renames every output in ``folder`` to ``QUICK_<name>`` (quick runs use smaller sizes)."""
    for path in sorted(folder.rglob("*")):
        if path.is_file() and path.name != MARKER and not path.name.startswith(QUICK_PREFIX):
            os.replace(path, path.with_name(QUICK_PREFIX + path.name))


def run_stages(main: Callable[[list[str]], int], stages: Sequence[Stage], out_dir,
               quick: bool, log=print) -> int:
    """Runs the unfinished ``stages`` in order; returns the first non-zero exit code, or 0."""
    out = Path(out_dir)
    for k, stage in enumerate(stages, 1):
        folder = out / stage.folder
        argv = [a.replace("{out}", str(folder)).replace("{root}", str(out))
                .replace("{quick}", QUICK_PREFIX if quick else "") for a in stage.argv]
        head = f"[{k}/{len(stages)}] {stage.what}"
        if stage_done(folder, argv, quick):
            log(f"{head}: done already ({folder})")
            continue
        log(f"{head}: {' '.join([*argv, *stage.run_argv])}")
        folder.mkdir(parents=True, exist_ok=True)
        code = int(main([*argv, *stage.run_argv]) or 0)
        if code != 0:
            log(f"{head}: exit {code}; rerun the command to resume here")
            return code
        if quick:
            mark_quick(folder)
        save_text(folder / MARKER, json.dumps({"argv": argv, "quick": quick}, indent=1))
    log(f"all {len(stages)} stages done in {out}")
    return 0
