"""The package's import graph has no cycle, lazy imports (inside functions) included, and no
module reaches into another's private names."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
APP = ROOT / "app"


def _module_of(path: Path) -> str:
    rel = path.relative_to(ROOT).with_suffix("")
    parts = list(rel.parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _modules() -> dict[str, Path]:
    return {_module_of(p): p for p in APP.rglob("*.py") if "static" not in p.parts}


def _imports(path: Path, modules: dict[str, Path]):
    """(imported module, imported names) of every import in ``path``, at any depth."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in modules:
                    yield alias.name, ()
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            base = node.module
            for alias in node.names:
                sub = f"{base}.{alias.name}"
                if sub in modules:  # from package import module
                    yield sub, ()
                elif base in modules:
                    yield base, (alias.name,)


def _graph():
    modules = _modules()
    graph = {}
    for name, path in modules.items():
        # a package's __init__ re-exporting lazily (PEP 562) imports nothing at module level;
        # ``importlib.import_module`` strings are not edges
        graph[name] = {m for m, _ in _imports(path, modules) if m != name}
    return graph


def test_no_import_cycles_lazy_ones_included():
    graph = _graph()
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            # importing a submodule runs its parent packages first: that is no edge back
            if node.startswith(nxt + "."):
                continue
            if state.get(nxt) == 1:
                cycle = stack[stack.index(nxt):] + [nxt]
                raise AssertionError("import cycle: " + " -> ".join(cycle))
            if state.get(nxt) is None:
                visit(nxt)
        stack.pop()
        state[node] = 2

    for node in sorted(graph):
        if state.get(node) is None:
            visit(node)


def test_no_module_imports_another_modules_private_names():
    modules = _modules()
    offenders = []
    for name, path in modules.items():
        for module, names in _imports(path, modules):
            for n in names:
                if n.startswith("_") and not n.startswith("__") and module != name:
                    offenders.append(f"{name} imports {module}.{n}")
    assert not offenders, offenders


def test_the_core_exports_its_entry_points():
    from app.core import Scene, load_robot, plan, plan_cycle, plan_motion

    assert callable(plan) and callable(plan_motion) and callable(plan_cycle)
    assert load_robot().name == "ec63m" and len(Scene.empty()) == 0
