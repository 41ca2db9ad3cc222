"""Optical flow: OpenCV's DIS (default) and Farneback, and a plug-in point for any other.

A flow function maps two RGB images (H, W, 3 uint8) to the flow (H, W, 2) in pixels such that
``first(p) ~ second(p + flow(p))``. Register others with :func:`register_flow` or name them as
``"package.module:function"`` (a user's RAFT wrapper, say); nothing is downloaded. A flow
function may be called from several threads at once (a law's depth worker, its copies).
"""

from __future__ import annotations

import importlib
import threading
from collections.abc import Callable

import cv2
import numpy as np

FlowFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]

_DIS_PRESETS = {"dis-ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
                "dis-fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
                "dis-medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}
_REGISTRY: dict[str, Callable[[], FlowFunction]] = {}


def rgb(image: np.ndarray) -> np.ndarray:
    """A contiguous RGB copy of an RGBA (or RGB) image (a strided view of an RGBA buffer would
    cost a slow copy at every use)."""
    image = np.asarray(image)
    return cv2.cvtColor(image, cv2.COLOR_RGBA2RGB) if image.shape[-1] == 4 else image.copy()


def grey(image: np.ndarray) -> np.ndarray:
    """The grey image of an RGB image (a grey image as it is)."""
    if image.ndim == 2:
        return image
    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)


#: The images the flow compares (:func:`flow_input`): ``grey`` (the thesis), or ``normalised``:
#: smoothed and locally contrast-normalised, so a gain, a contrast, a slowly varying shading
#: (a moved light), sensor noise and a mild blur change it little.
FLOW_INPUTS = ("grey", "normalised")
#: ``normalised``: the smoothing (px) that averages sensor noise out and a blur's mismatch
#: away, the window (px) of the local mean and spread, and the spread (grey levels) below
#: which a region counts as flat (its noise is not amplified).
SMOOTHING_SIGMA = 1.5
LOCAL_WINDOW = 21
FLAT_SPREAD = 6.0


def normalised_grey(image: np.ndarray, smoothing: float = SMOOTHING_SIGMA,
                    window: int = LOCAL_WINDOW, flat: float = FLAT_SPREAD) -> np.ndarray:
    """The grey image smoothed by a Gaussian of ``smoothing`` px, less its local mean, over its
    local spread (box windows of ``window`` px; spreads below ``flat`` count as ``flat``),
    mapped to uint8 as 128 + 40 z: invariant to an affine change of brightness, and to one
    that varies slowly across the image."""
    g = cv2.GaussianBlur(grey(image).astype(np.float32), (0, 0), smoothing)
    centred = cv2.subtract(g, cv2.blur(g, (window, window)))
    # (the box filter's running sums can leave a flat region's variance a rounding below 0;
    # OpenCV's element-wise operations, not numpy's temporaries: the loop's hot path)
    spread = cv2.sqrt(cv2.max(cv2.blur(cv2.multiply(centred, centred), (window, window)),
                              flat * flat))
    z = cv2.divide(centred, spread)
    return np.clip(128.0 + 40.0 * z, 0, 255).astype(np.uint8)


def flow_input(name: str) -> Callable[[np.ndarray], np.ndarray]:
    """The image preparation ``name`` of :data:`FLOW_INPUTS`: RGB (or grey) to grey uint8."""
    if name not in FLOW_INPUTS:
        raise ValueError(f"unknown flow input {name!r}; choose one of {', '.join(FLOW_INPUTS)}")
    return grey if name == "grey" else normalised_grey


#: ``dis-light``: DIS's fast preset with this many variational refinement iterations (the
#: preset's 5 take about half its time here; 2 move the flow by 0.06 px median near a goal).
LIGHT_REFINEMENT_ITERATIONS = 2


def per_thread(factory: Callable[[], object]) -> Callable[[], object]:
    """``get()``: the calling thread's own object made by ``factory`` (an OpenCV algorithm
    object is not safe to call from two threads at once, and a law's copies and its depth
    worker share its flow and its detector)."""
    local = threading.local()

    def get():
        if not hasattr(local, "value"):
            local.value = factory()
        return local.value

    return get


def _dis(preset: int, refinement_iterations: int | None = None) -> FlowFunction:
    def create():
        dis = cv2.DISOpticalFlow_create(preset)
        if refinement_iterations is not None:
            dis.setVariationalRefinementIterations(refinement_iterations)
        return dis

    dis = per_thread(create)

    def flow(first: np.ndarray, second: np.ndarray) -> np.ndarray:
        return dis().calc(grey(first), grey(second), None)

    return flow


def _farneback() -> FlowFunction:
    def flow(first: np.ndarray, second: np.ndarray) -> np.ndarray:
        return cv2.calcOpticalFlowFarneback(grey(first), grey(second), None, 0.5, 4, 21, 4,
                                            7, 1.5, 0)

    return flow


def register_flow(name: str, factory: Callable[[], FlowFunction]) -> None:
    _REGISTRY[name] = factory


for _name, _preset in _DIS_PRESETS.items():
    register_flow(_name, lambda p=_preset: _dis(p))
register_flow("dis", lambda: _dis(cv2.DISOPTICAL_FLOW_PRESET_FAST))
register_flow("dis-light", lambda: _dis(cv2.DISOPTICAL_FLOW_PRESET_FAST,
                                        LIGHT_REFINEMENT_ITERATIONS))
register_flow("farneback", _farneback)


def flow_names() -> list[str]:
    return sorted(_REGISTRY)


def make_flow(name: str = "dis") -> FlowFunction:
    """A flow function by registered name or ``module:function`` (a factory or a flow)."""
    if name in _REGISTRY:
        return _REGISTRY[name]()
    if ":" in name:
        module, _, attr = name.partition(":")
        try:
            target = getattr(importlib.import_module(module), attr)
        except (ImportError, AttributeError) as e:
            raise ValueError(f"flow {name!r} cannot be imported: {e}") from None
        return target
    raise ValueError(f"unknown flow {name!r}; known: {', '.join(flow_names())} or module:function")
