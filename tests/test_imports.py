"""The packages' imports form no circle.

Two graphs are read from the source with `ast`, one node per module of ``testbed``,
``planner``, ``predictor`` and ``experiments`` (a package's ``__init__`` is the node of the
package's own name):

- the import-time graph: imports that run when a module is imported (statements at module
  level, including those under ``if``/``try``, but not under ``if TYPE_CHECKING:``);
- the dependency graph: every import anywhere in a module (inside functions and under
  ``TYPE_CHECKING`` too), so a circle hidden by deferring one of its imports still counts.

``from a.b import c`` is an edge to ``a.b.c`` when that is a module, else to ``a.b``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("testbed", "planner", "predictor", "experiments")


def _modules() -> dict[str, Path]:
    """Return ``{dotted module name: source file}`` of every module of `PACKAGES`."""
    out: dict[str, Path] = {}
    for pkg in PACKAGES:
        base = ROOT / pkg
        if not (base / "__init__.py").is_file():
            continue
        for path in sorted(base.rglob("*.py")):
            parts = path.relative_to(ROOT).with_suffix("").parts
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = path
    return out


def _is_type_checking(test: ast.expr) -> bool:
    return (isinstance(test, ast.Name) and test.id == "TYPE_CHECKING") or (
        isinstance(test, ast.Attribute) and test.attr == "TYPE_CHECKING"
    )


def _module_level(body: list[ast.stmt]):
    """Yield the import statements that run when a module with ``body`` is imported."""
    for node in body:
        if isinstance(node, ast.Import | ast.ImportFrom):
            yield node
        elif isinstance(node, ast.If):
            if not _is_type_checking(node.test):
                yield from _module_level(node.body)
            yield from _module_level(node.orelse)
        elif isinstance(node, ast.Try):
            for block in (node.body, node.orelse, node.finalbody):
                yield from _module_level(block)
            for handler in node.handlers:
                yield from _module_level(handler.body)
        elif isinstance(node, ast.With):
            yield from _module_level(node.body)


def _targets(node: ast.Import | ast.ImportFrom, name: str, is_pkg: bool, known: set[str]):
    """Yield the modules of `known` that import statement ``node`` in module ``name`` loads."""
    if isinstance(node, ast.Import):
        for alias in node.names:
            if alias.name in known:
                yield alias.name
        return
    if node.level:
        anchor = name.split(".") if is_pkg else name.split(".")[:-1]
        anchor = anchor[: len(anchor) - (node.level - 1)]
        base = ".".join([*anchor, node.module] if node.module else anchor)
    else:
        base = node.module or ""
    for alias in node.names:
        sub = f"{base}.{alias.name}"
        if sub in known:
            yield sub
        elif base in known:
            yield base


def import_graph(deferred: bool = False) -> dict[str, set[str]]:
    """Return ``{module: modules it imports}`` over `PACKAGES`: at import time, or with
    ``deferred`` every import anywhere in the module."""
    files = _modules()
    known = set(files)
    graph: dict[str, set[str]] = {}
    for name, path in files.items():
        tree = ast.parse(path.read_text(), filename=str(path))
        is_pkg = path.name == "__init__.py"
        edges: set[str] = set()
        if deferred:
            nodes = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
        else:
            nodes = list(_module_level(tree.body))
        for node in nodes:
            edges.update(_targets(node, name, is_pkg, known))
        edges.discard(name)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """Return one circle ``[a, b, ..., a]`` of ``graph``, or None if it is acyclic."""
    state: dict[str, int] = {}  # 1: on the current path, 2: done
    path: list[str] = []

    def visit(node: str) -> list[str] | None:
        state[node] = 1
        path.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == 1:
                return [*path[path.index(nxt) :], nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        path.pop()
        state[node] = 2
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_the_graphs_see_the_packages():
    graph, deferred = import_graph(), import_graph(deferred=True)
    assert {"testbed.app.trial", "planner", "predictor.weights"} <= set(graph)
    assert "testbed.core.config" in graph["testbed.app.worlds"]
    # run_one imports the trial when it runs, not when the runner is imported
    assert "testbed.app.trial" not in graph["testbed.app.study.runner"]
    assert "testbed.app.trial" in deferred["testbed.app.study.runner"]


def test_find_cycle_names_the_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": set()}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_imports_at_import_time_form_no_circle():
    cycle = find_cycle(import_graph())
    assert cycle is None, "import circle: " + " -> ".join(cycle)


def test_no_circle_is_hidden_by_a_deferred_import():
    cycle = find_cycle(import_graph(deferred=True))
    assert cycle is None, "import circle (counting imports in functions): " + " -> ".join(cycle)
