"""RTVS's control generation: the DirectionNN trained online by differentiable cross-entropy
sampling (thesis section 3.2.2, Algorithm 1).

Each MPC step samples ``samples`` inputs beta ~ N(mu, sigma^2), maps them through the DirectionNN
to velocities v_i in [-1, 1]^6, predicts the pseudo-flow h L(Z) v_i (eq. 3.4), scores each by the
flow loss against the target flow (eq. 3.5), takes one Adam step on the mean loss, refits mu and
sigma to the inputs of the top-K velocities (so the sampling distribution really moves between
steps), and returns the velocity of the new mean (``apply="mean"``) or the best sample.

Speed: the flow loss of a velocity is a quadratic form, ||h L v - F||^2 / m =
(h^2 v^T A v - 2 h v^T b + c) / m with A = L^T L (6x6), b = L^T F, c = F^T F, formed once per
step; the network then only ever sees 6-vectors. Its forward and backward passes and Adam are
written out in NumPy on one flat parameter vector (:class:`MlpAdam`): a step is a few dozen
small array operations, well under a millisecond. The network starts from PyTorch's
initialisation of :class:`DirectionNN` (the same weights for the same seed).
"""

from __future__ import annotations

import copy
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
    #: Sample-and-train iterations per MPC step (each: draw, one Adam step on the DirectionNN,
    #: refit the sampling distribution) before the velocity is read off; the thesis trains 1.
    #: More let the network track a goal flow that changes between steps (actuation noise
    #: moves it by about as much as the step near the goal).
    iterations: int = 1
    sigma_init: float = 1.0
    sigma_min: float = 0.01
    seed: int = 0
    #: The velocity applied: "mean", the DirectionNN's direction at the refitted mean mu scaled
    #: to the flow loss's minimum along it (smooth, and it vanishes with the flow), or "best",
    #: the best sample (the thesis's Algorithm 1; it jitters with the sampling spread).
    apply: str = "mean"
    #: Sample and train in whitened velocity coordinates u, v = P u with P = (L^T L)^(-1/2)
    #: scaled to the strongest mode (:func:`whitening`): one Adam step then gains on every mode
    #: of the flow loss alike, also on the nearly unobservable ones (a translation that the
    #: flow barely tells from a rotation), which plain DCEM corrects slowest. False: v itself
    #: (the thesis).
    precondition: bool = False


def clamp_velocity(v: np.ndarray) -> np.ndarray:
    """``v`` scaled down uniformly (direction kept) until it lies within [-1, 1]^6."""
    return v / max(1.0, float(np.max(np.abs(v))))


def whitening(A: np.ndarray, max_gain: float = 100.0) -> np.ndarray:
    """P = U diag(sqrt(l_max / max(l, l_max / max_gain^2))) U^T for A = U diag(l) U^T: the
    quadratic form u^T P A P u has every eigenvalue l_max (those below l_max / max_gain^2 lifted
    only that far); P is symmetric and leaves the strongest mode as it is."""
    eigenvalues, U = np.linalg.eigh(A)
    top = max(float(eigenvalues[-1]), 1e-300)
    gains = np.sqrt(top / np.maximum(eigenvalues, top / max_gain**2))
    return (U * gains) @ U.T


