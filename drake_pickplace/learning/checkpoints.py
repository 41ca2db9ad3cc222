"""Saving and loading trained value networks, refusing wrong robots and damaged files."""

from __future__ import annotations

import os
from pathlib import Path

import torch

from drake_base.atomic_io import atomic_path
from drake_base.packages import MODELS_DIR
from drake_pickplace.learning.networks import make_model

FORMAT = "drake-planning-value-function/1"


def shipped_checkpoint(robot: str, kind: str, variant: str | None = None) -> Path:
    """The model shipped in ``models/`` for ``robot`` and ``kind`` ("delan" or "mlp").

    ``variant="thesis"``: the same network in the method's configuration (xyz inputs, squared
    error, constant learning rate), kept beside the default for Table 4.4."""
    suffix = f"_{variant}" if variant else ""
    return MODELS_DIR / "value_functions" / f"{robot}_{kind}{suffix}.pt"


def save_checkpoint(path: str | os.PathLike, model: torch.nn.Module, robot: str,
                    model_kwargs: dict, metrics: dict, training: dict) -> None:
    payload = {
        "format": FORMAT,
        "robot": robot,
        "kind": model.kind,
        "model_kwargs": model_kwargs,
        "state_dict": model.state_dict(),
        "metrics": metrics,
        "training": training,
    }
    with atomic_path(path, suffix=".pt") as tmp:
        torch.save(payload, tmp)


def read_payload(path: str | os.PathLike, file_format: str, robot: str | None = None,
                 what: str = "checkpoint") -> dict:
    """A checkpoint's saved dictionary, after checking that it exists, loads, is a
    ``file_format`` file and (when ``robot`` is given) was trained for ``robot``."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"{what} {str(path)!r} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any failure to unpickle means a damaged file
        raise ValueError(f"checkpoint {str(path)!r} is damaged or not a checkpoint: "
                         f"{type(e).__name__}") from None
    if not isinstance(payload, dict) or payload.get("format") != file_format:
        raise ValueError(f"checkpoint {str(path)!r} is not a {file_format} file")
    if robot is not None and payload["robot"] != robot:
        raise ValueError(f"checkpoint {str(path)!r} was trained for robot {payload['robot']!r}, "
                         f"not {robot!r}")
    return payload


def load_state(model: torch.nn.Module, payload: dict, path) -> dict:
    """Loads ``payload``'s weights into ``model`` (eval mode); returns the other entries."""
    try:
        model.load_state_dict(payload["state_dict"])
    except RuntimeError as e:
        raise ValueError(f"checkpoint {str(path)!r} does not match its model: {e}") from None
    model.eval()
    return {k: v for k, v in payload.items() if k != "state_dict"}


def load_checkpoint(path: str | os.PathLike, robot: str | None = None,
                    kind: str | None = None) -> tuple[torch.nn.Module, dict]:
    """The model (in eval mode) and the checkpoint's metadata; clear errors for bad files."""
    payload = read_payload(path, FORMAT, robot)
    if kind is not None and payload["kind"] != kind:
        raise ValueError(f"checkpoint {str(path)!r} holds a {payload['kind']!r} model, "
                         f"not {kind!r}")
    model = make_model(payload["kind"], **payload["model_kwargs"])
    return model, load_state(model, payload, path)
