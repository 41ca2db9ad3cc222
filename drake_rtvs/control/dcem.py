"""RTVS's control generation: the DirectionNN trained online by differentiable cross-entropy
sampling (thesis section 3.2.2, Algorithm 1).

Each MPC step samples ``samples`` inputs beta ~ N(mu, sigma^2), maps them through the DirectionNN
to velocities v_i in [-1, 1]^6, predicts the pseudo-flow h L(Z) v_i (eq. 3.4), scores each by the
flow loss against the target flow (eq. 3.5), takes one Adam step on the mean loss, refits mu and
sigma to the inputs of the top-K velocities (so the sampling distribution really moves between
steps), and returns the velocity of the new mean (``apply="mean"``) or the best sample.

Speed: the flow loss of a velocity is a quadratic form, ||h L v - F||^2 / m =
(h^2 v^T A v - 2 h v^T b + c) / m with A = L^T L (6x6), b = L^T F, c = F^T F, formed once per
step; the network then only ever sees 6-vectors, so a step costs well under a millisecond.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch
from torch import nn


class DirectionNN(nn.Module):
    """6 -> 16 -> 32 -> 256 -> 64 -> 6, ReLU, sigmoid output mapped to [-1, 1]."""

    def __init__(self):
        super().__init__()
        sizes = [6, 16, 32, 256, 64]
        layers: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            layers += [nn.Linear(a, b), nn.ReLU()]
        layers += [nn.Linear(64, 6), nn.Sigmoid()]
        self.net = nn.Sequential(*layers)

    def forward(self, beta: torch.Tensor) -> torch.Tensor:
        return 2.0 * self.net(beta) - 1.0


#: Which velocity a DCEM step applies (see :class:`DcemOptions`).
APPLY_MODES = ("mean", "best")


@dataclass
class DcemOptions:
    samples: int = 8
    top_k: int = 3
    learning_rate: float = 0.005
    horizon: float = 10.0
    sigma_init: float = 1.0
    sigma_min: float = 0.01
    seed: int = 0
    #: The velocity applied: "mean", the DirectionNN's direction at the refitted mean mu scaled
    #: to the flow loss's minimum along it (smooth, and it vanishes with the flow), or "best",
    #: the best sample (the thesis's Algorithm 1; it jitters with the sampling spread).
    apply: str = "mean"


class FlowQuadratic:
    """The flow loss ||h L v - F||^2 / m of any v, from A = L^T L, b = L^T F, c = F^T F."""

    def __init__(self, L: np.ndarray, target: np.ndarray):
        self.A = torch.as_tensor(L.T @ L, dtype=torch.float32)
        self.b = torch.as_tensor(L.T @ target, dtype=torch.float32)
        self.c = float(target @ target)
        self.m = float(len(target))

    def line_minimum(self, v: np.ndarray, horizon: float) -> np.ndarray:
        """``alpha v`` with alpha >= 0 the loss's minimum along the direction ``v``, scaled back
        into [-1, 1]^6 if it leaves it: zero when the flow is (or ``v`` points away from it)."""
        A, b = self.A.double().numpy(), self.b.double().numpy()
        curvature = horizon * float(v @ A @ v)
        alpha = max(0.0, float(v @ b)) / curvature if curvature > 0 else 0.0
        step = alpha * np.asarray(v, float)
        return step / max(1.0, float(np.max(np.abs(step))))

    def __call__(self, v: torch.Tensor, horizon: float) -> torch.Tensor:
        quad = torch.einsum("ni,ij,nj->n", v, self.A, v)
        return (horizon**2 * quad - 2 * horizon * (v @ self.b) + self.c) / self.m


class DcemController:
    """Holds the DirectionNN, its optimiser and the sampling distribution across MPC steps."""

    def __init__(self, options: DcemOptions | None = None):
        self.options = o = options or DcemOptions()
        if o.apply not in APPLY_MODES:
            raise ValueError(f"unknown DCEM velocity {o.apply!r}; choose one of {APPLY_MODES}")
        self._generator = torch.Generator().manual_seed(o.seed)
        torch.manual_seed(o.seed)
        self.net = DirectionNN()
        self.optimizer = torch.optim.Adam(self.net.parameters(), lr=o.learning_rate, fused=True)
        self.mu = torch.zeros(6)
        self.sigma = torch.full((6,), o.sigma_init)

    def step(self, L: np.ndarray, target_flow: np.ndarray) -> tuple[np.ndarray, float]:
        """One MPC step: returns (the applied velocity in [-1, 1]^6, its flow loss)."""
        o = self.options
        loss_of = FlowQuadratic(L, target_flow)
        beta = self.mu + self.sigma * torch.randn(o.samples, 6, generator=self._generator)
        v = self.net(beta)
        losses = loss_of(v, o.horizon)
        self.optimizer.zero_grad(set_to_none=True)
        losses.mean().backward()
        self.optimizer.step()
        with torch.no_grad():
            order = torch.argsort(losses)
            elite = beta[order[: o.top_k]]
            self.mu = elite.mean(0)
            self.sigma = elite.std(0, unbiased=False).clamp_min(o.sigma_min)
            if o.apply == "best":
                best = int(order[0])
                return v[best].detach().numpy().astype(float), float(losses[best])
            v_mean = self.net(self.mu[None])[0].numpy().astype(float)
            v = loss_of.line_minimum(v_mean, o.horizon)
            return v, float(loss_of(torch.as_tensor(v[None], dtype=torch.float32), o.horizon)[0])
