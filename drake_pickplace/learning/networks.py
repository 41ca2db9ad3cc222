"""The learned arc-length value functions (torch): the DeLaN metric network and the MLP baseline.

What is regressed: the network's v(x_i, x_j) is quadratic in the displacement, while the data is
an arc length (radians), linear in it. We regress v against the *square* of the arc length, i.e.
``sqrt(v)`` estimates the arc length; every consumer (the ``value`` command, the sequencer's edge
costs, the tables) reports ``sqrt(v)`` in radians, and the metric IK uses H as the metric of the
quadratic form. The MLP predicts the arc length directly (softplus output).

Options beside the thesis's configuration (``features="xyz", symmetric=False``, the defaults):

* ``features="polar"``: each point enters as (x, y, z, r, cos theta, sin theta), theta the angle
  around the base's z axis and r the distance from it, so that going around the base either way
  (the ridge of Fig. 4.2) is a simple function of the inputs.
* ``symmetric=True``: v(a, b) = v(b, a) exactly, the mean over both orders (for the DeLaN the
  mean of H(a, b) and H(b, a), still positive definite).
* ``displacement="cylindrical"`` (DeLaN): the quadratic form acts on the displacement in
  cylindrical coordinates around the base's z axis, d = (theta_i - theta_j, r_i - r_j,
  z_i - z_j), the angle difference taken the short way round, instead of x_i - x_j: turning the
  base joint by d theta costs d theta whatever the radius, and the straight line in xyz between
  two points on either side of the base is no measure of the motion between them. H is then the
  metric of d; :meth:`DelanValue.metric` returns it pulled back to xyz at x_i (J^T H J).

The first layer takes the two points' features side by side, so for a cost matrix it is split
into its x_i and x_j halves and evaluated once per point (:meth:`DelanValue.cost_matrix`).
"""

from __future__ import annotations

import torch
from torch import nn

DIAGONALS = ("softplus", "relu")
FEATURES = {"xyz": 3, "polar": 6}
DISPLACEMENTS = ("xyz", "cylindrical")
#: Pairs per block of :meth:`DelanValue.cost_matrix`: its two (block, hidden) buffers stay in a
#: core's L2 cache (2048 x 64 floats: 0.5 MB each; measured best of 512-16384 on this machine).
PAIR_BLOCK = 2048
_add_relu = torch.ops.aten._add_relu.out


def point_features(x: torch.Tensor, features: str) -> torch.Tensor:
    """Per-point network inputs (.., FEATURES[features]) from positions (.., 3) in m."""
    if features == "xyz":
        return x
    r = torch.hypot(x[..., 0], x[..., 1]).clamp_min(1e-6)[..., None]
    return torch.cat([x, r, x[..., :2] / r], dim=-1)


def displacement(x_i: torch.Tensor, x_j: torch.Tensor, kind: str) -> torch.Tensor:
    """The displacement (.., 3) from x_j to x_i (positions (.., 3), m) that the DeLaN's quadratic
    form acts on: x_i - x_j, or (theta_i - theta_j in (-pi, pi], r_i - r_j, z_i - z_j)."""
    if kind == "xyz":
        return x_i - x_j
    cross = x_i[..., 1] * x_j[..., 0] - x_i[..., 0] * x_j[..., 1]
    dot = x_i[..., 0] * x_j[..., 0] + x_i[..., 1] * x_j[..., 1]
    r_i, r_j = torch.hypot(x_i[..., 0], x_i[..., 1]), torch.hypot(x_j[..., 0], x_j[..., 1])
    return torch.stack([torch.atan2(cross, dot), r_i - r_j, x_i[..., 2] - x_j[..., 2]], dim=-1)


def displacement_jacobian(x: torch.Tensor, kind: str) -> torch.Tensor:
    """d displacement(x, x_j) / d x (.., 3, 3) at positions x (.., 3)."""
    J = torch.zeros(*x.shape[:-1], 3, 3, dtype=x.dtype)
    if kind == "xyz":
        return J + torch.eye(3, dtype=x.dtype)
    r2 = (x[..., 0] ** 2 + x[..., 1] ** 2).clamp_min(1e-12)
    r = torch.sqrt(r2)
    J[..., 0, 0], J[..., 0, 1] = -x[..., 1] / r2, x[..., 0] / r2
    J[..., 1, 0], J[..., 1, 1] = x[..., 0] / r, x[..., 1] / r
    J[..., 2, 2] = 1.0
    return J


def displacement_in_xyz(x_i: torch.Tensor, x_j: torch.Tensor, kind: str) -> torch.Tensor:
    """The xyz vector e at x_i (.., 3) whose first-order image is the displacement, J(x_i) e =
    displacement(x_i, x_j): x_i - x_j, or the angle along the circle through x_i plus the radial
    and height differences. e^T (J^T H J) e = d^T H d, so the metric pulled back to xyz acts on
    it as H on d (metric IK's error)."""
    if kind == "xyz":
        return x_i - x_j
    d = displacement(x_i, x_j, kind)
    r = torch.hypot(x_i[..., 0], x_i[..., 1]).clamp_min(1e-12)
    c, s = x_i[..., 0] / r, x_i[..., 1] / r
    return torch.stack([-s * r * d[..., 0] + c * d[..., 1], c * r * d[..., 0] + s * d[..., 1],
                        d[..., 2]], dim=-1)


