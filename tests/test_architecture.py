"""The code's shape: no import loops, and each layer imports only the layers below it.

The import graph is read from the source (every ``import`` statement, at module level, inside
functions and under ``TYPE_CHECKING`` alike), so a loop hidden in a function body counts too.
``from package import name`` is an import of ``package.name`` when that is a module.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("fsmlang", "runtime")


def modules() -> dict[str, Path]:
    out = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            parts = list(path.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts.pop()
            out[".".join(parts)] = path
    return out


def import_graph() -> dict[str, set[str]]:
    known = modules()
    graph: dict[str, set[str]] = {name: set() for name in known}
    for name, path in known.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            targets = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            elif isinstance(node, ast.ImportFrom):
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([node.module] if node.module else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base for a in node.names]
            for target in targets:
                while target and target not in known:  # `import a.b.c` of a name inside a.b
                    target = target.rpartition(".")[0]
                if target and target != name:
                    graph[name].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan), each sorted."""
    index, low, stack, on_stack, out = {}, {}, [], set(), []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in sorted(graph[v]):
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
                out.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_checker_sees_a_loop():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_the_graph_is_read_from_every_import():
    graph = import_graph()
    assert "runtime.sim.world" in graph["runtime.sim.simulate"]  # module level
    assert "fsmlang.overrides" in graph["runtime"]  # inside a function
    assert "runtime.sim.config" in graph["runtime.sim.sensors"]  # under TYPE_CHECKING
    assert "runtime.sim.kernels.threads" in graph["runtime.sim.kernels.pairs"]


def test_no_import_loops():
    assert cycles(import_graph()) == []


def test_layers():
    """The language needs no runtime; nothing but the command line imports the command line."""
    graph = import_graph()
    for module, imports in graph.items():
        if module.startswith("fsmlang") and module != "fsmlang.cli":
            assert not [t for t in imports if t.startswith("runtime")], module
        if module != "fsmlang.cli":
            assert "fsmlang.cli" not in imports, module
        if module.startswith(("runtime.sim", "runtime.view", "runtime.experiments")):
            assert not [t for t in imports if t.startswith("runtime.cli")], module
        if module.startswith("runtime.sim"):
            assert not [t for t in imports if t.startswith(("runtime.view", "runtime.experiments"))], module


def test_every_command_is_in_the_one_table():
    from fsmlang.cli import COMMANDS, build_parser

    parser = build_parser()
    choices = parser._subparsers._group_actions[0].choices  # argparse keeps them here
    assert list(choices) == [name for name, _, _ in COMMANDS]
