"""The walkthrough notebooks: committed as the generator writes them, with the outputs of one
in-order run (so they open with their figures), and they still run (short loops)."""

import importlib.util
import os
from pathlib import Path

import nbformat
import pytest
from nbclient import NotebookClient

NOTEBOOKS = Path(__file__).resolve().parents[1] / "notebooks"
NAMES = sorted(p.name for p in NOTEBOOKS.glob("*.ipynb"))
FIGURES = ("image/png", "image/jpeg")


def _generator():
    spec = importlib.util.spec_from_file_location("make_notebooks",
                                                  NOTEBOOKS / "make_notebooks.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_every_notebook_comes_from_the_generator():
    assert NAMES == sorted(_generator().NOTEBOOKS)


@pytest.mark.parametrize("name", NAMES)
def test_the_committed_notebook_is_current_and_shows_its_figures(name):
    committed = nbformat.read(NOTEBOOKS / name, as_version=4)
    cells = _generator().NOTEBOOKS[name]
    assert [(c.cell_type, c.source) for c in committed.cells] == \
        [(c.cell_type, c.source) for c in cells], \
        f"{name} is stale: run python notebooks/make_notebooks.py"
    code = [c for c in committed.cells if c.cell_type == "code"]
    assert [c.execution_count for c in code] == list(range(1, len(code) + 1))
    for cell in code:
        assert cell.outputs, f"a cell of {name} has no output:\n{cell.source[:200]}"
        assert not [o for o in cell.outputs if o.output_type == "error"]
        draws = any(word in cell.source for word in ("plt.", "imshow", "plot("))
        shown = [o for o in cell.outputs if any(k in o.get("data", {}) for k in FIGURES)]
        assert bool(shown) == draws, f"a cell of {name}:\n{cell.source[:200]}"
    assert (NOTEBOOKS / name).stat().st_size < 1_000_000  # small images


@pytest.mark.slow
@pytest.mark.parametrize("name", NAMES)
def test_notebook_runs(name, tmp_path, monkeypatch):
    monkeypatch.setenv("DRAKE_PLANNING_QUICK", "1")
    nb = nbformat.read(NOTEBOOKS / name, as_version=4)
    NotebookClient(nb, timeout=600, kernel_name="python3",
                   resources={"metadata": {"path": str(tmp_path)}}).execute()
    assert os.listdir(tmp_path)  # the walkthrough wrote its outputs
