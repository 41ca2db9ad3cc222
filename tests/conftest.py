"""Test set-up: read Drake's models from the offline copy beside the repository, never download."""

import os
from pathlib import Path

import pytest

_SHARED_MODELS = Path(__file__).resolve().parents[1].parent / "shared" / "drake_models"
if "DRAKE_MODELS_DIR" not in os.environ and _SHARED_MODELS.is_dir():
    os.environ["DRAKE_MODELS_DIR"] = str(_SHARED_MODELS)


@pytest.fixture(scope="session")
def panda():
    from drake_base.robots import get_robot

    return get_robot("panda")


@pytest.fixture(scope="session")
def ur5e():
    from drake_base.robots import get_robot

    return get_robot("ur5e")
