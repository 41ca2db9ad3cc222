"""A network for the configuration-aware cost-to-go V(q, x) and its minimiser q*(q, x).

Inputs: the normalised configuration, sin q and cos q (the joints are revolute), the normalised
target, and kinematic features of the pair (:func:`kinematic_features`: the flange position, its
offset to the target and the damped least-squares joint step toward it); SiLU hidden layers;
two heads: V (softplus, radians) and q* - q (scaled by its training standard deviation).
Trained with Adam on MSE(V) + DELTA_WEIGHT * MSE(q* - q) (per joint), early stopping on a fixed
validation split. :class:`CostToGo` evaluates it in numpy (float64) for the executor's 1 ms step
budget; torch only trains it.
"""

from __future__ import annotations

import os
import time
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np
import torch
from torch import nn

from drake_base.atomic_io import atomic_path
from drake_base.cli_options import option
from drake_base.cli_support import positive_float, positive_int
from drake_base.packages import MODELS_DIR
from drake_pickplace.learning.checkpoints import COST_TO_GO_FORMAT as FORMAT
from drake_pickplace.learning.checkpoints import load_state, read_payload
from drake_pickplace.learning.fit import fit

#: Weight of the q* - q regression beside that of V.
DELTA_WEIGHT = 0.5
VALIDATION_FRACTION = 0.1
#: Damping (m) of the least-squares joint step among the inputs.
DAMPING = 0.05


def kinematic_features(robot, q: np.ndarray, x: np.ndarray) -> np.ndarray:
    """(.., 7 + n): the flange position p = FK(q), e = x - p, ||e|| and the damped
    least-squares joint step J^T (J J^T + DAMPING^2 I)^-1 e, batched over rows."""
    q = np.asarray(q, float)
    single = q.ndim == 1
    q2 = np.atleast_2d(q)
    p, J = robot.fk_jacobian(q2)
    p, J = p.reshape(-1, 3), J.reshape(-1, 3, q2.shape[1])
    e = np.broadcast_to(np.asarray(x, float), p.shape) - p
    Jt = J.transpose(0, 2, 1)
    step = (Jt @ np.linalg.solve(J @ Jt + DAMPING**2 * np.eye(3), e[..., None]))[..., 0]
    out = np.concatenate([p, e, np.linalg.norm(e, axis=1, keepdims=True), step], axis=1)
    return out[0] if single else out


def kinematic_size(num_positions: int) -> int:
    return 7 + num_positions


class CostToGoNet(nn.Module):
    def __init__(self, num_positions: int, hidden: int = 128, layers: int = 3):
        super().__init__()
        self.num_positions = num_positions
        k = kinematic_size(num_positions)
        for name, dim in (("q_mean", num_positions), ("q_std", num_positions), ("x_mean", 3),
                          ("x_std", 3), ("k_mean", k), ("k_std", k),
                          ("delta_std", num_positions)):
            self.register_buffer(name, torch.zeros(dim) if "mean" in name else torch.ones(dim))
        sizes = [3 * num_positions + 3 + k] + [hidden] * layers
        blocks: list[nn.Module] = []
        for a, b in zip(sizes[:-1], sizes[1:]):
            blocks += [nn.Linear(a, b), nn.SiLU()]
        self.body = nn.Sequential(*blocks)
        self.head = nn.Linear(hidden, 1 + num_positions)

    def features(self, q: torch.Tensor, x: torch.Tensor, k: torch.Tensor) -> torch.Tensor:
        return torch.cat([(q - self.q_mean) / self.q_std, torch.sin(q), torch.cos(q),
                          (x - self.x_mean) / self.x_std, (k - self.k_mean) / self.k_std], dim=-1)

    def forward(self, q: torch.Tensor, x: torch.Tensor, k: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor]:
        """(V (..,), q* - q (.., n)) from q, x and their :func:`kinematic_features` k."""
        out = self.head(self.body(self.features(q, x, k)))
        return nn.functional.softplus(out[..., 0]), out[..., 1:] * self.delta_std


def _silu(z: np.ndarray) -> np.ndarray:
    return z / (1.0 + np.exp(-z))


def _softplus(z: np.ndarray) -> np.ndarray:
    return np.logaddexp(0.0, z)


