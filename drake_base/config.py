"""Typed YAML loading with errors that name the file and the key."""

from __future__ import annotations

import os
from pathlib import Path

import yaml
from pydrake.common.yaml import yaml_load_typed


class ConfigError(ValueError):
    """A malformed input file: the message names the file and what is wrong."""


def load_typed(schema, path: str | os.PathLike, what: str = "file"):
    """Reads ``path`` into an instance of the dataclass ``schema`` (via ``yaml_load_typed``).

    Unknown keys, wrong types and YAML syntax errors become a :class:`ConfigError` naming the file.
    """
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"{what} {str(path)!r} does not exist")
    try:
        raw = yaml.safe_load(path.read_text())
    except yaml.YAMLError as e:
        raise ConfigError(f"{what} {str(path)!r} is not valid YAML: {e}") from None
    if not isinstance(raw, dict):
        raise ConfigError(f"{what} {str(path)!r} must hold a mapping at the top level")
    try:
        return yaml_load_typed(schema=schema, data=path.read_text())
    except (RuntimeError, TypeError, ValueError, AssertionError) as e:
        raise ConfigError(f"{what} {str(path)!r}: {e}") from None
