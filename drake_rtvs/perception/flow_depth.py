"""The depth proxy from the flow between the last two images (DFVS), and its normalisation.

Two-view depth: the flow F(I_{t-1}, I_t) is the image motion of the step just executed. Its
rotational part does not depend on depth and its translational part scales with the inverse
depth rho = 1/Z, so per grid point rho is the least-squares scale that maps the predicted
unit-depth translational flow onto the measured flow minus the predicted rotational flow (the
step is the commanded one: with actuation noise the estimate degrades, as on a real robot).
Where the camera barely translated the points keep the median.

Normalisation (eq. 3.7): Z_s = nu (1 / (1 + exp(-Z)) - 0.5), nu = 0.4, a sigmoid that bounds the
heavy outliers of flow-based depth. It is applied to the proxy relative to its median and the
median scale restored afterwards, so the squashing acts on outliers without changing the units
the interaction matrix needs (applied to raw values, a sigmoid of 1/m numbers would also shrink
every depth by an arbitrary factor).
"""

from __future__ import annotations

import numpy as np

NU = 0.4

#: Depth sources of the flow laws: the method (two-view flow depth with eq. 3.7), the raw proxy
#: without eq. 3.7, and the true depth image (an oracle ablation).
DEPTH_MODES = ("flow-normalised", "flow", "true")


def sigmoid_squash(z: np.ndarray, nu: float = NU) -> np.ndarray:
    """Eq. 3.7: nu * (sigmoid(Z) - 0.5), in [0, nu / 2) for Z >= 0."""
    return nu * (1.0 / (1.0 + np.exp(-np.asarray(z, float))) - 0.5)


def normalise(inverse_depth: np.ndarray, nu: float = NU) -> np.ndarray:
    """Eq. 3.7 on the proxy relative to its median, median scale restored (see the module)."""
    rho = np.asarray(inverse_depth, float)
    median = float(np.median(rho[rho > 0])) if np.any(rho > 0) else 1.0
    return median * sigmoid_squash(rho / median, nu) / sigmoid_squash(1.0, nu)


def parallax_sums(flow_prev: np.ndarray, L_unit: np.ndarray,
                  step: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Per point a . b and |a|^2 (P,) for one step: a the predicted translational flow at unit
    inverse depth, b the measured flow ``flow_prev`` (2P,) minus the rotational flow of ``step``
    (6,: metres and radians); the least-squares inverse depth is a . b / |a|^2."""
    a = (L_unit[:, :3] @ step[:3]).reshape(-1, 2)  # translational flow at rho = 1
    b = (flow_prev - L_unit[:, 3:] @ step[3:]).reshape(-1, 2)  # measured minus rotational
    return np.sum(a * b, axis=1), np.sum(a * a, axis=1)


def inverse_depth_from_sums(ab: np.ndarray, aa: np.ndarray, previous: np.ndarray | None = None,
                            min_parallax_px: float = 0.5,
                            max_inverse_depth: float = 20.0) -> np.ndarray:
    """ab / aa, clipped to [0, ``max_inverse_depth``]; a point with aa below
    ``min_parallax_px``^2 carries no depth information and keeps its ``previous`` estimate, or
    the median of the informative points."""
    rho = np.clip(ab / np.maximum(aa, 1e-12), 0.0, max_inverse_depth)
    informative = aa >= min_parallax_px**2
    if previous is not None:
        return np.where(informative, rho, previous)
    fill = float(np.median(rho[informative])) if np.any(informative) else 0.5
    return np.where(informative, rho, fill)


def two_view_inverse_depth(flow_prev: np.ndarray, L_unit: np.ndarray, step: np.ndarray,
                           previous: np.ndarray | None = None, min_parallax_px: float = 0.5,
                           max_inverse_depth: float = 20.0) -> np.ndarray:
    """Per-point inverse depth from the last step's flow (2P,) given the interaction matrix at
    unit inverse depth ``L_unit`` (2P, 6, translational columns scale with rho) and the executed
    ``step`` (6,: metres and radians).

    A point whose predicted translational flow at 1 m is below ``min_parallax_px`` carries no
    depth information (small steps near the goal, points near the focus of expansion): it keeps
    its ``previous`` estimate, or the median of the informative points."""
    return inverse_depth_from_sums(*parallax_sums(flow_prev, L_unit, step), previous,
                                   min_parallax_px, max_inverse_depth)


class AccumulatedInverseDepth:
    """Multi-view depth: the least-squares inverse depth over the recent steps, not the last one.

    Per grid point rho = sum_k w_k a_k . b_k / sum_k w_k |a_k|^2 over the steps k so far (a_k the
    predicted unit-depth translational flow of step k, b_k its measured minus rotational flow, as
    in :func:`two_view_inverse_depth`), each older step's weight multiplied by
    exp(-s / ``memory``) per step, s the fraction of the scene depth the camera moved (|t| times
    the median inverse depth): the depth is forgotten as the camera moves, not as time passes.
    A step counts by its parallax squared, so the small steps near the goal, where actuation
    noise is as large as the commanded step and the two-view estimate is mostly noise, barely
    move the depth that the large steps of the approach measured. ``memory = 0`` keeps only the
    last step: the two-view proxy."""

    def __init__(self, memory: float = 0.05, min_parallax_px: float = 0.5,
                 max_inverse_depth: float = 20.0):
        if memory < 0:
            raise ValueError(f"depth memory must be >= 0, got {memory}")
        self.memory, self.min_parallax_px = memory, min_parallax_px
        self.max_inverse_depth = max_inverse_depth
        self._num: np.ndarray | None = None
        self._den: np.ndarray | None = None
        self.rho: np.ndarray | None = None

    def update(self, flow_prev: np.ndarray, L_unit: np.ndarray, step: np.ndarray) -> np.ndarray:
        """The inverse depth (P,) after the step ``step`` (6,: metres, radians) whose flow is
        ``flow_prev`` (2P,)."""
        ab, aa = parallax_sums(flow_prev, L_unit, step)
        limits = (self.min_parallax_px, self.max_inverse_depth)
        if self.memory == 0 or self._num is None:  # two views (the first step: seeds the sums)
            self.rho = inverse_depth_from_sums(ab, aa, self.rho, *limits)
            if self.memory > 0:
                self._num, self._den = self.rho * aa, aa
            return self.rho
        keep = np.exp(-float(np.linalg.norm(step[:3])) * float(np.median(self.rho)) / self.memory)
        self._num = keep * self._num + ab
        self._den = keep * self._den + aa
        self.rho = inverse_depth_from_sums(self._num, self._den, self.rho, *limits)
        return self.rho


def scale_aligned_mse(proxy: np.ndarray, truth: np.ndarray) -> float:
    """MSE of ``proxy`` against ``truth`` after the best positive scale (a proxy has no units)."""
    proxy = np.asarray(proxy, float).ravel()
    truth = np.asarray(truth, float).ravel()
    ok = np.isfinite(proxy) & np.isfinite(truth)
    proxy, truth = proxy[ok], truth[ok]
    scale = float(proxy @ truth / max(proxy @ proxy, 1e-12))
    return float(np.mean((scale * proxy - truth) ** 2))


def inverse_depth_from_image(depth: np.ndarray, near: float, far: float) -> np.ndarray:
    """Inverse depth (1/m) of depth-image samples (m), clipped to the camera's range; points
    beyond it (inf, nan) count as ``far``."""
    z = np.nan_to_num(np.asarray(depth, float), nan=far, posinf=far)
    return 1.0 / np.clip(z, near, far)
