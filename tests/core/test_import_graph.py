"""The core is one-way: no module of porosim/ imports, even inside a function, a module
that imports it back (the registry sits on top of the domain, role and density modules)."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2] / "porosim"


def module_name(path: Path) -> str:
    parts = ("porosim",) + path.relative_to(ROOT).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def imports(name: str, path: Path, known: set[str]) -> set[str]:
    """Core modules that ``name`` imports anywhere in its source (top level or in a
    function); ``from P import x`` counts as an import of ``P.x`` when that is a module,
    else of ``P`` (e.g. ``from . import __version__`` imports the package)."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = set()
    for node in ast.walk(ast.parse(path.read_text(), str(path))):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names if a.name in known)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[:len(base) - node.level + 1]
                target = ".".join(base + ([node.module] if node.module else []))
            else:
                target = node.module or ""
            for alias in node.names:
                sub = f"{target}.{alias.name}"
                if sub in known:
                    out.add(sub)
                elif target in known:
                    out.add(target)
    out.discard(name)
    return out


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of ``graph`` as a path ``[a, b, ..., a]``, or None (depth-first search)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return stack[stack.index(nxt):] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def import_graph() -> dict[str, set[str]]:
    mods = modules()
    return {name: imports(name, path, set(mods)) for name, path in mods.items()}


def test_the_finder_reports_a_cycle_by_its_path():
    graph = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}
    assert find_cycle(graph) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_the_graph_sees_function_level_and_package_imports():
    graph = import_graph()
    assert "porosim.registry" in graph["porosim.scene"]
    assert "porosim.io" in graph["porosim.packing"]          # imported inside methods
    assert "porosim._version" in graph["porosim.roles"]


def test_core_import_graph_has_no_cycle():
    graph = {k: {m for m in v if not m.startswith("porosim.study")}
             for k, v in import_graph().items() if not k.startswith("porosim.study")}
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle in porosim: " + " -> ".join(cycle)


def test_package_import_graph_has_no_cycle_study_included():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import cycle in porosim: " + " -> ".join(cycle)


@pytest.mark.parametrize("low", ["porosim.domains", "porosim.roles", "porosim.densities",
                                 "porosim.distributions"])
def test_the_registry_sits_on_top(low):
    graph = import_graph()
    seen, todo = set(), [low]
    while todo:
        for nxt in graph[todo.pop()] - seen:
            seen.add(nxt)
            todo.append(nxt)
    assert "porosim.registry" not in seen, f"{low} reaches the registry"
