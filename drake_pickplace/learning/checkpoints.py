"""Saving and loading trained value networks, refusing wrong robots and damaged files, and
finding a robot's networks.

A robot's network of a kind (``delan``, ``mlp``, ``cost_to_go``) is looked up, first found
first (:func:`find_network`): the files named by ``--checkpoint`` / ``--cost-to-go``
(``$DRAKE_PLANNING_CHECKPOINTS``, which carries them to worker processes), then
``ROBOT_KIND.pt`` in each user models folder (``--models-dir``, ``$DRAKE_PLANNING_MODELS_DIR``;
where ``fit-robot`` writes), then the networks shipped in ``models/value_functions/``.

A work cell's own network (trained on the cell's collision-free dataset, ``dataset --cell``)
records the cell's name; it is looked up the same way as ``CELL_KIND.pt``, the shipped ones in
``models/value_functions/cells/`` (:func:`find_cell_network`), and is never taken for its robot's
obstacle-free network.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from functools import cache
from pathlib import Path

import torch

from drake_base.atomic_io import atomic_path
from drake_base.cli_options import option
from drake_base.packages import MODELS_DIR, USER_MODELS_ENV, user_models_dirs
from drake_pickplace.learning.networks import make_model

FORMAT = "drake-planning-value-function/1"
#: The format of the cost-to-go checkpoints (:mod:`~drake_pickplace.learning.cost_to_go`).
COST_TO_GO_FORMAT = "drake-planning-cost-to-go/1"
#: Every kind of network a robot may have.
NETWORK_KINDS = ("delan", "mlp", "cost_to_go")
#: The environment variable holding the network files given on the command line.
CHECKPOINTS_ENV = "DRAKE_PLANNING_CHECKPOINTS"


def shipped_checkpoint(robot: str, kind: str, variant: str | None = None) -> Path:
    """The model shipped in ``models/`` for ``robot`` and ``kind`` ("delan" or "mlp").

    ``variant="thesis"``: the same network in the method's configuration (xyz inputs, squared
    error, constant learning rate), kept beside the default for Table 4.4."""
    suffix = f"_{variant}" if variant else ""
    return MODELS_DIR / "value_functions" / f"{robot}_{kind}{suffix}.pt"


def network_file_name(robot: str, kind: str) -> str:
    """The file name of ``robot``'s ``kind`` network in a models folder."""
    return f"{robot}_{kind}.pt"


@cache
def _network_identity(path: Path, mtime: float) -> tuple[str, str, str | None]:
    """(robot, kind, cell) of the checkpoint ``path``; a clear error for a file that is none."""
    if not path.is_file():
        raise FileNotFoundError(f"network checkpoint {str(path)!r} does not exist")
    try:
        payload = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - any failure to unpickle means a damaged file
        raise ValueError(f"checkpoint {str(path)!r} is damaged or not a checkpoint: "
                         f"{type(e).__name__}") from None
    if not isinstance(payload, dict) or payload.get("format") not in (FORMAT, COST_TO_GO_FORMAT):
        raise ValueError(f"checkpoint {str(path)!r} is not a value-function or cost-to-go "
                         "checkpoint")
    kind = "cost_to_go" if payload["format"] == COST_TO_GO_FORMAT else payload["kind"]
    return payload["robot"], kind, payload.get("cell")


def _identity(path: str | os.PathLike) -> tuple[str, str, str | None]:
    path = Path(path).expanduser().resolve()
    return _network_identity(path, path.stat().st_mtime if path.is_file() else -1.0)


def network_identity(path: str | os.PathLike) -> tuple[str, str]:
    """(robot, kind) of the checkpoint at ``path`` (``kind``: one of :data:`NETWORK_KINDS`)."""
    return _identity(path)[:2]


def network_cell(path: str | os.PathLike) -> str | None:
    """The work cell whose dataset the checkpoint at ``path`` was trained on, or None (an
    obstacle-free network)."""
    return _identity(path)[2]


def given_networks() -> list[Path]:
    """The network files given on the command line (``$DRAKE_PLANNING_CHECKPOINTS``)."""
    value = os.environ.get(CHECKPOINTS_ENV, "")
    return [Path(part) for part in value.split(os.pathsep) if part]


def use_network(path: str | os.PathLike, robot: str | None = None, kind: str | None = None,
                flag: str = "--checkpoint") -> tuple[str, str]:
    """Makes the checkpoint ``path`` the network of its robot and kind in this process (and
    its workers); checks it is one of ``robot`` (and of ``kind``) first. Returns
    (robot, kind)."""
    path = Path(path).expanduser().resolve()
    try:
        owner, found = network_identity(path)
    except (FileNotFoundError, ValueError) as e:
        raise type(e)(f"{flag}: {e}") from None
    if robot is not None and owner != robot:
        raise ValueError(f"{flag} {str(path)!r} was trained for robot {owner!r}, not {robot!r}")
    if kind is not None and found != kind:
        raise ValueError(f"{flag} {str(path)!r} holds a {found!r} network, not {kind!r}")
    rest = [p for p in given_networks() if _identity(p) != _identity(path)]
    os.environ[CHECKPOINTS_ENV] = os.pathsep.join(str(p) for p in [path, *rest])
    return owner, found


