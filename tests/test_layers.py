"""The layer rule and the absence of import cycles, checked on the source (an AST walk).

Layers, bottom to top (docs/architecture.md): params → models → numerics → sim → control →
robust → study → export → report → cli. A module may import only from its own layer or below, and no
chain of imports between modules may come back to where it started. Every ``import`` counts,
inside functions and ``TYPE_CHECKING`` blocks too: a deferred back-import is still a back-import.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

LAYERS = ("params", "models", "numerics", "sim", "control", "robust", "study", "export",
          "report", "cli")
ROOT = Path(__file__).resolve().parents[1] / "workbench"


def module_name(path: Path, root: Path, package: str) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join([package, *parts])


def import_graph(root: Path, package: str) -> dict[str, set[str]]:
    """Module -> the package's modules it imports (a name imported from a package is resolved to
    the submodule when one of that name exists)."""
    files = {module_name(p, root, package): p for p in root.rglob("*.py")}
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        edges: set[str] = set()
        is_package = path.name == "__init__.py"
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = name.split(".") if is_package else name.split(".")[:-1]
                    base = base[: len(base) - (node.level - 1)]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [f"{source}.{alias.name}" if f"{source}.{alias.name}" in files else source
                           for alias in node.names]
            for target in targets:
                while target and target not in files:
                    target = target.rpartition(".")[0]
                if target and target != name and target.startswith(package):
                    edges.add(target)
        graph[name] = edges
    return graph


def layer_of(module: str, package: str) -> int | None:
    """Index of the module's layer in :data:`LAYERS` (None: the package facade itself)."""
    parts = module.split(".")
    if len(parts) == 1:
        return None
    return LAYERS.index(parts[1])


def back_imports(graph: dict[str, set[str]], package: str) -> list[str]:
    """Every import of a higher layer, and every import of the package facade, as text."""
    out = []
    for module, targets in sorted(graph.items()):
        mine = layer_of(module, package)
        for target in sorted(targets):
            theirs = layer_of(target, package)
            if theirs is None:
                out.append(f"{module} imports the package facade {target}")
            elif mine is not None and theirs > mine:
                out.append(f"{module} ({LAYERS[mine]}) imports {target} ({LAYERS[theirs]})")
    return out


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []
    counter = 0

    def visit(v: str) -> None:
        nonlocal counter
        index[v] = low[v] = counter
        counter += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_every_module_belongs_to_a_layer():
    graph = import_graph(ROOT, "workbench")
    for module in graph:
        parts = module.split(".")
        assert len(parts) == 1 or parts[1] in LAYERS, f"{module} is in no layer of {LAYERS}"


def test_imports_follow_the_layer_order():
    assert back_imports(import_graph(ROOT, "workbench"), "workbench") == []


def test_no_import_cycles():
    assert cycles(import_graph(ROOT, "workbench")) == []


def _fake_package(tmp_path: Path, files: dict[str, str]) -> Path:
    root = tmp_path / "fake"
    for rel, text in files.items():
        path = root / rel
        path.parent.mkdir(parents=True, exist_ok=True)
        path.write_text(text)
    return root


@pytest.mark.parametrize("importer, text", [
    ("models/base.py", "from fake.sim.loop import run\n"),
    ("sim/loop.py", "def f():\n    from fake.control import lqr\n"),  # deferred, still counted
    ("numerics/rk4.py", "import fake.study.cases\n"),
    ("control/lqr.py", "from ..report import figures\n"),  # relative
])
def test_the_check_finds_a_back_import(tmp_path, importer, text):
    files = {"__init__.py": "", "models/__init__.py": "", "models/base.py": "",
             "sim/__init__.py": "", "sim/loop.py": "", "control/__init__.py": "",
             "control/lqr.py": "", "numerics/__init__.py": "", "numerics/rk4.py": "",
             "study/__init__.py": "", "study/cases.py": "", "report/__init__.py": "",
             "report/figures.py": ""}
    files[importer] = text
    root = _fake_package(tmp_path, files)
    found = back_imports(import_graph(root, "fake"), "fake")
    assert len(found) == 1 and found[0].startswith("fake." + importer[:-3].replace("/", "."))


def test_the_check_finds_a_cycle_within_a_layer(tmp_path):
    root = _fake_package(tmp_path, {
        "__init__.py": "", "report/__init__.py": "",
        "report/build.py": "from fake.report.thesis import thesis_report\n",
        "report/thesis.py": "def thesis_report():\n    from fake.report.build import write\n",
        "report/figures.py": "",
    })
    graph = import_graph(root, "fake")
    assert back_imports(graph, "fake") == []  # same layer: allowed by the order...
    assert cycles(graph) == [["fake.report.build", "fake.report.thesis"]]  # ...but a cycle


def test_the_check_refuses_the_facade_from_inside(tmp_path):
    root = _fake_package(tmp_path, {"__init__.py": "from fake.models.base import Model\n",
                                    "models/__init__.py": "", "models/base.py": "import fake\n"})
    assert back_imports(import_graph(root, "fake"), "fake") == [
        "fake.models.base imports the package facade fake"]


def test_a_sweep_worker_imports_neither_the_runner_nor_pandas():
    """What a pool or Dask worker imports to run a chunk (the executors module, whose chunk
    function it unpickles): not the runner, the results store with pandas, or the limit searches
    (``workbench.study`` imports its public names on first use), half a worker's start-up."""
    import subprocess
    import sys

    code = ("import sys, workbench.study.executors; "
            "print(sorted(m for m in ('pandas', 'workbench.study.runner', 'workbench.study.results', "
            "'workbench.study.limits', 'matplotlib') if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]", out.stdout
    # The package's names are still there for everyone else.
    import workbench.study as study

    assert study.run_study.__module__ == "workbench.study.runner"
    assert set(study.__all__) <= set(dir(study))
