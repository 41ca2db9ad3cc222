"""Command-line options defined once, in a dataclass: flags generated from its fields and the
dataclass read back from the parsed arguments, optionally from a YAML file with the flags as
overrides (the pattern of Drake's ``examples/hardware_sim/hardware_sim.py``).

A field becomes a flag when its metadata has a ``help`` (:func:`option` writes it)::

    @dataclass
    class Config:
        robot: str = option(help="a robot from models/robots.yaml", choices=known_robots)
        pairs: int = option(help="number of start-goal pairs", type=positive_int)
        tolerance: float = option(1e-3, help="distance that counts as reached", unit="m")

    add_options(parser, Config)               # --robot (required), --pairs, --tolerance
    config = from_args(Config, parser.parse_args(argv))

The flag is ``--field-name`` unless ``flag`` says otherwise; a field without a default is a
required flag (``cli_required`` makes one with a default required on the command line too);
``bool`` fields are switches (``--x`` when the default is false, ``--x/--no-x`` otherwise);
``list``/``tuple`` fields take one or more values; ``choices`` may be a callable, resolved when
the parser is built. The help line ends with the unit and the default. Flags not given on the
command line are absent from the parsed arguments, so :func:`from_args` tells a given flag from a
default: the values come from the flags given, then ``--config FILE.yaml`` (see
:func:`add_config_option`), then the dataclass's defaults.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import types
import typing
from collections.abc import Callable
from pathlib import Path
from typing import Any

#: The ``dest`` of ``--config``.
CONFIG_DEST = "config_file"


def option(default: Any = dataclasses.MISSING, *, help: str, unit: str | None = None,
           choices: Any = None, flag: str | None = None, type: Callable | None = None,
           metavar: str | None = None, cli_required: bool = False,
           default_factory: Any = dataclasses.MISSING) -> Any:
    """A dataclass field with its command-line flag described in its metadata."""
    metadata = {"help": help, "unit": unit, "choices": choices, "flag": flag, "type": type,
                "metavar": metavar, "cli_required": cli_required}
    if default_factory is not dataclasses.MISSING:
        return dataclasses.field(default_factory=default_factory, metadata=metadata)
    return dataclasses.field(default=default, metadata=metadata)


def _field_default(f: dataclasses.Field) -> Any:
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return dataclasses.MISSING


def _base_type(hint) -> tuple[Any, Any]:
    """(the type with ``None`` removed, the container origin or None)."""
    args = typing.get_args(hint)
    if typing.get_origin(hint) in (typing.Union, types.UnionType):
        hint = next(a for a in args if a is not type(None))
        args = typing.get_args(hint)
    origin = typing.get_origin(hint)
    if origin in (list, tuple):
        return (args[0] if args else str), origin
    return hint, None


def cli_fields(cls) -> list[tuple[dataclasses.Field, Any]]:
    """The fields of ``cls`` that are flags, with their resolved type hints."""
    hints = typing.get_type_hints(cls)
    return [(f, hints[f.name]) for f in dataclasses.fields(cls) if "help" in f.metadata]


def flag_of(f: dataclasses.Field) -> str:
    return f.metadata.get("flag") or "--" + f.name.replace("_", "-")


def add_options(parser: argparse.ArgumentParser, cls, *, exclude: tuple[str, ...] = (),
                only: tuple[str, ...] | None = None, defaults: dict | None = None) -> None:
    """A flag on ``parser`` for every option field of ``cls`` (but ``exclude``, or only
    ``only``); ``defaults`` replaces some fields' defaults on this command line."""
    defaults = defaults or {}
    for f, hint in cli_fields(cls):
        if f.name in exclude or (only is not None and f.name not in only):
            continue
        meta = f.metadata
        default = defaults.get(f.name, _field_default(f))
        kind, container = _base_type(hint)
        kwargs: dict[str, Any] = {"dest": f.name, "default": argparse.SUPPRESS}
        choices = meta.get("choices")
        if callable(choices):
            choices = choices()
        if choices is not None:
            kwargs["choices"] = list(choices)
        if meta.get("metavar"):
            kwargs["metavar"] = meta["metavar"]
        if kind is bool and container is None:
            kwargs["action"] = "store_true" if not default else argparse.BooleanOptionalAction
        else:
            kwargs["type"] = meta.get("type") or kind
            if container is not None:
                kwargs["nargs"] = "+"
        required = default is dataclasses.MISSING or meta.get("cli_required", False)
        kwargs["required"] = required
        text = meta["help"]
        if meta.get("unit"):
            text = f"{text} ({meta['unit']})"
        if not required and "default" not in text and default not in (None, False):
            shown = list(default) if isinstance(default, tuple) else default
            text = f"{text} (default: {shown})"
        kwargs["help"] = text.replace("%", "%%")
        parser.add_argument(flag_of(f), **kwargs)


