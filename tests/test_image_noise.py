"""An image's pixel noise estimated from the image alone, and the smoothing matched to it."""

import cv2
import numpy as np
import pytest

from drake_rtvs.perception.image_noise import NOISE_RESIDUAL, noise_sigma, smoothing_for


@pytest.fixture(scope="module")
def textured():
    """A clean textured picture: smooth shapes and edges at several scales."""
    rng = np.random.default_rng(0)
    coarse = rng.uniform(0, 255, (24, 32)).astype(np.float32)
    image = cv2.resize(coarse, (512, 384), interpolation=cv2.INTER_CUBIC)
    for _ in range(40):
        centre = tuple(int(x) for x in rng.integers(0, [512, 384]))
        cv2.circle(image, centre, int(rng.integers(5, 40)), float(rng.uniform(0, 255)), -1)
    return np.clip(cv2.GaussianBlur(image, (0, 0), 1.0), 0, 255).astype(np.uint8)


def _noisy(image, sigma, seed=1):
    noise = np.random.default_rng(seed).normal(0.0, sigma, image.shape)
    return np.clip(image + noise, 0, 255).astype(np.uint8)


def test_the_noise_of_an_image_is_read_from_the_image(textured):
    assert noise_sigma(textured) < 3.0  # a clean picture reads its texture's little
    for sigma in (5.0, 12.75, 25.0):
        assert noise_sigma(_noisy(textured, sigma)) == pytest.approx(sigma, rel=0.15)
    assert noise_sigma(np.full((40, 40), 90, np.uint8)) == 0.0
    with pytest.raises(ValueError, match="grey image"):
        noise_sigma(np.zeros((2, 40), np.uint8))


def test_the_matched_smoothing_averages_noise_down_to_the_residual(textured):
    assert smoothing_for(noise_sigma(textured), 1.5) == 1.5  # a clean image keeps its own
    noise = np.random.default_rng(2).normal(0.0, 12.75, (384, 512)).astype(np.float32)
    s = smoothing_for(12.75, 1.5)
    assert s > 1.5 and s % 0.5 == 0
    left = float(cv2.GaussianBlur(noise, (0, 0), s).std())
    assert left <= 1.1 * NOISE_RESIDUAL
    assert float(cv2.GaussianBlur(noise, (0, 0), s - 0.5).std()) > 0.9 * NOISE_RESIDUAL
    with pytest.raises(ValueError, match="residual"):
        smoothing_for(12.75, 1.5, residual=0.0)
