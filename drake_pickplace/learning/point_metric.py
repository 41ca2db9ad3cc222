"""The DeLaN metric of one pair of positions in numpy (float64), the network's weights copied once.

Metric IK asks for H(x, x_goal) and the error it weighs at every step, one pair at a time; for a
network this small (two hidden layers of 64) torch's per-call overhead is nearly all of the cost
(about 0.4 ms a call here, against tens of microseconds for the same arithmetic in numpy).
:class:`PointMetric` computes exactly what :meth:`DelanValue.metric` and :meth:`DelanValue.error`
do, for one pair; batches stay with torch.
"""

from __future__ import annotations

import numpy as np

from drake_pickplace.learning.networks import DelanValue


class PointMetric:
    """``metric(x, x_goal) -> H`` (3x3) and ``error(x, x_goal) -> e`` (3,) of a
    :class:`DelanValue`, for single positions (3,) in m."""

    def __init__(self, model: DelanValue):
        def array(tensor) -> np.ndarray:
            return tensor.detach().double().numpy().copy()

        self.features = model.features
        self.symmetric = model.symmetric
        self.displacement = model.displacement
        self.softplus = model.diagonal == "softplus"
        self.eps = float(model.eps)
        self.mean, self.std = array(model.normalizer.mean), array(model.normalizer.std)
        W1, f = array(model.layer1.weight), len(self.mean)
        self.W1_i, self.W1_j, self.b1 = W1[:, :f].copy(), W1[:, f:].copy(), array(model.layer1.bias)
        self.W2, self.b2 = array(model.layer2.weight), array(model.layer2.bias)
        self.W_heads = np.vstack([array(model.diag_head.weight), array(model.off_head.weight)])
        self.b_heads = np.concatenate([array(model.diag_head.bias), array(model.off_head.bias)])

    def _inputs(self, x: np.ndarray) -> np.ndarray:
        if self.features == "polar":
            r = max(np.hypot(x[0], x[1]), 1e-6)
            x = np.array([x[0], x[1], x[2], r, x[0] / r, x[1] / r])
        return (x - self.mean) / self.std

    def _pair_metric(self, first_i: np.ndarray, first_j: np.ndarray) -> np.ndarray:
        """L L^T + eps I from the first layer's two halves (x_i's with the bias, x_j's)."""
        h = np.maximum(first_i + first_j, 0.0)
        h = np.maximum(self.W2 @ h + self.b2, 0.0)
        heads = self.W_heads @ h + self.b_heads
        d = heads[:3]
        d = np.logaddexp(0.0, d) + self.eps if self.softplus else np.maximum(d, 0.0)
        L = np.array([[d[0], 0.0, 0.0], [heads[3], d[1], 0.0], [heads[4], heads[5], d[2]]])
        H = L @ L.T
        H.flat[::4] += self.eps
        return H

    def metric(self, x, x_goal) -> np.ndarray:
        """H (3, 3) of xyz displacements at x (:meth:`DelanValue.metric`)."""
        x, x_goal = np.asarray(x, float), np.asarray(x_goal, float)
        z_i, z_j = self._inputs(x), self._inputs(x_goal)
        H = self._pair_metric(self.W1_i @ z_i + self.b1, self.W1_j @ z_j)
        if self.symmetric:
            H = 0.5 * (H + self._pair_metric(self.W1_i @ z_j + self.b1, self.W1_j @ z_i))
        if self.displacement == "xyz":
            return H
        J = self._cylindrical_jacobian(x)
        return J.T @ H @ J

    @staticmethod
    def _cylindrical_jacobian(x: np.ndarray) -> np.ndarray:
        r2 = max(x[0] ** 2 + x[1] ** 2, 1e-12)
        r = np.sqrt(r2)
        return np.array([[-x[1] / r2, x[0] / r2, 0.0], [x[0] / r, x[1] / r, 0.0],
                         [0.0, 0.0, 1.0]])

    def error(self, x, x_goal) -> np.ndarray:
        """The xyz error that :meth:`metric` weighs (:meth:`DelanValue.error`)."""
        x, x_goal = np.asarray(x, float), np.asarray(x_goal, float)
        if self.displacement == "xyz":
            return x - x_goal
        cross = x[1] * x_goal[0] - x[0] * x_goal[1]
        dot = x[0] * x_goal[0] + x[1] * x_goal[1]
        d_theta = np.arctan2(cross, dot)
        d_r = np.hypot(x[0], x[1]) - np.hypot(x_goal[0], x_goal[1])
        r = max(np.hypot(x[0], x[1]), 1e-12)
        c, s = x[0] / r, x[1] / r
        return np.array([-s * r * d_theta + c * d_r, c * r * d_theta + s * d_r,
                         x[2] - x_goal[2]])