def add_config_option(parser: argparse.ArgumentParser, cls) -> None:
    """``--config FILE.yaml``: the settings of ``cls`` from a file (keys: the field names),
    the flags given on the command line overriding them."""
    names = ", ".join(f.name for f, _ in cli_fields(cls))
    parser.add_argument("--config", dest=CONFIG_DEST, default=None, metavar="FILE.yaml",
                        help=f"read these settings from a YAML mapping (keys: {names}); "
                             f"flags given override it")


def _convert(value: Any, hint) -> Any:
    kind, container = _base_type(hint)
    if value is None:
        return None
    if container is tuple:
        return tuple(value)
    if container is list:
        return list(value)
    return value


def load_options(cls, path: str | os.PathLike) -> dict[str, Any]:
    """The fields of ``cls`` set in the YAML mapping at ``path``; errors name the file and
    key (a ``ValueError``)."""
    import yaml

    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"--config {str(path)!r} does not exist")
    try:
        raw = yaml.safe_load(path.read_text()) or {}
    except yaml.YAMLError as e:
        raise ValueError(f"--config {str(path)!r} is not valid YAML: {e}") from None
    if not isinstance(raw, dict):
        raise ValueError(f"--config {str(path)!r} must hold a mapping at the top level")
    hints = dict(cli_fields(cls))
    known = {f.name: (f, hint) for f, hint in hints.items()}
    values = {}
    for key, value in raw.items():
        if key not in known:
            raise ValueError(f"--config {str(path)!r}: unknown key {key!r}; known keys: "
                             f"{', '.join(known)}")
        f, hint = known[key]
        kind, container = _base_type(hint)
        items = value if container is not None and isinstance(value, list) else [value]
        for item in items:
            ok = item is None or isinstance(item, kind) or (kind is float
                                                             and isinstance(item, int))
            if not ok or (isinstance(item, bool) and kind is not bool):
                raise ValueError(f"--config {str(path)!r}: {key}: expected {kind.__name__}, "
                                 f"got {item!r}")
        choices = f.metadata.get("choices")
        choices = choices() if callable(choices) else choices
        if choices is not None and any(item not in choices for item in items):
            raise ValueError(f"--config {str(path)!r}: {key}: {value!r} is not one of "
                             f"{', '.join(map(str, choices))}")
        values[key] = _convert(float(value) if kind is float and not container
                               and isinstance(value, int) else value, hint)
    return values


def from_args(cls, args: argparse.Namespace, **overrides):
    """An instance of ``cls``: ``overrides``, then the flags given in ``args``, then the file of
    ``--config`` (when the parser has it), then the dataclass's defaults."""
    values: dict[str, Any] = {}
    path = getattr(args, CONFIG_DEST, None)
    if path:
        values.update(load_options(cls, path))
    for f, hint in cli_fields(cls):
        if hasattr(args, f.name):
            values[f.name] = _convert(getattr(args, f.name), hint)
    values.update(overrides)
    names = {f.name for f in dataclasses.fields(cls)}
    return cls(**{k: v for k, v in values.items() if k in names})
