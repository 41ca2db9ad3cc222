"""A video of what the camera saw during a servo run: goal | current | difference, step by step.

Each frame shows the goal image, the current image re-rendered at the run's camera pose (or arm
configuration) and their absolute difference (a heat map), under a strip with the step, the
photometric error and the pose error to the goal. ``.mp4`` (``mp4v``) and ``.avi`` (``MJPG``) are
written with OpenCV; ``.gif`` and ``.png`` (an animated PNG) with Pillow, and an ``.mp4`` falls
back to a ``.gif`` beside it when OpenCV's build has no MPEG-4 writer.
"""

from __future__ import annotations

import warnings
from pathlib import Path

import cv2
import numpy as np

from drake_base.atomic_io import atomic_path
from drake_rtvs.perception.photometric import CONVERGED
from drake_rtvs.scenes.scene import Scene
from drake_rtvs.se3 import pose_error

#: Video formats by suffix: OpenCV's fourcc, or None for the formats written with Pillow.
FORMATS = {".mp4": "mp4v", ".avi": "MJPG", ".gif": None, ".png": None}
#: Height (px) of the text strip above the images.
STRIP = 44


def check_video_path(path, what: str = "video") -> Path:
    """``path`` as a Path when its suffix names a :data:`FORMATS` entry, else a clear error."""
    path = Path(path)
    if path.suffix.lower() not in FORMATS:
        raise ValueError(f"{what} {str(path)!r}: the suffix must be one of "
                         f"{', '.join(FORMATS)}")
    return path


def frame_steps(steps: int, max_frames: int) -> np.ndarray:
    """The steps 0..``steps`` shown: every k-th (at most ``max_frames``), and always the last."""
    if max_frames < 2:
        raise ValueError(f"max_frames must be at least 2, got {max_frames}")
    stride = max(1, int(np.ceil((steps + 1) / max_frames)))
    return np.unique(np.r_[np.arange(0, steps + 1, stride), steps])


def difference_image(current: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """|current - goal| (mean over RGB), as an RGB heat map (black: equal, yellow: 128+)."""
    diff = np.abs(current.astype(np.int16) - goal.astype(np.int16)).mean(axis=2)
    grey = np.clip(2.0 * diff, 0, 255).astype(np.uint8)
    return cv2.applyColorMap(grey, cv2.COLORMAP_INFERNO)[..., ::-1]


def compose_frame(goal: np.ndarray, current: np.ndarray, text: str) -> np.ndarray:
    """One RGB frame: goal | current | difference under a strip with ``text``, each panel
    labelled."""
    panels = [goal, current, difference_image(current, goal)]
    h, w = goal.shape[:2]
    frame = np.zeros((STRIP + h, 3 * w, 3), np.uint8)
    font = cv2.FONT_HERSHEY_SIMPLEX
    for k, (panel, label) in enumerate(zip(panels, ("goal", "current", "|current - goal|"))):
        frame[STRIP:, k * w:(k + 1) * w] = panel
        cv2.putText(frame, label, (k * w + 8, STRIP + 22), font, 0.6, (0, 0, 0), 3, cv2.LINE_AA)
        cv2.putText(frame, label, (k * w + 8, STRIP + 22), font, 0.6, (255, 255, 255), 1,
                    cv2.LINE_AA)
    cv2.putText(frame, text, (8, 29), font, 0.7, (255, 255, 255), 1, cv2.LINE_AA)
    return frame


def frame_text(step: int, steps: int, photometric: float, X_WC: np.ndarray,
               X_WC_goal: np.ndarray) -> str:
    """The strip's text: step, photometric error (and the threshold) and pose error."""
    t, r = pose_error(X_WC, X_WC_goal)
    return (f"step {step}/{steps}   photometric error {photometric:,.0f} "
            f"(converged < {CONVERGED:g})   pose error {100 * t:.1f} cm, {r:.1f} deg")


def write_run_video(scene: Scene, path, X_WC: np.ndarray, photometric_error: np.ndarray,
                    q: np.ndarray | None = None, *, max_frames: int = 600,
                    fps: float = 25.0) -> Path:
    """Writes the video of a run (camera poses ``X_WC`` (K+1, 4, 4), its ``photometric_error``
    (K+1,), and eye-in-hand its joint angles ``q`` (K+1, n)) to ``path`` and returns the path
    written (a ``.gif`` beside an ``.mp4`` where no MPEG-4 writer is available)."""
    from drake_rtvs.scenes.scene_builder import SceneRenderer
    from drake_rtvs.servo import render_goal

    path = check_video_path(path)
    if (scene.arm is None) != (q is None):
        raise ValueError(f"scene {scene.name!r} ({scene.kind}): the video "
                         + ("takes no q" if scene.arm is None else "needs the run's q"))
    steps = len(X_WC) - 1
    if len(photometric_error) < steps + 1:
        raise ValueError(f"photometric_error has {len(photometric_error)} values for "
                         f"{steps + 1} poses")
    renderer = SceneRenderer(scene)
    goal = render_goal(scene)[0]

    def frames():
        for k in frame_steps(steps, max_frames):
            current = renderer.image(X_WC[k]) if q is None else renderer.image(q=q[k])
            text = frame_text(int(k), steps, float(photometric_error[k]), X_WC[k],
                              scene.X_WC_goal)
            yield compose_frame(goal, current, text)

    return write_frames(path, frames(), fps)


def write_frames(path: Path, frames, fps: float) -> Path:
    """Writes RGB ``frames`` (an iterable of equal-size arrays) as a video at ``path``
    (complete or absent) and returns the path written."""
    fourcc = FORMATS[path.suffix.lower()]
    if fourcc is None:
        return _write_with_pillow(path, frames, fps)
    frames = iter(frames)
    first = next(frames)
    with atomic_path(path) as tmp:
        writer = cv2.VideoWriter(str(tmp), cv2.VideoWriter_fourcc(*fourcc), fps,
                                 (first.shape[1], first.shape[0]))
        if not writer.isOpened():
            writer = None
        else:
            for frame in (first, *frames):
                writer.write(np.ascontiguousarray(frame[..., ::-1]))
            writer.release()
    if writer is None:
        fallback = path.with_suffix(".gif")
        warnings.warn(f"OpenCV cannot write {path.suffix} ({fourcc}) here; writing {fallback}",
                      stacklevel=2)
        return _write_with_pillow(fallback, [first, *frames], fps)
    return path


def _write_with_pillow(path: Path, frames, fps: float) -> Path:
    """An animated GIF or PNG at half resolution (GIFs: a 256-colour palette per frame)."""
    from PIL import Image

    images = [Image.fromarray(np.ascontiguousarray(f[::2, ::2])) for f in frames]
    with atomic_path(path) as tmp:
        images[0].save(tmp, format="GIF" if path.suffix.lower() == ".gif" else "PNG",
                       save_all=True, append_images=images[1:],
                       duration=int(round(1000 / fps)), loop=0)
    return path
