"""Meshcat helpers shared by both packages: a local server and self-contained HTML replays."""

from __future__ import annotations

import os

from pydrake.geometry import Meshcat, MeshcatParams

from drake_base.atomic_io import save_text


def make_meshcat() -> Meshcat:
    """A Meshcat on localhost with a free port (never a fixed, possibly busy one)."""
    return Meshcat(MeshcatParams(host="localhost", port=0))


def write_static_html(meshcat: Meshcat, path: str | os.PathLike) -> None:
    """Writes the current scene, with any published recording, as one offline HTML file."""
    save_text(path, meshcat.StaticHtml())
