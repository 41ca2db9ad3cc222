"""Where models come from: the installed data package and an offline ``drake_models``.

The top-level ``models/`` folder is installed as the Python package ``drake_planning_models``
(pyproject.toml maps it), found through ``importlib.resources`` in a checkout with an editable
install and in a wheel alike.

Drake resolves ``package://drake_models/...`` by downloading RobotLocomotion/models on first use.
Machines without network can point the environment variable ``DRAKE_MODELS_DIR`` at a local copy
of that repository (a folder holding e.g. ``franka_description/``); every parser this project
creates then reads the models from there.
"""

from __future__ import annotations

import os
from importlib import resources
from pathlib import Path

from pydrake.multibody.parsing import PackageMap, Parser

#: The Python package holding ``models/``, and Drake's name for it:
#: ``package://drake_planning_models/...``.
MODELS_PACKAGE = "drake_planning_models"

DRAKE_MODELS_ENV = "DRAKE_MODELS_DIR"
#: The environment variable naming a user's models folders (joined by ``os.pathsep``), searched
#: for networks before the installed ``models/`` (``--models-dir`` extends it).
USER_MODELS_ENV = "DRAKE_PLANNING_MODELS_DIR"


def installed_models_dir() -> Path:
    """The data package's folder on disk; a clear error when it is missing or not a folder."""
    try:
        root = resources.files(MODELS_PACKAGE)
    except ModuleNotFoundError:
        raise ModuleNotFoundError(
            f"the data package {MODELS_PACKAGE!r} (the repository's models/ folder) is not "
            "installed: install the project with `pip install .`, or in a checkout re-run "
            "`bash scripts/bootstrap.sh` (pip install -e .)") from None
    if not isinstance(root, Path) or not (root / "robots.yaml").is_file():
        raise FileNotFoundError(
            f"the data package {MODELS_PACKAGE!r} at {str(root)!r} is not a folder holding "
            "robots.yaml: install the project unzipped (`pip install .`)")
    return root


#: The installed ``models/`` folder (robot descriptions, weights, scenes, datasets).
MODELS_DIR = installed_models_dir()


def drake_models_dir() -> Path | None:
    """The configured local ``drake_models`` folder, or None to let Drake download it."""
    value = os.environ.get(DRAKE_MODELS_ENV)
    if not value:
        return None
    path = Path(value).expanduser().resolve()
    if not path.is_dir():
        raise FileNotFoundError(f"{DRAKE_MODELS_ENV}={value!r} is not a directory")
    return path


def user_models_dirs() -> list[Path]:
    """The user's models folders of ``$DRAKE_PLANNING_MODELS_DIR``, in search order."""
    value = os.environ.get(USER_MODELS_ENV, "")
    return [Path(part).expanduser().resolve() for part in value.split(os.pathsep) if part]


def use_models_dir(path: str | os.PathLike, create: bool = False) -> Path:
    """Puts the folder ``path`` first in this process's (and its workers') network search
    (``$DRAKE_PLANNING_MODELS_DIR``); ``create`` makes it, else it must exist."""
    path = Path(path).expanduser().resolve()
    if create:
        path.mkdir(parents=True, exist_ok=True)
    if not path.is_dir():
        raise FileNotFoundError(f"models folder {str(path)!r} does not exist (from --models-dir "
                                f"or ${USER_MODELS_ENV})")
    rest = [p for p in user_models_dirs() if p != path]
    os.environ[USER_MODELS_ENV] = os.pathsep.join(str(p) for p in [path, *rest])
    return path


def configure_package_map(package_map: PackageMap,
                          overrides: dict[str, str] | None = None) -> PackageMap:
    """Adds this project's packages, the local ``drake_models`` when one is configured, and
    ``overrides`` (package name -> folder; e.g. a viewer's mirror, see ``viewer_assets``)."""
    if not package_map.Contains(MODELS_PACKAGE):
        package_map.Add(MODELS_PACKAGE, str(MODELS_DIR))
    local = drake_models_dir()
    paths = ({"drake_models": str(local)} if local is not None else {}) | dict(overrides or {})
    for name, folder in paths.items():
        if package_map.Contains(name):
            package_map.Remove(name)
        package_map.Add(name, str(folder))
    return package_map


def make_parser(plant, scene_graph=None, overrides: dict[str, str] | None = None) -> Parser:
    """A Parser for ``plant`` whose package map knows this project's packages (and
    ``overrides``, package name -> folder)."""
    parser = Parser(plant, scene_graph) if scene_graph is not None else Parser(plant)
    configure_package_map(parser.package_map(), overrides)
    return parser


def resolve_package_url(url: str) -> Path:
    """The file a ``package://`` URL (or plain path) names."""
    if not url.startswith("package://"):
        return Path(url)
    package, _, rel = url[len("package://") :].partition("/")
    package_map = configure_package_map(PackageMap())
    return Path(package_map.GetPath(package)) / rel
