"""The wheel carries its models: build it, install it into a fresh venv, run the commands there."""

from __future__ import annotations

import importlib.util
import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import numpy as np
import pytest

ROOT = Path(__file__).resolve().parents[1]
CODE_PACKAGES = ("drake_base", "drake_pickplace", "drake_rtvs")
DATA_PACKAGE, DATA_FOLDER = "drake_planning_models", "models"
pytestmark = pytest.mark.slow  # builds a wheel and a virtual environment
MAX_WHEEL_BYTES = 32_000_000  # models + datasets ~23 MB; with drake_models (17 MB) it would not fit


def _run(cmd: list, cwd: Path, env: dict | None = None) -> subprocess.CompletedProcess:
    """Runs ``cmd``; a failure shows its output."""
    result = subprocess.run([str(c) for c in cmd], cwd=cwd, env=env, capture_output=True,
                            text=True, timeout=600)
    assert result.returncode == 0, (f"{' '.join(map(str, cmd))} failed ({result.returncode}):\n"
                                    f"{result.stdout}\n{result.stderr}")
    return result


def _source_copy(dest: Path) -> Path:
    """The files a clone would hold (tracked, and untracked ones git does not ignore)."""
    if shutil.which("git") is None or not (ROOT / ".git").exists():
        pytest.skip("needs git and a git checkout to know which files a clone holds")
    listed = subprocess.run(["git", "ls-files", "-z", "--cached", "--others", "--exclude-standard"],
                            cwd=ROOT, capture_output=True, check=True).stdout.decode()
    for rel in filter(None, listed.split("\0")):
        if (ROOT / rel).is_file():  # tracked files deleted in the work tree are listed too
            (dest / rel).parent.mkdir(parents=True, exist_ok=True)
            shutil.copy2(ROOT / rel, dest / rel)
    return dest


def _expected_files(src: Path) -> set[str]:
    """Wheel paths of every module and every file in ``models/``."""
    expected = {p.relative_to(src).as_posix()
                for package in CODE_PACKAGES for p in (src / package).rglob("*.py")}
    expected |= {f"{DATA_PACKAGE}/{p.relative_to(src / DATA_FOLDER).as_posix()}"
                 for p in (src / DATA_FOLDER).rglob("*") if p.is_file()}
    return expected


@pytest.fixture(scope="module")
def built(tmp_path_factory) -> tuple[Path, Path]:
    """The wheel, built offline from a copy of the checkout (no litter in the repository)."""
    for module in ("pip", "setuptools"):
        if importlib.util.find_spec(module) is None:
            pytest.skip(f"building the wheel offline needs {module!r} in {sys.executable}")
    tmp = tmp_path_factory.mktemp("wheel")
    src = _source_copy(tmp / "src")
    _run([sys.executable, "-m", "pip", "wheel", "--no-deps", "--no-build-isolation", "--no-index",
          "--disable-pip-version-check", "-w", tmp / "dist", "."], cwd=src)
    (wheel,) = (tmp / "dist").glob("*.whl")
    return wheel, src


@pytest.fixture(scope="module")
def venv(built, tmp_path_factory) -> Path:
    """A fresh venv holding the wheel, reusing this environment's dependencies."""
    wheel, _ = built
    venv = tmp_path_factory.mktemp("venv")
    _run([sys.executable, "-m", "venv", "--clear", "--without-pip", venv], cwd=venv)
    python = venv / "bin" / "python"
    site = _run([python, "-c", "import sysconfig; print(sysconfig.get_path('purelib'))"],
                cwd=venv).stdout.strip()
    # Plain path lines, one per site folder of this environment (a thin .venv reads its
    # dependencies from a shared one): their .pth files (the editable finder) are not run.
    folders = [p for p in sys.path if Path(p).name == "site-packages"]
    Path(site, "project_dependencies.pth").write_text("".join(f"{p}\n" for p in folders))
    _run([python, "-m", "pip", "install", "--no-deps", "--no-index", "--ignore-installed",
          "--disable-pip-version-check", wheel], cwd=venv)
    return venv


def test_wheel_lists_the_models(built):
    wheel, src = built
    with zipfile.ZipFile(wheel) as z:
        names = set(z.namelist())
    missing = _expected_files(src) - names
    assert not missing, f"{wheel.name} lacks {sorted(missing)}"
    for needed in ("robots.yaml", "ur5e.urdf", "value_functions/panda_delan.pt",
                   "scenes/gallery_easy.yaml", "scenes/textures/astronaut.png",
                   "datasets/panda_seed_box.npz"):
        assert f"{DATA_PACKAGE}/{needed}" in names
    assert not any("franka_description" in n for n in names), "drake_models leaked into the wheel"
    assert wheel.stat().st_size < MAX_WHEEL_BYTES, f"{wheel.name}: {wheel.stat().st_size} bytes"