class FlowQuadratic:
    """The flow loss ||h L v - F||^2 / m of any v, from A = L^T L, b = L^T F, c = F^T F (NumPy
    for the DCEM step, ``__call__`` on torch tensors for the autograd baselines)."""

    def __init__(self, L: np.ndarray, target: np.ndarray):
        self.A_np = L.T @ L
        self.b_np = L.T @ target
        self.c = float(target @ target)
        self.m = float(len(target))
        self._torch: tuple[torch.Tensor, torch.Tensor] | None = None

    def transformed(self, P: np.ndarray) -> FlowQuadratic:
        """The same loss as a function of u, v = P u."""
        out = copy.copy(self)
        out.A_np, out.b_np, out._torch = P.T @ self.A_np @ P, P.T @ self.b_np, None
        return out

    def __call__(self, v: torch.Tensor, horizon: float) -> torch.Tensor:
        if self._torch is None:
            self._torch = (torch.as_tensor(self.A_np, dtype=torch.float32),
                           torch.as_tensor(self.b_np, dtype=torch.float32))
        A, b = self._torch
        quad = torch.einsum("ni,ij,nj->n", v, A, v)
        return (horizon**2 * quad - 2 * horizon * (v @ b) + self.c) / self.m

    def losses(self, v: np.ndarray, horizon: float) -> np.ndarray:
        """The loss of each row of ``v`` (N, 6)."""
        quad = np.einsum("ni,ij,nj->n", v, self.A_np, v)
        return (horizon**2 * quad - 2 * horizon * (v @ self.b_np) + self.c) / self.m

    def gradient(self, v: np.ndarray, horizon: float) -> np.ndarray:
        """d loss_n / d v_n for each row of ``v`` (N, 6)."""
        return (2 * horizon**2 * v @ self.A_np - 2 * horizon * self.b_np) / self.m

    def line_minimum(self, v: np.ndarray, horizon: float) -> np.ndarray:
        """``alpha v`` with alpha >= 0 the loss's minimum along the direction ``v``, scaled back
        into [-1, 1]^6 if it leaves it: zero when the flow is (or ``v`` points away from it)."""
        v = np.asarray(v, float)
        curvature = horizon * float(v @ self.A_np @ v)
        alpha = max(0.0, float(v @ self.b_np)) / curvature if curvature > 0 else 0.0
        return clamp_velocity(alpha * v)


