"""Training the value networks on ground-truth arc lengths (thesis section 4.2.3, Table 4.4).

Adam, learning rate 1e-4, batch 256 as in the method; early stopping on a validation split by
default (``max_epochs=5000, patience=None`` reproduces the method's fixed 5000 epochs). The split
is a fixed function of the dataset, so the test rows are the same for every model and run.
``lr_schedule="cosine"`` anneals the learning rate from ``learning_rate`` to zero over
``max_epochs`` (the thesis: ``"constant"``). ``loss="relative"`` fits the squared *relative*
error ((pred - arc) / arc)^2 instead of the method's squared error (``"mse"``): short pairs, where
the relative error is largest, then weigh as much as long ones; early stopping uses the same loss.
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass

import numpy as np
import torch

from drake_base.cli_options import option
from drake_base.cli_support import positive_float, positive_int
from drake_pickplace.learning.checkpoints import load_checkpoint
from drake_pickplace.learning.fit import LR_SCHEDULES, fit
from drake_pickplace.learning.networks import DISPLACEMENTS, FEATURES, make_model, point_features

TEST_FRACTION = 0.15
VALIDATION_FRACTION = 0.1
LOSSES = ("mse", "relative")


def _networks():
    from drake_pickplace.learning.value_functions import NETWORKS

    return NETWORKS


@dataclass
class TrainConfig:
    """How a value network is trained (the ``train`` command's flags)."""

    model: str = option("delan", help="network kind", choices=_networks, cli_required=True)
    learning_rate: float = option(1e-4, help="Adam learning rate (default: 1e-4, as the method)",
                                  type=positive_float)
    batch_size: int = option(256, help="pairs per Adam step (default: 256, as the method)",
                             type=positive_int)
    max_epochs: int = option(5000, help="at most this many epochs", flag="--epochs",
                             type=positive_int)
    #: None: all ``max_epochs`` (the method's fixed 5000; the flag is ``--no-early-stopping``)
    patience: int | None = option(
        150, help="stop after this many epochs without validation improvement",
        type=positive_int)
    seed: int = option(0, help="seed of the weights and batches")
    diagonal: str = option("softplus", help="DeLaN diagonal activation (relu as in the method)",
                           choices=("softplus", "relu"))
    hidden: int = option(64, help="width of both hidden layers (default: 64, as the method)",
                         type=positive_int)
    features: str = option(
        "xyz", help="per-point inputs: xyz (the method) or polar (xyz plus the distance from and "
                    "cos/sin of the angle around the base) (default: xyz)",
        choices=lambda: list(FEATURES))
    symmetric: bool = option(False, help="build v(a, b) = v(b, a) into the network (default: "
                                         "off, as the method)")
    lr_schedule: str = option(
        "constant", help="constant, or cosine annealing to zero over --epochs (default: "
                         "constant)", choices=LR_SCHEDULES)
    loss: str = option("mse", help="mse: squared error in rad^2 (the method); relative: squared "
                                   "relative error (default: mse)", choices=LOSSES)
    displacement: str = option(
        "xyz", help="DeLaN: the displacement its quadratic form acts on: xyz, x_i - x_j (the "
                    "method), or cylindrical, (angle around the base, distance from it, height) "
                    "differences (default: xyz)", choices=lambda: list(DISPLACEMENTS))
    init: str | None = option(
        None, help="start from this checkpoint's weights (a network of the same kind and "
                   "robot; its architecture replaces --hidden, --features, --symmetric, "
                   "--diagonal and --displacement): e.g. a cell's network fine-tuned from the "
                   "robot's obstacle-free one (default: random weights)", metavar="FILE")

    def model_kwargs(self) -> dict:
        kwargs = {"hidden": self.hidden, "features": self.features, "symmetric": self.symmetric}
        if self.model == "delan":
            kwargs["diagonal"] = self.diagonal
            if self.displacement != "xyz":
                kwargs["displacement"] = self.displacement
        elif self.displacement != "xyz":
            raise ValueError(f"displacement {self.displacement!r} is a DeLaN option; the "
                             f"{self.model!r} model has none")
        return kwargs


def split_indices(count: int) -> dict[str, np.ndarray]:
    """Fixed train / validation / test rows of a dataset of ``count`` solved pairs."""
    order = np.random.default_rng(12345).permutation(count)
    n_test = int(round(TEST_FRACTION * count))
    n_val = int(round(VALIDATION_FRACTION * count))
    return {"test": order[:n_test], "validation": order[n_test:n_test + n_val],
            "train": order[n_test + n_val:]}


def solved_pairs(data: dict[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    ok = data["success"].astype(bool)
    return data["x_start"][ok], data["x_goal"][ok], data["arc_length"][ok]


def errors(model, x_i: np.ndarray, x_j: np.ndarray, arc: np.ndarray) -> dict[str, float]:
    """MSE (rad^2), mean absolute, median and 90th-percentile relative error of the arc length."""
    with torch.inference_mode():
        pred = model.arc_length(torch.as_tensor(x_i, dtype=torch.float32),
                                torch.as_tensor(x_j, dtype=torch.float32)).numpy()
    rel = np.abs(pred - arc) / np.maximum(arc, 1e-9)
    return {"mse": float(np.mean((pred - arc) ** 2)), "mae": float(np.mean(np.abs(pred - arc))),
            "median_relative": float(np.median(rel)), "p90_relative": float(np.percentile(rel, 90))}


def _loss(pred: torch.Tensor, target: torch.Tensor, kind: str) -> torch.Tensor:
    error = pred - target
    return torch.mean((error / target) ** 2 if kind == "relative" else error ** 2)


def train(data: dict[str, np.ndarray], config: TrainConfig, progress: bool = True):
    """Trains a model; returns (model, model_kwargs, metrics, history)."""
    torch.manual_seed(config.seed)
    rng = np.random.default_rng(config.seed)
    x_i, x_j, arc = solved_pairs(data)
    split = split_indices(len(arc))
    if config.lr_schedule not in LR_SCHEDULES:  # before any work
        raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {config.lr_schedule!r}")
    if config.loss not in LOSSES:
        raise ValueError(f"loss must be one of {LOSSES}, got {config.loss!r}")
    if config.init is None:
        kwargs = config.model_kwargs()
        model = make_model(config.model, **kwargs)
    else:
        model, meta = load_checkpoint(config.init, kind=config.model)
        kwargs = meta["model_kwargs"]
    train_rows = split["train"]
    points = point_features(torch.as_tensor(np.concatenate([x_i[train_rows], x_j[train_rows]]),
                                            dtype=torch.float64), kwargs.get("features", "xyz"))
    model.normalizer.mean.copy_(points.mean(0))
    model.normalizer.std.copy_(points.std(0, correction=0))
    # The ground truth is symmetric (the reversed straight line): train on both directions.
    a = torch.as_tensor(np.concatenate([x_i[train_rows], x_j[train_rows]]), dtype=torch.float32)
    b = torch.as_tensor(np.concatenate([x_j[train_rows], x_i[train_rows]]), dtype=torch.float32)
    y = torch.as_tensor(np.concatenate([arc[train_rows], arc[train_rows]]), dtype=torch.float32)
    val = split["validation"]
    va, vb = (torch.as_tensor(x[val], dtype=torch.float32) for x in (x_i, x_j))
    vy = torch.as_tensor(arc[val], dtype=torch.float32)
    start = time.perf_counter()
    history, best_epoch = fit(
        model, lambda rows: _loss(model.arc_length(a[rows], b[rows]), y[rows], config.loss),
        lambda: _loss(model.arc_length(va, vb), vy, config.loss), len(y),
        learning_rate=config.learning_rate, batch_size=config.batch_size,
        max_epochs=config.max_epochs, patience=config.patience, rng=rng,
        lr_schedule=config.lr_schedule, desc=f"train {config.model}", progress=progress)
    metrics = {name: errors(model, x_i[rows], x_j[rows], arc[rows]) for name, rows in split.items()}
    metrics["epochs"] = len(history)
    metrics["best_epoch"] = best_epoch
    metrics["train_seconds"] = time.perf_counter() - start
    metrics["config"] = asdict(config)
    return model, kwargs, metrics, history


def train_to_checkpoint(robot: str, data_paths, config: TrainConfig, out, command_line: str,
                        threads: int | None = None, cell: str | None = None) -> dict:
    """The ``train`` command: trains on the datasets ``data_paths`` (concatenated; all of
    ``robot``, and of one work cell or none) and writes the checkpoint ``out``; the metrics.
    A network trained on a cell's dataset (``dataset --cell``) is that cell's network;
    ``cell`` (a name) requires it. A wrong option, robot or file fails before the data is read
    or the training starts."""
    from drake_base.atomic_io import check_writable
    from drake_base.robots import get_robot
    from drake_pickplace.ground_truth.dataset import load_datasets
    from drake_pickplace.learning.checkpoints import save_checkpoint

    get_robot(robot)
    check_writable(out)
    config.model_kwargs()  # a wrong option fails here, before the data is read
    if config.init is not None:
        try:
            load_checkpoint(config.init, robot=robot, kind=config.model)
        except (FileNotFoundError, ValueError) as e:
            raise type(e)(f"--init: {e}") from None
    if threads is not None:
        torch.set_num_threads(threads)
    data, metas = load_datasets(data_paths)
    if metas[0].get("robot") != robot:
        raise ValueError(f"dataset {data_paths[0]!r} is for robot {metas[0].get('robot')!r}, "
                         f"not {robot!r}")
    trained_on = metas[0].get("cell")
    if cell is not None and trained_on != cell:
        raise ValueError(f"--cell {cell}: dataset {str(data_paths[0])!r} is "
                         + (f"of the cell {trained_on!r}" if trained_on else
                            "obstacle-free (made without --cell)"))
    model, kwargs, metrics, _ = train(data, config)
    training = {"data": [str(path) for path in data_paths], "dataset_meta": metas,
                "command": command_line}
    save_checkpoint(out, model, robot, kwargs, metrics, training, cell=trained_on)
    return metrics
