"""Meshcat helpers shared by both packages: a local server and self-contained HTML replays."""

from __future__ import annotations

import functools
import gc
import os

from pydrake.geometry import Meshcat, MeshcatParams

from drake_base.atomic_io import save_text


def make_meshcat() -> Meshcat:
    """A Meshcat on localhost with a free port (never a fixed, possibly busy one)."""
    return Meshcat(MeshcatParams(host="localhost", port=0))


def freed_on_this_thread(function):
    """Wraps a function that builds a Meshcat (and a Diagram around it) so that, once it
    returns, both are freed on the calling thread.

    Drake aborts when a Meshcat is destroyed on a thread other than the one that made it. A
    Diagram holding a Meshcat lives in a reference cycle (its systems point back at it), so
    without this the cyclic collector frees it later, on whichever thread happens to trigger a
    collection: in a Jupyter kernel or a worker pool, often another one."""

    @functools.wraps(function)
    def wrapper(*args, **kwargs):
        try:
            return function(*args, **kwargs)
        finally:
            gc.collect()

    return wrapper


def write_static_html(meshcat: Meshcat, path: str | os.PathLike) -> None:
    """Writes the current scene, with any published recording, as one offline HTML file."""
    save_text(path, meshcat.StaticHtml())


def frame_points(meshcat: Meshcat, points, margin: float = 1.8, min_radius: float = 0.25,
                 direction=(1.0, -1.2, 0.8)) -> None:
    """Points the viewer's camera at the bounding box of ``points`` (N, 3), from ``direction``,
    far enough back that the box fills most of the view."""
    import numpy as np

    points = np.asarray(points, float).reshape(-1, 3)
    lower, upper = points.min(axis=0), points.max(axis=0)
    centre = (lower + upper) / 2
    radius = max(float(np.linalg.norm(upper - lower)) / 2, min_radius)
    view = np.asarray(direction, float) / np.linalg.norm(direction)
    meshcat.SetCameraPose(centre + margin * radius * view, centre)


def record_frames(meshcat: Meshcat, diagram, context, frames, set_frame):
    """Records a replay: for each (time, item) in ``frames`` calls ``set_frame(context, item)``
    and publishes the diagram's visualizers at that time; then publishes the recording. (The
    first frame is published before the recording starts too: a mesh whose loading the viewer
    defers, such as a glTF file, is shown only if its object exists outside the animation.)"""
    from pydrake.geometry import MeshcatVisualizer

    visualizers = [s for s in diagram.GetSystems() if isinstance(s, MeshcatVisualizer)]
    frames = list(frames)
    if frames:
        set_frame(context, frames[0][1])
        diagram.ForcedPublish(context)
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