class MlpAdam:
    """A ReLU MLP with a sigmoid output mapped to [-1, 1], and Adam (PyTorch's defaults), on one
    flat float64 parameter vector: forward, backward and update written out."""

    def __init__(self, module: DirectionNN, learning_rate: float,
                 betas: tuple[float, float] = (0.9, 0.999), eps: float = 1e-8):
        linears = [m for m in module.net if isinstance(m, nn.Linear)]
        shapes = [(tuple(m.weight.shape), tuple(m.bias.shape)) for m in linears]
        self.theta = np.concatenate([np.r_[m.weight.detach().numpy().ravel(),
                                           m.bias.detach().numpy().ravel()] for m in linears]
                                    ).astype(float)
        self.grad = np.zeros_like(self.theta)
        self._m, self._v = np.zeros_like(self.theta), np.zeros_like(self.theta)
        self._work = np.zeros((2, len(self.theta)))  # (Adam's scratch: no temporaries)
        self._shapes = [(wo, wi, bo) for (wo, wi), (bo,) in shapes]
        self.lr, self.betas, self.eps, self.t = learning_rate, betas, eps, 0
        self._make_views()

    def _make_views(self) -> None:
        """Per-layer (W, b) views into ``theta`` and ``grad``."""
        self.layers, self._grads, offset = [], [], 0
        for wo, wi, bo in self._shapes:
            w = slice(offset, offset + wo * wi)
            b = slice(w.stop, w.stop + bo)
            self.layers.append((self.theta[w].reshape(wo, wi), self.theta[b]))
            self._grads.append((self.grad[w].reshape(wo, wi), self.grad[b]))
            offset = b.stop

    def __getstate__(self) -> dict:
        return {k: v for k, v in self.__dict__.items() if k not in ("layers", "_grads")}

    def __setstate__(self, state: dict) -> None:  # a copy's views must alias its own vectors
        self.__dict__.update(state)
        self._make_views()

    def forward(self, x: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        """The outputs (N, 6) in [-1, 1] and the activations the backward pass needs."""
        activations = [x]
        for W, b in self.layers[:-1]:
            x = np.maximum(x @ W.T + b, 0.0)
            activations.append(x)
        W, b = self.layers[-1]
        s = 1.0 / (1.0 + np.exp(-(x @ W.T + b)))
        activations.append(s)
        return 2.0 * s - 1.0, activations

    def backward(self, activations: list[np.ndarray], grad_out: np.ndarray) -> None:
        """Writes d(loss)/d(theta) into ``grad`` given d(loss)/d(outputs)."""
        s = activations[-1]
        g = grad_out * 2.0 * s * (1.0 - s)
        for i in range(len(self.layers) - 1, -1, -1):
            x = activations[i]
            gW, gb = self._grads[i]
            np.matmul(g.T, x, out=gW)
            np.sum(g, axis=0, out=gb)
            if i:
                g = (g @ self.layers[i][0]) * (x > 0)

    def adam_step(self) -> None:
        """One Adam update of ``theta`` from ``grad`` (in place, in the order of
        m = b1 m + (1 - b1) g, v = b2 v + (1 - b2) g g,
        theta -= (lr / (1 - b1^t)) m / (sqrt(v / (1 - b2^t)) + eps))."""
        b1, b2 = self.betas
        self.t += 1
        scaled, denominator = self._work
        np.multiply(self.grad, 1 - b1, out=scaled)
        self._m *= b1
        self._m += scaled
        np.multiply(self.grad, 1 - b2, out=scaled)
        scaled *= self.grad
        self._v *= b2
        self._v += scaled
        np.divide(self._v, 1 - b2**self.t, out=denominator)
        np.sqrt(denominator, out=denominator)
        denominator += self.eps
        np.multiply(self._m, self.lr / (1 - b1**self.t), out=scaled)
        scaled /= denominator
        self.theta -= scaled


class DcemController:
    """Holds the DirectionNN, its optimiser and the sampling distribution across MPC steps."""

    def __init__(self, options: DcemOptions | None = None):
        self.options = o = options or DcemOptions()
        if o.apply not in APPLY_MODES:
            raise ValueError(f"unknown DCEM velocity {o.apply!r}; choose one of {APPLY_MODES}")
        if not (isinstance(o.iterations, int) and o.iterations >= 1):
            raise ValueError(f"DCEM iterations must be an integer >= 1, got {o.iterations!r}")
        self._rng = np.random.default_rng(o.seed)
        torch.manual_seed(o.seed)
        self.net = MlpAdam(DirectionNN(), o.learning_rate)
        self.mu = np.zeros(6)
        self.sigma = np.full(6, o.sigma_init)

    def _iterate(self, trained: FlowQuadratic) -> tuple[np.ndarray, np.ndarray]:
        """One sample-and-train iteration on the loss ``trained`` of the network's output: the
        samples' velocities and losses (the distribution refitted to the elite)."""
        o = self.options
        beta = self.mu + self.sigma * self._rng.standard_normal((o.samples, 6))
        v, activations = self.net.forward(beta)
        losses = trained.losses(v, o.horizon)
        self.net.backward(activations, trained.gradient(v, o.horizon) / o.samples)
        self.net.adam_step()
        order = np.argsort(losses, kind="stable")
        elite = beta[order[: o.top_k]]
        self.mu = elite.mean(0)
        self.sigma = np.maximum(elite.std(0), o.sigma_min)
        return v[order], losses[order]

    def step(self, L: np.ndarray, target_flow: np.ndarray) -> tuple[np.ndarray, float]:
        """One MPC step: returns (the applied velocity in [-1, 1]^6, its flow loss)."""
        o = self.options
        loss_of = FlowQuadratic(L, target_flow)
        P = whitening(loss_of.A_np) if o.precondition else None
        trained = loss_of if P is None else loss_of.transformed(P)  # the loss of the NN's output
        for _ in range(o.iterations):
            v, losses = self._iterate(trained)
        if o.apply == "best":
            if P is None:
                return v[0], float(losses[0])
            v = clamp_velocity(P @ v[0])
            return v, float(loss_of.losses(v[None], o.horizon)[0])
        direction = self.net.forward(self.mu[None])[0][0]
        v = loss_of.line_minimum(direction if P is None else P @ direction, o.horizon)
        return v, float(loss_of.losses(v[None], o.horizon)[0])
