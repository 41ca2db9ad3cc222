"""Image and calibration perturbations the controller does not know about.

Each image perturbation is named, drawn from its own seed and combinable (ART-VS's and ViT-VS's
protocol, with the goal image left clean):

* ``illumination``: a brightness gain in [0.4, 1.6] and a contrast factor in [0.6, 1.4], drawn
  per run, drifting slowly within it (a reflected random walk of ``DRIFT`` a step);
* ``light``: the scene's lights moved between the goal and the current render (each direction
  turned 20-45 degrees about a random axis, its intensity scaled by 0.7-1.3; applied by the
  renderer, :func:`moved_lights`);
* ``occlusion``: with probability 0.5, a patch of 2-33% of the image, aspect 0.3-3.3, of a random
  colour, moving slowly (1-3 px a step) and bouncing off the borders;
* ``noise``: Gaussian pixel noise, sigma 0.05 of full scale, new each step;
* ``blur``: a Gaussian blur of a kernel of 3, 5 or 7 px, drawn per run;
* ``all``: every one of them.

They are applied in the order light (render), blur (optics), illumination, occlusion, noise
(sensor). Calibration errors (:func:`miscalibrated`) give the controller intrinsics with a focal
length off by a fraction and a principal point off by some pixels; :func:`hand_eye_error` an
eye-in-hand controller a camera mount off by some millimetres and degrees.
"""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np

from drake_rtvs.perception.interaction import Intrinsics

#: The image perturbations by name, in the order they are applied ("light" at the renderer).
PERTURBATIONS = ("light", "blur", "illumination", "occlusion", "noise")
ALL = "all"
#: Ranges of the per-run draws.
GAIN = (0.4, 1.6)
CONTRAST = (0.6, 1.4)
DRIFT = 0.004  # the gain's and the contrast's random-walk step (per control step)
OCCLUSION_PROBABILITY = 0.5
OCCLUSION_AREA = (0.02, 0.33)
OCCLUSION_ASPECT = (0.3, 3.3)
OCCLUSION_SPEED_PX = (1.0, 3.0)
NOISE_SIGMA = 0.05  # of full scale (255)
BLUR_KERNELS = (3, 5, 7)
LIGHT_TURN_DEG = (20.0, 45.0)
LIGHT_SCALE = (0.7, 1.3)


def parse_perturbations(names) -> tuple[str, ...]:
    """The perturbations of ``names`` (a comma-separated string or a sequence; ``all`` for every
    one), in application order; a clear error on an unknown name."""
    if isinstance(names, str):
        names = [n for n in names.split(",") if n.strip()]
    names = [n.strip() for n in names]
    unknown = [n for n in names if n not in (*PERTURBATIONS, ALL)]
    if unknown:
        raise ValueError(f"unknown perturbation {', '.join(map(repr, unknown))}; choose from "
                         f"{', '.join((*PERTURBATIONS, ALL))} (comma-separated)")
    chosen = set(PERTURBATIONS) if ALL in names else set(names)
    return tuple(n for n in PERTURBATIONS if n in chosen)


def _reflect(x: float, low: float, high: float) -> float:
    """``x`` reflected into [low, high]."""
    span = high - low
    y = (x - low) % (2 * span)
    return low + (y if y <= span else 2 * span - y)


@dataclasses.dataclass
class Occluder:
    """A moving rectangle: top-left corner (px), size (px), velocity (px a step), RGB colour."""

    corner: np.ndarray
    size: np.ndarray
    velocity: np.ndarray
    colour: np.ndarray

    def advance(self, width: int, height: int) -> None:
        """Moves one step, bouncing off the image borders."""
        limit = np.array([width, height], float) - self.size
        self.corner = self.corner + self.velocity
        for axis in range(2):
            if self.corner[axis] < 0 or self.corner[axis] > limit[axis]:
                self.velocity[axis] = -self.velocity[axis]
                self.corner[axis] = np.clip(self.corner[axis], 0, limit[axis])

    def draw(self, image: np.ndarray) -> None:
        x0, y0 = np.floor(self.corner).astype(int)
        w, h = np.ceil(self.size).astype(int)
        image[y0:y0 + h, x0:x0 + w] = self.colour


