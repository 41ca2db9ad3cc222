"""The controllers RTVS is compared with (thesis Tables 3.2-3.3), sharing its flow, depth and
interaction matrix where they use them.

* ``deepmpcvs`` (Katara et al.): an LSTM predicts the velocities of a horizon of 5 steps; flow is
  additive, so the predicted flow of the horizon is L(Z) sum_k v_k; the network is trained online
  with 100 Adam iterations per MPC step and the first velocity is applied;
* ``mpcnn``: the same MPC with a plain fully connected network instead of the LSTM;
* ``photovs``: classic photometric visual servoing (Collewet and Marchand; ViSP's example): the
  grey levels are the features, the interaction matrix -grad(I*)^T L_p is taken at the desired
  pose with a constant desired depth, and the Levenberg-Marquardt law
  v = -lambda (H + mu diag(H))^-1 L^T (I - I*), H = L^T L.
"""

from __future__ import annotations

import time

import cv2
import numpy as np
import torch
from torch import nn

from drake_rtvs.control.dcem import FlowQuadratic
from drake_rtvs.control.laws import (
    FlowLaw,
    LawOptions,
    clamp_velocity,
    levenberg_marquardt_matrix,
)
from drake_rtvs.perception.interaction import interaction_matrix


class _LstmPolicy(nn.Module):
    def __init__(self, horizon: int, hidden: int = 64):
        super().__init__()
        self.horizon = horizon
        self.lstm = nn.LSTM(6, hidden, batch_first=True)
        self.head = nn.Linear(hidden, 6)
        self.register_buffer("inputs", torch.zeros(1, horizon, 6))

    def forward(self) -> torch.Tensor:
        out, _ = self.lstm(self.inputs)
        return torch.tanh(self.head(out[0]))  # (horizon, 6) in [-1, 1]


class _MlpPolicy(nn.Module):
    def __init__(self, horizon: int, hidden: int = 64):
        super().__init__()
        self.horizon = horizon
        self.net = nn.Sequential(nn.Linear(6, hidden), nn.ReLU(), nn.Linear(hidden, hidden),
                                 nn.ReLU(), nn.Linear(hidden, 6 * horizon))
        self.register_buffer("inputs", torch.ones(1, 6))

    def forward(self) -> torch.Tensor:
        return torch.tanh(self.net(self.inputs)).reshape(self.horizon, 6)


class HorizonMpcLaw(FlowLaw):
    """DeepMPCVS-style MPC: a network trained online over a horizon of velocities."""

    name = "deepmpcvs"
    policy_class = _LstmPolicy

    def __init__(self, *args, horizon: int = 5, iterations: int = 100,
                 learning_rate: float = 1e-3, **kwargs):
        super().__init__(*args, **kwargs)
        torch.manual_seed(self.options.seed)
        self.policy = self.policy_class(horizon)
        self.iterations = iterations
        self.optimizer = torch.optim.Adam(self.policy.parameters(), lr=learning_rate)

    def fine_step(self, L, target):
        loss_of = FlowQuadratic(L, target)
        for _ in range(self.iterations):
            velocities = self.policy()
            loss = loss_of(velocities.sum(0, keepdim=True), 1.0)[0]
            self.optimizer.zero_grad(set_to_none=True)
            loss.backward()
            self.optimizer.step()
        with torch.no_grad():
            velocities = self.policy()
            loss = float(loss_of(velocities.sum(0, keepdim=True), 1.0)[0])
        return velocities[0].numpy().astype(float), loss


class MpcNnLaw(HorizonMpcLaw):
    name = "mpcnn"
    policy_class = _MlpPolicy


class PhotometricLaw:
    """Photometric visual servoing: grey levels as features, LM law, interaction at the goal."""

    name = "photovs"

    def __init__(self, intrinsics, goal_image, step_scale, options: LawOptions | None = None,
                 goal_depth: float = 2.0, gain: float = 0.5, mu: float = 0.01, stride: int = 4):
        self.options = options or LawOptions()
        grey = cv2.GaussianBlur(cv2.cvtColor(goal_image, cv2.COLOR_RGB2GRAY).astype(np.float64),
                                (5, 5), 1.0)
        self.rows, self.cols = np.mgrid[8:intrinsics.height - 8:stride,
                                        8:intrinsics.width - 8:stride]
        self.rows, self.cols = self.rows.ravel(), self.cols.ravel()
        gx = cv2.Sobel(grey, cv2.CV_64F, 1, 0, ksize=3) / 8.0
        gy = cv2.Sobel(grey, cv2.CV_64F, 0, 1, ksize=3) / 8.0
        Lp = interaction_matrix(intrinsics, self.rows, self.cols,
                                np.full(len(self.rows), 1.0 / goal_depth)) * step_scale
        Lp = Lp.reshape(-1, 2, 6)
        g = np.stack([gx[self.rows, self.cols], gy[self.rows, self.cols]], axis=1)
        self.L = -np.einsum("pi,pij->pj", g, Lp)  # (P, 6): d(grey)/d(v) per step
        self.goal_grey = grey[self.rows, self.cols]
        self.law_matrix = levenberg_marquardt_matrix(self.L, mu)
        self.gain = gain

    def __call__(self, image, depth=None):
        start = time.perf_counter()
        grey = cv2.GaussianBlur(cv2.cvtColor(image, cv2.COLOR_RGB2GRAY).astype(np.float64),
                                (5, 5), 1.0)[self.rows, self.cols]
        error = grey - self.goal_grey
        v = clamp_velocity(-self.gain * self.law_matrix @ error)
        return v, {"t_flow": 0.0, "t_control": time.perf_counter() - start,
                   "loss": float(np.mean(error**2))}
