"""The one training loop of the value networks: Adam over shuffled mini-batches, the best
validation epoch kept (early stopping after ``patience`` epochs without a better one)."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
import torch

from drake_base.progress import progress_bar

LR_SCHEDULES = ("constant", "cosine")


def fit(model: torch.nn.Module, batch_loss: Callable[[torch.Tensor], torch.Tensor],
        validation_loss: Callable[[], torch.Tensor], rows: int, *, learning_rate: float,
        batch_size: int, max_epochs: int, patience: int | None, rng: np.random.Generator,
        lr_schedule: str = "constant", desc: str = "train", postfix: str = "val_loss",
        progress: bool = True) -> tuple[list[float], int]:
    """Trains ``model`` in place and leaves it at its best validation epoch, in eval mode.

    Each epoch: the ``rows`` training rows in the order of ``rng.permutation``, in batches of
    ``batch_size`` (``batch_loss(rows)`` the loss of a batch of row indices), one Adam step a
    batch; then ``validation_loss()`` (no gradient). ``lr_schedule="cosine"`` anneals the
    learning rate to zero over ``max_epochs``. Returns (the validation loss of every epoch run,
    the best epoch)."""
    if lr_schedule not in LR_SCHEDULES:
        raise ValueError(f"lr_schedule must be one of {LR_SCHEDULES}, got {lr_schedule!r}")
    optimizer = torch.optim.Adam(model.parameters(), lr=learning_rate)
    scheduler = (torch.optim.lr_scheduler.CosineAnnealingLR(optimizer, max_epochs)
                 if lr_schedule == "cosine" else None)
    best_state, best_loss, best_epoch = None, np.inf, 0
    history: list[float] = []
    bar = progress_bar(range(max_epochs), desc=desc, disable=not progress)
    for epoch in bar:
        model.train()
        order = torch.as_tensor(rng.permutation(rows))
        for k in range(0, rows, batch_size):
            loss = batch_loss(order[k:k + batch_size])
            optimizer.zero_grad(set_to_none=True)
            loss.backward()
            optimizer.step()
        if scheduler is not None:
            scheduler.step()
        model.eval()
        with torch.inference_mode():
            val_loss = float(validation_loss())
        history.append(val_loss)
        if val_loss < best_loss:
            best_loss, best_epoch = val_loss, epoch
            best_state = {k: v.clone() for k, v in model.state_dict().items()}
        bar.set_postfix({postfix: f"{val_loss:.4g}", "best": best_epoch}, refresh=False)
        if patience is not None and epoch - best_epoch >= patience:
            break
    model.load_state_dict(best_state)
    model.eval()
    return history, best_epoch
