"""Package versions recorded in every generated artifact's metadata."""

from __future__ import annotations

from importlib import metadata

_PACKAGES = ("drake", "numpy", "torch", "ortools", "opencv-python-headless")


def package_versions() -> dict[str, str]:
    versions = {}
    for name in _PACKAGES:
        try:
            versions[name] = metadata.version(name)
        except metadata.PackageNotFoundError:
            versions[name] = "absent"
    return versions
