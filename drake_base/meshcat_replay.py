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


def record_frames(meshcat: Meshcat, diagram, context, frames, set_frame):
    """Records a replay: for each (time, item) in ``frames`` calls ``set_frame(context, item)``
    and publishes the diagram's visualizers at that time; then publishes the recording."""
    from pydrake.geometry import MeshcatVisualizer

    visualizers = [s for s in diagram.GetSystems() if isinstance(s, MeshcatVisualizer)]
    for v in visualizers:
        v.StartRecording(set_transforms_while_recording=False)
    for t, item in frames:
        context.SetTime(float(t))
        set_frame(context, item)
        diagram.ForcedPublish(context)
    for v in visualizers:
        v.StopRecording()
        v.PublishRecording()


def resample(t, values, frame_rate: float = 30.0):
    """(time, value) pairs at ``frame_rate`` from samples ``values`` at times ``t`` (held)."""
    import numpy as np

    t = np.asarray(t, float)
    grid = np.arange(0.0, t[-1] + 1e-9, 1.0 / frame_rate) if t[-1] > 0 else np.zeros(1)
    index = np.clip(np.searchsorted(t, grid, side="right") - 1, 0, len(t) - 1)
    return [(g, values[i]) for g, i in zip(grid, index)] + [(t[-1], values[-1])]