class Normalizer(nn.Module):
    """Affine input normalisation, stored with the model: (x - mean) / std."""

    def __init__(self, dim: int = 3):
        super().__init__()
        self.register_buffer("mean", torch.zeros(dim))
        self.register_buffer("std", torch.ones(dim))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return (x - self.mean) / self.std


class _PairNetwork(nn.Module):
    """What both networks share: per-point features, their normalisation, the symmetry option."""

    kind = ""

    def __init__(self, features: str, symmetric: bool):
        super().__init__()
        if features not in FEATURES:
            raise ValueError(f"features must be one of {tuple(FEATURES)}, got {features!r}")
        self.features = features
        self.symmetric = symmetric
        self.normalizer = Normalizer(FEATURES[features])

    def inputs(self, x: torch.Tensor) -> torch.Tensor:
        """Normalised per-point inputs (.., F) of positions (.., 3)."""
        return self.normalizer(point_features(x, self.features))

    def _pair_input(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        return torch.cat([self.inputs(x_i), self.inputs(x_j)], dim=-1)

    def _symmetrize(self, matrix: torch.Tensor) -> torch.Tensor:
        return 0.5 * (matrix + matrix.T) if self.symmetric else matrix


class DelanValue(_PairNetwork):
    """v(x_i, x_j) = d^T H d, H = L L^T + eps I, L = L_d + L_o, d = x_i - x_j (the method) or
    the cylindrical displacement (:func:`displacement`).

    L_d is diagonal and positive by construction (softplus + eps by default, or the method's
    ReLU), L_o strictly lower triangular from a linear head; the input is (x_i, x_j), two hidden
    layers of ``hidden`` (64 in thesis Fig. 4.1).
    """

    kind = "delan"

    def __init__(self, hidden: int = 64, diagonal: str = "softplus", eps: float = 1e-3,
                 features: str = "xyz", symmetric: bool = False, displacement: str = "xyz"):
        super().__init__(features, symmetric)
        if diagonal not in DIAGONALS:
            raise ValueError(f"diagonal must be one of {DIAGONALS}, got {diagonal!r}")
        if displacement not in DISPLACEMENTS:
            raise ValueError(f"displacement must be one of {DISPLACEMENTS}, got {displacement!r}")
        self.diagonal = diagonal
        self.displacement = displacement
        self.eps = eps
        self.layer1 = nn.Linear(2 * FEATURES[features], hidden)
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

    def _factors(self, x_i: torch.Tensor, x_j: torch.Tensor):
        return self._factors_of(self._pair_input(x_i, x_j))

    def _factors_of(self, pair_input: torch.Tensor):
        return self.factors(self._hidden(self.layer1(pair_input)))

    @staticmethod
    def _quadratic(d, o, dx, eps):
        # ||L^T dx||^2 written out for 3x3 lower-triangular L (no matrices built).
        y1 = d[..., 0] * dx[..., 0] + o[..., 0] * dx[..., 1] + o[..., 1] * dx[..., 2]
        y2 = d[..., 1] * dx[..., 1] + o[..., 2] * dx[..., 2]
        y3 = d[..., 2] * dx[..., 2]
        return y1 * y1 + y2 * y2 + y3 * y3 + eps * (dx * dx).sum(-1)

    def forward(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """v (..,) for positions (.., 3) each; in squared radians."""
        dx = displacement(x_i, x_j, self.displacement)
        v = self._quadratic(*self._factors(x_i, x_j), dx, self.eps)
        if self.symmetric:
            v = 0.5 * (v + self._quadratic(*self._factors(x_j, x_i), dx, self.eps))
        return v

    def _metric(self, pair_input: torch.Tensor) -> torch.Tensor:
        """L L^T + eps I of one ordered pair's network input."""
        d, o = self._factors_of(pair_input)
        L = torch.diag_embed(d)
        L[..., 1, 0] = o[..., 0]
        L[..., 2, 0] = o[..., 1]
        L[..., 2, 1] = o[..., 2]
        return L @ L.transpose(-1, -2) + self.eps * torch.eye(3, dtype=d.dtype)

    def metric(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """H (.., 3, 3) of xyz displacements at x_i, symmetric positive definite (positive
        semi-definite on the base axis for the cylindrical displacement)."""
        z_i, z_j = self.inputs(x_i), self.inputs(x_j)  # each point's features once
        H = self._metric(torch.cat([z_i, z_j], dim=-1))
        if self.symmetric:
            H = 0.5 * (H + self._metric(torch.cat([z_j, z_i], dim=-1)))
        if self.displacement == "xyz":
            return H
        J = displacement_jacobian(x_i, self.displacement)
        return J.transpose(-1, -2) @ H @ J

    def arc_length(self, x_i, x_j):
        return torch.sqrt(self(x_i, x_j))

    def error(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """The xyz error (.., 3) that :meth:`metric` weighs (:func:`displacement_in_xyz`)."""
        return displacement_in_xyz(x_i, x_j, self.displacement)

    @torch.inference_mode()
    def cost_matrix(self, points: torch.Tensor) -> torch.Tensor:
        """sqrt(v) between every ordered pair of ``points`` (P, 3) -> (P, P); no autograd.

        The first layer is split into its x_i and x_j halves and evaluated once per point; the
        pairs then go through layer 2 and both heads as two large matmuls, block by block of at
        most ``PAIR_BLOCK`` pairs, into reused buffers (fresh multi-MB tensors cost more in page
        faults than the arithmetic); the few-column rest (softplus, the quadratic form) runs once
        on all pairs."""
        P, f = points.shape[0], self.normalizer.mean.shape[0]
        z = self.inputs(points)
        w = self.layer1.weight
        a = z @ w[:, :f].T
        b = z @ w[:, f:].T + self.layer1.bias
        w_heads = torch.cat([self.diag_head.weight, self.off_head.weight])
        b_heads = torch.cat([self.diag_head.bias, self.off_head.bias])
        rows = max(1, min(P, PAIR_BLOCK // max(P, 1)))
        h1, h2 = self._pair_buffers(rows * P, w.shape[0])
        # The heads come out transposed, (6, pairs): a 6-row product W x^T runs at twice the
        # speed of x W^T with 6 columns, and the tail below wants rows of pairs anyway.
        heads = torch.empty(6, P * P)
        block = torch.empty(6, rows * P)
        for start in range(0, P, rows):
            stop = min(P, start + rows)
            n = (stop - start) * P
            x1, x2 = h1[:n], h2[:n]
            # relu(x + y) in one pass over the buffer (aten's fused add-relu kernel)
            _add_relu(a[start:stop, None, :], b[None, :, :], out=x1.view(stop - start, P, -1))
            torch.mm(x1, self.layer2.weight.T, out=x2)
            _add_relu(x2, self.layer2.bias, out=x2)
            torch.mm(w_heads, x2.T, out=block[:, :n])
            heads[:, start * P:stop * P] = block[:, :n]
        heads += b_heads[:, None]
        d, o = heads[:3], heads[3:]
        if self.diagonal == "softplus":
            d = torch.nn.functional.softplus(d) + self.eps
        else:
            d = d.relu()
        if self.displacement == "xyz":
            coordinates = points.T
        else:  # (theta, r, z) a point, the angle differences wrapped below
            coordinates = torch.stack([torch.atan2(points[:, 1], points[:, 0]),
                                       torch.hypot(points[:, 0], points[:, 1]), points[:, 2]])
        dx = (coordinates[:, :, None] - coordinates[:, None, :]).reshape(3, P * P)
        if self.displacement == "cylindrical":
            dx[0] = torch.remainder(dx[0] + torch.pi, 2 * torch.pi) - torch.pi
        v = self._quadratic(d.T, o.T, dx.T, self.eps).view(P, P)
        return torch.sqrt(self._symmetrize(v))

    def _pair_buffers(self, pairs: int, hidden: int) -> tuple[torch.Tensor, torch.Tensor]:
        """The two reused (pairs, hidden) buffers of cost_matrix."""
        key = (pairs, hidden)
        cache = self.__dict__.setdefault("_cost_matrix_buffers", {})
        if key not in cache:
            cache.clear()
            cache[key] = (torch.empty(pairs, hidden), torch.empty(pairs, hidden))
        return cache[key]


class MlpValue(_PairNetwork):
    """The method's baseline: 3 layers, leaky ReLU, softplus output = the arc length itself."""

    kind = "mlp"

    def __init__(self, hidden: int = 64, features: str = "xyz", symmetric: bool = False):
        super().__init__(features, symmetric)
        self.net = nn.Sequential(nn.Linear(2 * FEATURES[features], hidden), nn.LeakyReLU(),
                                 nn.Linear(hidden, hidden), nn.LeakyReLU(),
                                 nn.Linear(hidden, 1), nn.Softplus())

    def forward(self, x_i: torch.Tensor, x_j: torch.Tensor) -> torch.Tensor:
        """The squared arc length, to share the DeLaN's training target."""
        return self.arc_length(x_i, x_j) ** 2

    def _arc_length(self, x_i, x_j):
        return self.net(self._pair_input(x_i, x_j))[..., 0]

    def arc_length(self, x_i, x_j):
        c = self._arc_length(x_i, x_j)
        return 0.5 * (c + self._arc_length(x_j, x_i)) if self.symmetric else c

    def cost_matrix(self, points: torch.Tensor) -> torch.Tensor:
        P = points.shape[0]
        return self._symmetrize(self._arc_length(points[:, None, :].expand(P, P, 3),
                                                 points[None, :, :].expand(P, P, 3)))


MODELS = {"delan": DelanValue, "mlp": MlpValue}


def make_model(kind: str, **kwargs) -> nn.Module:
    if kind not in MODELS:
        raise ValueError(f"unknown model {kind!r}; choose one of {', '.join(MODELS)}")
    return MODELS[kind](**kwargs)