class CostToGo:
    """A trained :class:`CostToGoNet`, evaluated in numpy: ``predict(q, x) -> (V, q*)``."""

    def __init__(self, model: CostToGoNet, meta: dict):
        from drake_base.robots import get_robot

        self.model = model.eval()
        self.meta = meta
        self._robot = get_robot(meta["robot"])
        state = {k: v.detach().double().numpy() for k, v in model.state_dict().items()}
        self._stats = tuple(state[k] for k in ("q_mean", "q_std", "x_mean", "x_std", "k_mean",
                                               "k_std", "delta_std"))
        linear = [m for m in model.body if isinstance(m, nn.Linear)] + [model.head]
        self._layers = [(m.weight.detach().double().numpy().T.copy(),
                         m.bias.detach().double().numpy().copy()) for m in linear]

    @property
    def robot(self) -> str:
        return self.meta["robot"]

    def predict(self, q: np.ndarray, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """V(q, x) (rad) and the predicted nearest solution q*(q, x); batched over rows."""
        q = np.asarray(q, float)
        x = np.asarray(x, float)
        q_mean, q_std, x_mean, x_std, k_mean, k_std, delta_std = self._stats
        x = np.broadcast_to(x, q.shape[:-1] + (3,))
        k = kinematic_features(self._robot, q, x)
        h = np.concatenate([(q - q_mean) / q_std, np.sin(q), np.cos(q), (x - x_mean) / x_std,
                            (k - k_mean) / k_std], axis=-1)
        for weight, bias in self._layers[:-1]:
            h = _silu(h @ weight + bias)
        weight, bias = self._layers[-1]
        out = h @ weight + bias
        return _softplus(out[..., 0]), q + out[..., 1:] * delta_std


@dataclass
class CostToGoTrainConfig:
    """How the cost-to-go network is trained (the ``train-cost-to-go`` command's flags)."""

    hidden: int = option(128, help="width of the hidden layers", type=positive_int)
    layers: int = option(3, help="number of hidden layers", type=positive_int)
    learning_rate: float = option(1e-3, help="Adam learning rate, cosine-annealed to zero over "
                                             "--epochs", type=positive_float)
    batch_size: int = option(512, help="samples per Adam step", type=positive_int)
    max_epochs: int = option(300, help="at most this many epochs", flag="--epochs",
                             type=positive_int)
    patience: int | None = option(
        100, help="stop after this many epochs without validation improvement",
        type=positive_int)
    seed: int = option(0, help="seed of the weights and batches")
    threads: int = option(1, help="torch threads (one is fastest for this small network on a "
                                  "busy machine)", type=positive_int)

    def model_kwargs(self) -> dict:
        return {"hidden": self.hidden, "layers": self.layers}


def errors(cost: CostToGo, data: dict[str, np.ndarray]) -> dict[str, float]:
    """Median / p90 relative error of V, mean absolute error of V (rad) and the median joint
    distance of the predicted q* from the true one (rad), on the solved rows of ``data``."""
    ok = data["success"].astype(bool)
    value, q_star = cost.predict(data["q"][ok], data["x"][ok])
    truth = data["value"][ok]
    rel = np.abs(value - truth) / np.maximum(truth, 1e-9)
    return {"samples": int(ok.sum()), "median_relative": float(np.median(rel)),
            "p90_relative": float(np.percentile(rel, 90)),
            "mae": float(np.mean(np.abs(value - truth))),
            "q_star_median_error": float(np.median(np.linalg.norm(q_star - data["q_star"][ok],
                                                                  axis=1)))}


def _tensors(data: dict[str, np.ndarray], rows: np.ndarray):
    return tuple(torch.as_tensor(data[k][rows], dtype=torch.float32) for k in ("q", "x", "k"))


def train_cost_to_go(data: dict[str, np.ndarray], robot: str, config: CostToGoTrainConfig,
                     heldout: dict[str, np.ndarray] | None = None, progress: bool = True
                     ) -> tuple[CostToGo, dict]:
    """Trains on the solved rows of ``data``; metrics on train, validation and ``heldout``."""
    torch.set_num_threads(config.threads)
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    ok = np.flatnonzero(data["success"].astype(bool))
    if len(ok) < 10:
        raise ValueError(f"only {len(ok)} solved samples: too few to train on")
    order = np.random.default_rng(12345).permutation(ok)
    n_val = max(1, int(round(VALIDATION_FRACTION * len(order))))
    split = {"validation": order[:n_val], "train": order[n_val:]}
    n = data["q"].shape[1]
    model = CostToGoNet(n, **config.model_kwargs())
    tr = split["train"]
    from drake_base.robots import get_robot

    data = dict(data, k=kinematic_features(get_robot(robot), data["q"], data["x"]))
    delta = data["q_star"] - data["q"]
    for name, values in (("q", data["q"][tr]), ("x", data["x"][tr]), ("k", data["k"][tr])):
        getattr(model, f"{name}_mean").copy_(torch.as_tensor(values.mean(0)))
        getattr(model, f"{name}_std").copy_(torch.as_tensor(values.std(0) + 1e-6))
    model.delta_std.copy_(torch.as_tensor(delta[tr].std(0) + 1e-6))
    q, x, kin = _tensors(data, tr)
    v = torch.as_tensor(data["value"][tr], dtype=torch.float32)
    d = torch.as_tensor(delta[tr], dtype=torch.float32)
    vq, vx, vk = _tensors(data, split["validation"])
    vv = torch.as_tensor(data["value"][split["validation"]], dtype=torch.float32)
    d_scale = model.delta_std.clone()

    def loss_of(q_, x_, k_, v_, d_=None) -> torch.Tensor:
        value, step = model(q_, x_, k_)
        loss = torch.mean((value - v_) ** 2)
        if d_ is not None:
            loss = loss + DELTA_WEIGHT * torch.mean(((step - d_) / d_scale) ** 2)
        return loss

    start = time.perf_counter()
    history, best_epoch = fit(
        model, lambda rows: loss_of(q[rows], x[rows], kin[rows], v[rows], d[rows]),
        lambda: loss_of(vq, vx, vk, vv), len(v), learning_rate=config.learning_rate,
        batch_size=config.batch_size, max_epochs=config.max_epochs, patience=config.patience,
        rng=rng, lr_schedule="cosine", desc="train cost-to-go", postfix="val_mse",
        progress=progress)
    epochs = len(history)
    cost = CostToGo(model, {"robot": robot, "num_positions": n,
                            "model_kwargs": config.model_kwargs()})
    metrics = {name: errors(cost, {k: a[rows] for k, a in data.items() if k in _COLUMNS})
               for name, rows in split.items()}
    if heldout is not None:
        metrics["heldout"] = errors(cost, heldout)
    metrics.update(epochs=epochs, best_epoch=best_epoch,
                   train_seconds=time.perf_counter() - start, config=asdict(config))
    cost.meta["metrics"] = metrics
    return cost, metrics


_COLUMNS = ("q", "x", "value", "q_star", "success")


def shipped_cost_to_go(robot: str) -> Path:
    return MODELS_DIR / "value_functions" / f"{robot}_cost_to_go.pt"


def _found_cost_to_go(robot: str) -> Path:
    from drake_pickplace.learning.checkpoints import require_network

    return require_network(robot, "cost_to_go")


def save_cost_to_go(path: str | os.PathLike, cost: CostToGo, training: dict) -> None:
    payload = {"format": FORMAT, "robot": cost.robot, "num_positions": cost.model.num_positions,
               "model_kwargs": cost.meta["model_kwargs"], "state_dict": cost.model.state_dict(),
               "metrics": cost.meta.get("metrics", {}), "training": training}
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(payload, tmp)


def load_cost_to_go(path: str | os.PathLike, robot: str | None = None) -> CostToGo:
    payload = read_payload(path, FORMAT, robot, what="cost-to-go checkpoint")
    model = CostToGoNet(payload["num_positions"], **payload["model_kwargs"])
    return CostToGo(model, load_state(model, payload, path))


def get_cost_to_go(robot: str, checkpoint: str | os.PathLike | None = None) -> CostToGo:
    """The cost-to-go network of ``robot``, cached: ``checkpoint``, or the one
    :func:`~drake_pickplace.learning.checkpoints.find_network` finds (given files, the user's
    models folders, then the shipped one)."""
    path = _found_cost_to_go(robot) if checkpoint is None else Path(checkpoint)
    from drake_pickplace.cache import CACHE

    return CACHE.get("costs", ("cost_to_go", robot, str(path)),
                     lambda: load_cost_to_go(path, robot=robot))


def train_to_checkpoint(robot: str, data_path, heldout_path, config: CostToGoTrainConfig, out,
                        command_line: str) -> dict:
    """The ``train-cost-to-go`` command: trains on the dataset ``data_path`` (errors also on
    ``heldout_path`` when given; both of ``robot``) and writes the checkpoint ``out``; the
    metrics."""
    from drake_base.atomic_io import check_writable
    from drake_base.robots import get_robot
    from drake_pickplace.ground_truth.cost_to_go_dataset import load_cost_to_go_dataset

    get_robot(robot)
    check_writable(out)
    data, meta = load_cost_to_go_dataset(data_path)
    heldout, heldout_meta = ((None, None) if heldout_path is None
                             else load_cost_to_go_dataset(heldout_path))
    for path, m in ((data_path, meta), (heldout_path, heldout_meta)):
        if m is not None and m.get("robot") != robot:
            raise ValueError(f"dataset {path!r} is for robot {m.get('robot')!r}, "
                             f"not {robot!r}")
    cost, metrics = train_cost_to_go(data, robot, config, heldout)
    training = {"data": data_path, "heldout": heldout_path, "dataset_meta": meta,
                "command": command_line}
    save_cost_to_go(out, cost, training)
    return metrics
