"""An image's pixel noise, estimated from the image alone, and the smoothing that averages it out.

A camera's pixel noise is white: it changes from pixel to pixel, where a scene's texture (and a
render's) is correlated over a few pixels. Immerkaer's difference of Laplacians cancels a
locally linear image, so its response on a noisy image is mostly the noise; its median
absolute value (robust to the edges it also responds to) gives the noise's sigma. A Gaussian of
sigma ``s`` px averages white noise down by ``2 sqrt(pi) s`` (its kernel's l2 norm), which
gives the smoothing that leaves a chosen residual (:func:`smoothing_for`).
"""

from __future__ import annotations

import math

import cv2
import numpy as np

#: Immerkaer's mask (the difference of two Laplacians; its l2 norm is 6).
_MASK = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)
_MASK_NORM = 6.0
#: A Gaussian's sigma per median absolute deviation.
_MAD_SIGMA = 1.4826
#: The noise (grey levels, of 255) a smoothed image may keep: a flow or a detector then sees
#: no more noise than on a clean render (whose estimate reads 0.2-2.5 grey levels).
NOISE_RESIDUAL = 1.0
#: Smoothings are rounded up to a multiple of this (px), so a run's images share a few levels.
SMOOTHING_STEP = 0.5


def noise_sigma(grey: np.ndarray) -> float:
    """The sigma (grey levels) of white pixel noise in the grey uint8 image ``grey``: the
    median absolute response of Immerkaer's mask over every second pixel, as a Gaussian's
    sigma. A texture adds a little (a clean render reads up to about 2.5)."""
    if grey.ndim != 2 or min(grey.shape) < 3:
        raise ValueError(f"noise_sigma needs a grey image of at least 3 x 3, got {grey.shape}")
    response = cv2.filter2D(grey, cv2.CV_32F, _MASK)[1:-1:2, 1:-1:2]
    return _MAD_SIGMA * float(np.median(np.abs(response))) / _MASK_NORM


def smoothing_for(noise: float, least: float, residual: float = NOISE_RESIDUAL,
                  step: float = SMOOTHING_STEP) -> float:
    """The Gaussian's sigma (px) that averages white noise of sigma ``noise`` down to
    ``residual``, rounded up to a multiple of ``step``; ``least`` where that is less (a clean
    image keeps the smoothing it would have had)."""
    if not residual > 0 or not step > 0 or least < 0:
        raise ValueError(f"residual {residual} and step {step} must be > 0, least {least} >= 0")
    needed = noise / (2.0 * math.sqrt(math.pi) * residual)
    return least if needed <= least else step * math.ceil(needed / step)
