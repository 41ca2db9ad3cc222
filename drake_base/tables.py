"""Result tables as CSV (for tools) and Markdown (for people), written side by side."""

from __future__ import annotations

import csv
import io
import os
from collections.abc import Sequence
from pathlib import Path

from drake_base.atomic_io import save_text


def _cell(value) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def finite_mean(values) -> float:
    """Mean of the finite values (NaN when there are none): failed runs are NaN."""
    import math

    kept = [float(v) for v in values if math.isfinite(float(v))]
    return sum(kept) / len(kept) if kept else float("nan")


def to_markdown(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    lines += ["| " + " | ".join(_cell(v) for v in row) + " |" for row in rows]
    return "\n".join(lines) + "\n"


def to_csv(header: Sequence[str], rows: Sequence[Sequence]) -> str:
    buffer = io.StringIO()
    writer = csv.writer(buffer)
    writer.writerow(header)
    writer.writerows(rows)
    return buffer.getvalue()


def write_table(stem: str | os.PathLike, header: Sequence[str], rows: Sequence[Sequence],
                title: str = "") -> tuple[Path, Path]:
    """Writes ``stem.csv`` and ``stem.md``; returns both paths."""
    stem = Path(stem)
    csv_path, md_path = stem.with_suffix(".csv"), stem.with_suffix(".md")
    save_text(csv_path, to_csv(header, rows))
    save_text(md_path, (f"### {title}\n\n" if title else "") + to_markdown(header, rows))
    return csv_path, md_path