def _candidates(identity, name: str, shipped: Path) -> list[Path]:
    """The given files of ``identity`` ((robot, kind, cell); robot None: any), then ``name`` in
    each user models folder, then in the shipped folder ``shipped``."""
    given = [p for p in given_networks()
             if _identity(p)[1:] == identity[1:] and identity[0] in (None, _identity(p)[0])]
    return [*given, *(folder / name for folder in user_models_dirs()), shipped / name]


def network_candidates(robot: str, kind: str) -> list[Path]:
    """Where ``robot``'s ``kind`` network is looked for, in order (see the module docstring)."""
    return _candidates((robot, kind, None), network_file_name(robot, kind),
                       MODELS_DIR / "value_functions")


def cell_network_candidates(cell: str, kind: str) -> list[Path]:
    """Where the work cell ``cell``'s own ``kind`` network is looked for, in order: the given
    files trained on that cell, ``CELL_KIND.pt`` in each user models folder, then the shipped
    ``models/value_functions/cells/CELL_KIND.pt``."""
    return _candidates((None, kind, cell), f"{cell}_{kind}.pt",
                       MODELS_DIR / "value_functions" / "cells")


def _first_file(paths: list[Path]) -> Path | None:
    return next((p for p in paths if p.is_file()), None)


def find_cell_network(cell: str, kind: str) -> Path | None:
    """The first file of :func:`cell_network_candidates` that exists, or None."""
    return _first_file(cell_network_candidates(cell, kind))


def require_cell_network(cell: str, kind: str) -> Path:
    """:func:`find_cell_network`, or an error saying where it looked and how to make one."""
    path = find_cell_network(cell, kind)
    if path is not None:
        return path
    looked = ", ".join(str(p) for p in cell_network_candidates(cell, kind))
    raise FileNotFoundError(
        f"no {kind} network for the cell {cell!r} (looked for {looked}). Make its dataset with "
        f"`drake-pickplace dataset --cell {cell} ...`, train one with `drake-pickplace train "
        f"--cell {cell} --data FILE --model {kind} --out DIR/{cell}_{kind}.pt` and point the "
        f"commands at DIR with --models-dir DIR, or give the file with --checkpoint FILE")


def find_network(robot: str, kind: str) -> Path | None:
    """The first file of :func:`network_candidates` that exists, or None."""
    return _first_file(network_candidates(robot, kind))


def require_network(robot: str, kind: str) -> Path:
    """:func:`find_network`, or an error saying where it looked and how to provide one."""
    path = find_network(robot, kind)
    if path is not None:
        return path
    flag = "--cost-to-go" if kind == "cost_to_go" else "--checkpoint"
    looked = ", ".join(str(p) for p in network_candidates(robot, kind))
    raise FileNotFoundError(
        f"no {kind} network for robot {robot!r} (looked for {looked}). Train one with "
        f"`drake-pickplace fit-robot --robot {robot} --models-dir DIR` and point the commands "
        f"at DIR with --models-dir DIR or {USER_MODELS_ENV}=DIR, or give the file with "
        f"{flag} FILE")


def has_networks(robot: str, kinds=NETWORK_KINDS) -> bool:
    """Whether every network of ``kinds`` is found for ``robot``."""
    return all(find_network(robot, kind) is not None for kind in kinds)


def robots_with_networks(kinds=NETWORK_KINDS) -> list[str]:
    """The known robots with every network of ``kinds`` (the benchmarks' default robots)."""
    from drake_base.robots import known_robots

    return [robot for robot in known_robots() if has_networks(robot, kinds)]


@dataclass
class NetworkFiles:
    """Network files given on a command line (``--checkpoint``, ``--cost-to-go``): each used
    wherever the command needs a network of its robot and kind."""

    checkpoint: list[str] | None = option(
        None, help="value network checkpoint(s) (.pt of `train`: a DeLaN, an MLP), each used "
                   "wherever the command needs its robot's network of that kind (default: "
                   "ROBOT_KIND.pt in --models-dir, then the shipped one)", metavar="FILE")
    cost_to_go: str | None = option(
        None, help="cost-to-go network checkpoint (.pt of `train-cost-to-go`) for value-ik and "
                   "the value sequencer (default: ROBOT_cost_to_go.pt in --models-dir, then the "
                   "shipped one)", metavar="FILE")

    def apply(self, robot: str | None = None) -> None:
        """Registers the files (checked: of ``robot``, of the right kind) for this process
        and its workers."""
        for path in self.checkpoint or []:
            if use_network(path, robot)[1] == "cost_to_go":
                raise ValueError(f"--checkpoint {path!r} is a cost-to-go network: give it "
                                 "with --cost-to-go")
        if self.cost_to_go:
            use_network(self.cost_to_go, robot, "cost_to_go", flag="--cost-to-go")


def save_checkpoint(path: str | os.PathLike, model: torch.nn.Module, robot: str,
                    model_kwargs: dict, metrics: dict, training: dict,
                    cell: str | None = None) -> None:
    """Writes a value network; ``cell``: the work cell whose dataset trained it (None:
    obstacle-free)."""
    payload = {
        "format": FORMAT,
        "robot": robot,
        "cell": cell,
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