def test_installed_commands_run_outside_the_checkout(venv, tmp_path):
    bin_dir = venv / "bin"
    env = {k: v for k, v in os.environ.items() if k not in ("PYTHONPATH", "PYTHONHOME")}
    env.update(VIRTUAL_ENV=str(venv), PATH=f"{bin_dir}{os.pathsep}{env.get('PATH', '')}")
    where = _run([bin_dir / "python", "-c",
                  "import sys, drake_base\nfrom drake_base.packages import MODELS_DIR\n"
                  "print(drake_base.__file__); print(MODELS_DIR); print(*sys.path, sep='\\n')"],
                 cwd=tmp_path, env=env).stdout.splitlines()
    assert Path(where[0]).is_relative_to(venv), f"drake_base comes from {where[0]}, not the venv"
    assert Path(where[1]).is_relative_to(venv), f"models come from {where[1]}, not the venv"
    assert not [p for p in where[2:] if p and Path(p).resolve().is_relative_to(ROOT)
                and not Path(p).resolve().is_relative_to(ROOT / ".venv")], where[2:]

    robots = _run([bin_dir / "drake-pickplace", "robots"], cwd=tmp_path, env=env).stdout
    assert "panda" in robots and "ur5e" in robots

    rng = np.random.default_rng(0)
    np.savez(tmp_path / "query.npz", x_start=rng.uniform(0.3, 0.5, (4, 3)),
             x_goal=rng.uniform(0.3, 0.5, (4, 3)))
    _run([bin_dir / "drake-pickplace", "value", "--robot", "panda", "--model", "delan",
          "--query", "query.npz", "--out", "values.npz"], cwd=tmp_path, env=env)
    with np.load(tmp_path / "values.npz") as f:
        assert f["value"].shape == (4,) and np.all(f["value"] > 0)

    scenes = _run([bin_dir / "drake-rtvs", "scenes"], cwd=tmp_path, env=env).stdout
    shipped = sorted(p.stem for p in (ROOT / DATA_FOLDER / "scenes").glob("*.yaml"))
    assert shipped and all(name in scenes for name in shipped), scenes


def _shared_dependencies(src: Path) -> Path | None:
    """The shared environment `scripts/bootstrap.sh` would set ``src`` up over (it says which),
    where this environment was made over one in the same cache and that one is complete (never
    a fresh install from a test)."""
    folders = [Path(p) for p in sys.path if Path(p).name == "site-packages"
               and Path(p).parents[2].name.startswith("env-")
               and not Path(p).is_relative_to(sys.prefix)]
    if not folders:
        return None
    env = dict(os.environ, DRAKE_PLANNING_ENV_CACHE=str(folders[0].parents[3]),
               PYTHON=sys._base_executable)
    shared = Path(_run(["bash", src / "scripts" / "bootstrap.sh", "--shared-path"], cwd=src,
                       env=env).stdout.strip())
    return shared if (shared / ".complete").is_file() else None


def test_a_second_checkout_sets_up_over_the_shared_dependencies(built):
    _, src = built
    shared = _shared_dependencies(src)
    if shared is None:
        pytest.skip("this environment was not set up over a complete shared one "
                    "(DRAKE_PLANNING_ENV_CACHE=none, another installer, or changed requirements)")
    env = dict(os.environ, DRAKE_PLANNING_ENV_CACHE=str(shared.parent),
               PYTHON=sys._base_executable)
    env.pop("VIRTUAL_ENV", None)
    made = _run(["bash", src / "scripts" / "bootstrap.sh"], cwd=src, env=env)
    assert "Installing the dependencies" not in made.stderr, made.stderr  # reused, not made
    python = src / ".venv" / "bin" / "python"
    where = _run([python, "-c", "import drake_rtvs, pydrake, torch; print(drake_rtvs.__file__); "
                  "print(pydrake.__file__)"], cwd=src).stdout.split()
    assert Path(where[0]).is_relative_to(src), f"drake_rtvs comes from {where[0]}, not the copy"
    assert Path(where[1]).is_relative_to(shared), f"pydrake comes from {where[1]}"
    _run([src / ".venv" / "bin" / "pytest", "--version"], cwd=src)  # the dependencies' commands
    _run([src / ".venv" / "bin" / "drake-rtvs", "--help"], cwd=src)
    again = _run(["bash", src / "scripts" / "bootstrap.sh"], cwd=src, env=env)
    assert again.stderr == "", again.stderr  # set up: nothing more to do
