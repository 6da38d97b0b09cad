"""The import graph (issue 22): no module imports another that imports it back, and
`conf/` imports nothing from `algos/` or `benchmarks/`.

Every import counts, at the top of a module or inside a function (a lazy import is still
an arrow), except those under `if TYPE_CHECKING:`, which never run.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("algos", "benchmarks", "benchmarl_task", "conf", "envs")
LAYER_BELOW_ALGOS = {"conf": ("algos", "benchmarks"), "envs": ("algos", "benchmarks")}
"""Package -> packages it must never import."""


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for pkg in PACKAGES for p in sorted((ROOT / pkg).rglob("*.py"))}


def _resolve(dotted: str) -> str | None:
    """The repository module that `dotted` (a module or a name in one) lives in."""
    while dotted and dotted not in MODULES:
        dotted = dotted.rpartition(".")[0]
    return dotted or None


def _runtime_imports(tree: ast.AST):
    """Import nodes that can run: everything but the bodies of `if TYPE_CHECKING:`."""
    for node in ast.iter_child_nodes(tree):
        if isinstance(node, ast.If) and getattr(node.test, "id", None) == "TYPE_CHECKING":
            yield from (n for child in node.orelse for n in _runtime_imports_of(child))
            continue
        yield from _runtime_imports_of(node)


def _runtime_imports_of(node: ast.AST):
    if isinstance(node, ast.Import | ast.ImportFrom):
        yield node
    yield from _runtime_imports(node)


def import_graph() -> dict[str, set[str]]:
    graph = {}
    for name, path in MODULES.items():
        targets = set()
        for node in _runtime_imports(ast.parse(path.read_text())):
            if isinstance(node, ast.Import):
                targets |= {_resolve(alias.name) for alias in node.names}
            elif node.module and node.level == 0:
                targets |= {
                    _resolve(f"{node.module}.{alias.name}") or _resolve(node.module)
                    for alias in node.names
                }
        graph[name] = {t for t in targets if t and t != name}
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for other in sorted(graph[node]):
            if other not in index:
                visit(other)
                low[node] = min(low[node], low[other])
            elif other in on_stack:
                low[node] = min(low[node], index[other])
        if low[node] == index[node]:
            component = []
            while not component or component[-1] != node:
                component.append(stack.pop())
                on_stack.discard(component[-1])
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_the_checker_finds_a_cycle_and_ignores_type_checking_imports():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []
    tree = ast.parse(
        "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n    import x\ndef f():\n    import y\n"
    )
    imported = [getattr(n, "module", None) or n.names[0].name for n in _runtime_imports(tree)]
    assert imported == ["typing", "y"]  # not x


def test_no_module_imports_another_that_imports_it_back():
    assert cycles(import_graph()) == []


def test_conf_and_envs_import_nothing_above_them():
    upward = {
        name: sorted(t for t in targets if t.split(".")[0] in LAYER_BELOW_ALGOS[name.split(".")[0]])
        for name, targets in import_graph().items()
        if name.split(".")[0] in LAYER_BELOW_ALGOS
    }
    assert {name: targets for name, targets in upward.items() if targets} == {}
