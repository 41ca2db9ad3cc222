"""Figures as the project writes them: a PNG beside a CSV (+ Markdown) of the plotted numbers,
both complete or absent."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

from drake_base.atomic_io import atomic_path
from drake_base.tables import write_table


def new_figure(*args, **kwargs):
    """``plt.subplots`` on the headless Agg backend."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt.subplots(*args, **kwargs)


def save_figure(fig, stem: str | os.PathLike, header: Sequence[str], rows: Sequence[Sequence],
                title: str = "", dpi: int = 110) -> Path:
    """Writes ``stem.png`` and the plotted numbers as ``stem.csv`` / ``stem.md``; closes
    ``fig``; returns the PNG's path."""
    import matplotlib.pyplot as plt

    stem = Path(stem)
    png = stem.with_suffix(".png")
    write_table(stem, header, rows, title)
    with atomic_path(png) as tmp:
        fig.savefig(tmp, dpi=dpi, format="png")
    plt.close(fig)
    return png