class ImagePerturbation:
    """The image perturbations ``names`` of one run, drawn from ``seed``: ``perturb(image)``
    returns the perturbed copy of the current image and advances the run's drifts by a step.
    (The ``light`` perturbation is the renderer's, :func:`moved_lights`; it is a no-op here.)"""

    def __init__(self, names, seed: int, width: int, height: int):
        self.names = parse_perturbations(names)
        self.width, self.height = int(width), int(height)
        # One stream for the per-run draws, one for the per-step noise: adding a perturbation
        # never changes another's draws.
        draws = {n: np.random.default_rng([seed, k]) for k, n in enumerate(PERTURBATIONS)}
        self._rng = draws["noise"]
        self._walk = np.random.default_rng([seed, len(PERTURBATIONS)])
        rng = draws["illumination"]
        self.gain, self.contrast = rng.uniform(*GAIN), rng.uniform(*CONTRAST)
        self.blur_kernel = int(draws["blur"].choice(BLUR_KERNELS))
        rng = draws["occlusion"]
        self.occluder: Occluder | None = None
        if "occlusion" in self.names and rng.uniform() < OCCLUSION_PROBABILITY:
            area = rng.uniform(*OCCLUSION_AREA) * self.width * self.height
            aspect = np.exp(rng.uniform(*np.log(OCCLUSION_ASPECT)))  # width / height
            size = np.array([np.sqrt(area * aspect), np.sqrt(area / aspect)])
            size = np.minimum(size, [self.width - 1, self.height - 1])
            corner = rng.uniform(0, 1, 2) * ([self.width, self.height] - size)
            angle = rng.uniform(0, 2 * np.pi)
            speed = rng.uniform(*OCCLUSION_SPEED_PX)
            self.occluder = Occluder(corner, size, speed * np.array([np.cos(angle),
                                                                      np.sin(angle)]),
                                     rng.integers(0, 256, 3).astype(np.uint8))

    def __call__(self, image: np.ndarray) -> np.ndarray:
        out = np.asarray(image, np.uint8)[..., :3].copy()
        if "blur" in self.names:
            out = cv2.GaussianBlur(out, (self.blur_kernel, self.blur_kernel), 0)
        if "illumination" in self.names:
            bright = out.astype(np.float32) * self.gain
            mean = float(bright.mean())
            out = np.clip(mean + self.contrast * (bright - mean), 0, 255).astype(np.uint8)
            step = self._walk.normal(0.0, DRIFT, 2)
            self.gain = _reflect(self.gain + step[0], *GAIN)
            self.contrast = _reflect(self.contrast + step[1], *CONTRAST)
        if self.occluder is not None:
            self.occluder.draw(out)
            self.occluder.advance(self.width, self.height)
        if "noise" in self.names:
            noisy = out + self._rng.normal(0.0, NOISE_SIGMA * 255, out.shape)
            out = np.clip(noisy, 0, 255).astype(np.uint8)
        return out


def moved_lights(lights, seed: int):
    """Copies of Drake ``LightParameter`` s ``lights`` turned and rescaled as the ``light``
    perturbation draws them from ``seed`` (the same for every light of a run: one rotation)."""
    import copy

    from pydrake.common.eigen_geometry import AngleAxis
    from pydrake.math import RotationMatrix

    rng = np.random.default_rng([seed, len(PERTURBATIONS) + 1])
    axis = rng.normal(size=3)
    angle = np.deg2rad(rng.uniform(*LIGHT_TURN_DEG))
    R = RotationMatrix(AngleAxis(angle, axis / np.linalg.norm(axis))).matrix()
    moved = []
    for light in lights:
        turned = copy.copy(light)
        turned.direction = R @ np.asarray(light.direction, float)
        turned.intensity = light.intensity * rng.uniform(*LIGHT_SCALE)
        moved.append(turned)
    return moved


def miscalibrated(k: Intrinsics, focal_error: float = 0.0, principal_error_px: float = 0.0,
                  seed: int = 0) -> Intrinsics:
    """The intrinsics a controller believes: focal lengths times (1 + ``focal_error``), the
    principal point moved ``principal_error_px`` pixels in a direction drawn from ``seed``."""
    if not -0.9 < focal_error < 10:
        raise ValueError(f"focal error {focal_error} must be a fraction above -0.9")
    if principal_error_px < 0:
        raise ValueError(f"principal point error {principal_error_px} px must be >= 0")
    angle = np.random.default_rng([seed, len(PERTURBATIONS) + 2]).uniform(0, 2 * np.pi)
    return dataclasses.replace(k, fx=k.fx * (1 + focal_error), fy=k.fy * (1 + focal_error),
                               cx=k.cx + principal_error_px * np.cos(angle),
                               cy=k.cy + principal_error_px * np.sin(angle))


def hand_eye_error(X_FC: np.ndarray, error_m: float = 0.0, error_deg: float = 0.0,
                   seed: int = 0) -> np.ndarray:
    """The camera mount X_FC a controller believes: the true one moved ``error_m`` (m) in a
    direction and turned ``error_deg`` about an axis, both drawn from ``seed``."""
    from drake_rtvs.se3 import rotation_about

    if error_m < 0 or error_deg < 0:
        raise ValueError(f"hand-eye error {error_m} m, {error_deg} deg must be >= 0")
    rng = np.random.default_rng([seed, len(PERTURBATIONS) + 3])
    direction, axis = rng.normal(size=3), rng.normal(size=3)
    offset = np.eye(4)
    offset[:3, :3] = rotation_about(axis, np.deg2rad(error_deg))
    offset[:3, 3] = error_m * direction / np.linalg.norm(direction)
    return np.asarray(X_FC, float) @ offset
