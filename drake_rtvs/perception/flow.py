"""Optical flow: OpenCV's DIS (default) and Farneback, and a plug-in point for any other.

A flow function maps two RGB images (H, W, 3 uint8) to the flow (H, W, 2) in pixels such that
``first(p) ~ second(p + flow(p))``. Register others with :func:`register_flow` or name them as
``"package.module:function"`` (a user's RAFT wrapper, say); nothing is downloaded.
"""

from __future__ import annotations

import importlib
from collections.abc import Callable

import cv2
import numpy as np

FlowFunction = Callable[[np.ndarray, np.ndarray], np.ndarray]

_DIS_PRESETS = {"dis-ultrafast": cv2.DISOPTICAL_FLOW_PRESET_ULTRAFAST,
                "dis-fast": cv2.DISOPTICAL_FLOW_PRESET_FAST,
                "dis-medium": cv2.DISOPTICAL_FLOW_PRESET_MEDIUM}
_REGISTRY: dict[str, Callable[[], FlowFunction]] = {}


def grey(image: np.ndarray) -> np.ndarray:
    """The grey image of an RGB image."""
    return cv2.cvtColor(np.ascontiguousarray(image[..., :3]), cv2.COLOR_RGB2GRAY)


def _dis(preset: int) -> FlowFunction:
    dis = cv2.DISOpticalFlow_create(preset)

    def flow(first: np.ndarray, second: np.ndarray) -> np.ndarray:
        return dis.calc(grey(first), grey(second), None)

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
