"""The learned arc-length value functions (torch): the DeLaN metric network and the MLP baseline.

What is regressed: the network's v(x_i, x_j) is quadratic in the displacement, while the data is
an arc length (radians), linear in it. We regress v against the *square* of the arc length, i.e.
``sqrt(v)`` estimates the arc length; every consumer (the ``value`` command, the sequencer's edge
costs, the tables) reports ``sqrt(v)`` in radians, and the metric IK uses H as the metric of the
quadratic form. The MLP predicts the arc length directly (softplus output).
"""

from __future__ import annotations

import torch
from torch import nn

DIAGONALS = ("softplus", "relu")


class Normalizer(nn.Module):
    """Affine input normalisation, stored with the model: (x - mean) / std."""

    def __init__(self, mean: torch.Tensor | None = None, std: torch.Tensor | None = None):
        super().__init__()
        self.register_buffer("mean", torch.zeros(3) if mean is None else mean.float())
        self.register_buffer("std", torch.ones(3) if std is None else std.float())

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class DelanValue(nn.Module):
    """v(x_i, x_j) = (x_i - x_j)^T H (x_i - x_j), H = L L^T + eps I, L = L_d + L_o.

    L_d is diagonal and positive by construction (softplus + eps by default, or the method's
    ReLU), L_o strictly lower triangular from a linear head; the input is (x_i, x_j), two hidden
    layers of 64 (thesis Fig. 4.1).
    """

    kind = "delan"

    def __init__(self, hidden: int = 64, diagonal: str = "softplus", eps: float = 1e-3):
        super().__init__()
        if diagonal not in DIAGONALS:
            raise ValueError(f"diagonal must be one of {DIAGONALS}, got {diagonal!r}")
        self.diagonal = diagonal
        self.eps = eps
        self.normalizer = Normalizer()
        self.layer1 = nn.Linear(6, hidden)
        self.layer2 = nn.Linear(hidden, hidden)
        self.diag_head = nn.Linear(hidden, 3)
        self.off_head = nn.Linear(hidden, 3)

    def _hidden(self, h1_pre: torch.Tensor) -> torch.Tensor:
        return torch.relu(self.layer2(torch.relu(h1_pre)))

    def factors(self, h: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(L diagonal (.., 3), L strictly-lower entries l21, l31, l32 (.., 3)) from features."""
        d = self.diag_head(h)
        d = torch.nn.functional.softplus(d) + self.eps if self.diagonal == "softplus" else (
            torch.relu(d))
        return d, self.off_head(h)

    def _features(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        z = torch.cat([self.normalizer(x_i), self.normalizer(x_j)], dim=-1)
        return self._hidden(self.layer1(z))

    @staticmethod
    def _quadratic(d, o, dx, eps):
        # ||L^T dx||^2 written out for 3x3 lower-triangular L (no matrices built).
        y1 = d[..., 0] * dx[..., 0] + o[..., 0] * dx[..., 1] + o[..., 1] * dx[..., 2]
        y2 = d[..., 1] * dx[..., 1] + o[..., 2] * dx[..., 2]
        y3 = d[..., 2] * dx[..., 2]
        return y1 * y1 + y2 * y2 + y3 * y3 + eps * (dx * dx).sum(-1)

    def forward(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """v (..,) for positions (.., 3) each; in squared radians."""
        d, o = self.factors(self._features(x_i, x_j))
        return self._quadratic(d, o, x_i - x_j, self.eps)

    def metric(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """H (.., 3, 3), symmetric positive definite."""
        d, o = self.factors(self._features(x_i, x_j))
        L = torch.diag_embed(d)
        L[..., 1, 0] = o[..., 0]
        L[..., 2, 0] = o[..., 1]
        L[..., 2, 1] = o[..., 2]
        return L @ L.transpose(-1, -2) + self.eps * torch.eye(3, dtype=d.dtype)

    def arc_length(self, x_i, x_j):
        return torch.sqrt(self(x_i, x_j))

    def cost_matrix(self, points: torch.Tensor) -> torch.Tensor:
        """sqrt(v) between every ordered pair of ``points`` (P, 3) -> (P, P).

        The first layer is split into its x_i and x_j halves and evaluated once per point."""
        z = self.normalizer(points)
        w = self.layer1.weight
        a = z @ w[:, :3].T
        b = z @ w[:, 3:].T + self.layer1.bias
        h = self._hidden(a[:, None, :] + b[None, :, :])
        d, o = self.factors(h)
        dx = points[:, None, :] - points[None, :, :]
        return torch.sqrt(self._quadratic(d, o, dx, self.eps))


class MlpValue(nn.Module):
    """The method's baseline: 3 layers, leaky ReLU, softplus output = the arc length itself."""

    kind = "mlp"

    def __init__(self, hidden: int = 64):
        super().__init__()
        self.normalizer = Normalizer()
        self.net = nn.Sequential(nn.Linear(6, hidden), nn.LeakyReLU(), nn.Linear(hidden, hidden),
                                 nn.LeakyReLU(), nn.Linear(hidden, 1), nn.Softplus())

    def forward(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """The squared arc length, to share the DeLaN's training target."""
        return self.arc_length(x_i, x_j) ** 2

    def arc_length(self, x_i, x_j):
        z = torch.cat([self.normalizer(x_i), self.normalizer(x_j)], dim=-1)
        return self.net(z)[..., 0]

    def cost_matrix(self, points: torch.Tensor) -> torch.Tensor:
        P = points.shape[0]
        return self.arc_length(points[:, None, :].expand(P, P, 3),
                               points[None, :, :].expand(P, P, 3))


MODELS = {"delan": DelanValue, "mlp": MlpValue}


def make_model(kind: str, **kwargs) -> nn.Module:
    if kind not in MODELS:
        raise ValueError(f"unknown model {kind!r}; choose one of {', '.join(MODELS)}")
    return MODELS[kind](**kwargs)
