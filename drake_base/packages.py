"""Where models come from: the project's ``models/`` folder and an offline ``drake_models``.

Drake resolves ``package://drake_models/...`` by downloading RobotLocomotion/models on first use.
Machines without network can point the environment variable ``DRAKE_MODELS_DIR`` at a local copy
of that repository (a folder holding e.g. ``franka_description/``); every parser this project
creates then reads the models from there.
"""

from __future__ import annotations

import os
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

#: The repository's ``models/`` folder (robot descriptions, weights, scenes, datasets).
MODELS_DIR = Path(__file__).resolve().parent.parent / "models"

#: The package name under which ``models/`` is reachable: ``package://drake_planning_models/...``.
MODELS_PACKAGE = "drake_planning_models"

DRAKE_MODELS_ENV = "DRAKE_MODELS_DIR"


def drake_models_dir() -> Path | None:
    """The configured local ``drake_models`` folder, or None to let Drake download it."""
    value = os.environ.get(DRAKE_MODELS_ENV)
    if not value:
        return None
    path = Path(value).expanduser().resolve()
    if not path.is_dir():
        raise FileNotFoundError(f"{DRAKE_MODELS_ENV}={value!r} is not a directory")
    return path


def configure_package_map(package_map: PackageMap) -> PackageMap:
    """Adds this project's packages, and the local ``drake_models`` when one is configured."""
    if not package_map.Contains(MODELS_PACKAGE):
        package_map.Add(MODELS_PACKAGE, str(MODELS_DIR))
    local = drake_models_dir()
    if local is not None:
        if package_map.Contains("drake_models"):
            package_map.Remove("drake_models")
        package_map.Add("drake_models", str(local))
    return package_map


def make_parser(plant, scene_graph=None) -> Parser:
    """A Parser for ``plant`` whose package map knows this project's packages."""
    parser = Parser(plant, scene_graph) if scene_graph is not None else Parser(plant)
    configure_package_map(parser.package_map())
    return parser


def resolve_package_url(url: str) -> Path:
    """The file a ``package://`` URL (or plain path) names."""
    if not url.startswith("package://"):
        return Path(url)
    package, _, rel = url[len("package://") :].partition("/")
    package_map = configure_package_map(PackageMap())
    return Path(package_map.GetPath(package)) / rel
