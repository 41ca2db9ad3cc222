"""Progress bars that suit their stream: live on a terminal, a line every few seconds in a log."""

from __future__ import annotations

import sys

from tqdm import tqdm

#: Seconds between progress lines when the stream is a file or a pipe (a log, CI).
LOG_INTERVAL_S = 5.0


def progress_bar(iterable=None, **kwargs) -> tqdm:
    """``tqdm`` that redraws at most every 0.1 s on a terminal and every ``LOG_INTERVAL_S`` s
    otherwise, so a log gets a handful of lines instead of one per step."""
    stream = kwargs.get("file") or sys.stderr
    interactive = hasattr(stream, "isatty") and stream.isatty()
    kwargs.setdefault("mininterval", 0.1 if interactive else LOG_INTERVAL_S)
    if not interactive:
        kwargs.setdefault("maxinterval", max(LOG_INTERVAL_S, kwargs["mininterval"]))
    return tqdm(iterable, **kwargs)
