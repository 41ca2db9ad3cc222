"""The promises: each package's public names resolve, the notebooks use only them, and the
packages' modules import one another without a cycle."""

import ast
import json
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("drake_base", "drake_pickplace", "drake_rtvs")


@pytest.mark.parametrize("package", PACKAGES)
def test_public_names_resolve(package):
    import importlib

    module = importlib.import_module(package)
    assert module.__all__, f"{package} lists no public API"
    for name in module.__all__:
        assert getattr(module, name) is not None
    with pytest.raises(AttributeError, match="no attribute"):
        module.not_a_public_name  # noqa: B018


def test_notebooks_use_only_the_public_api():
    for path in sorted((ROOT / "notebooks").glob("*.ipynb")):
        source = "\n".join("".join(cell["source"]) for cell in json.loads(path.read_text())["cells"]
                           if cell["cell_type"] == "code")
        deep = re.findall(r"(?:from|import)\s+((?:drake_base|drake_pickplace|drake_rtvs)\.\S+)",
                          source)
        assert not deep, f"{path.name} imports {deep}: use the packages' public API"


def _module_imports() -> dict[str, set[str]]:
    """Module -> project modules it imports, at module level or inside functions."""
    modules = {}
    for package in PACKAGES:
        for path in (ROOT / package).rglob("*.py"):
            name = ".".join(path.relative_to(ROOT).with_suffix("").parts)
            modules[name.removesuffix(".__init__")] = path
    graph = {}
    for name, path in modules.items():
        deps = set()
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                targets = [node.module] + [f"{node.module}.{a.name}" for a in node.names]
            elif isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                continue
            deps |= {t for t in targets if t in modules and t != name}
        graph[name] = deps
    return graph


def test_no_import_cycles():
    graph = _module_imports()
    state: dict[str, int] = {}

    def visit(node, stack):
        state[node] = 1
        for dep in sorted(graph[node]):
            if state.get(dep) == 1:
                cycle = stack[stack.index(dep):] + [dep]
                pytest.fail("import cycle: " + " -> ".join(cycle))
            if dep not in state:
                visit(dep, stack + [dep])
        state[node] = 2

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
