"""The package's import structure: no import cycle inside drake_polish/, library imports at
module top, and the wings import on their own.

The graph is read from the source with ast (no module is executed): an edge A -> B for every
`import`/`from ... import` that runs when A is imported (statements at module level,
including those under a module-level if/try), and from every module to the packages that
contain what it imports (Python runs those __init__.py files first). `from P import name`
names the submodule P.name when there is one.
"""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parents[1] / "drake_polish"

# Modules whose functions may import project modules: every command module is imported to
# build the command line's parser, so each keeps its heavy imports (pydrake, torch) inside
# run(); measured: `import drake_polish.cli; build_parser()` 0.65 s this way, 2-3 s with
# them at the top.
# inference.load_feedback reads a checkpoint with torch, and the numpy inference must import
# without torch (~1.4 s; tests/feedback/test_inference.py).
LAZY_ALLOWED = ("drake_polish.commands.", "drake_polish.feedback.inference")


def module_names() -> dict[str, Path]:
    out = {}
    for path in PACKAGE.rglob("*.py"):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = path
    return out


def _module_level(tree: ast.Module):
    """Import statements executed at import time (not inside a def or class)."""
    todo = list(tree.body)
    while todo:
        node = todo.pop()
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            yield node
        elif isinstance(node, (ast.If, ast.Try, ast.With)):
            for field in ("body", "orelse", "finalbody", "handlers"):
                for child in getattr(node, field, []):
                    todo.extend(child.body if isinstance(child, ast.ExceptHandler) else [child])


def _resolve(name: str, modules, importer: str) -> list[str]:
    """name and the packages above it, those that are project modules, except the importer's
    own packages (being imported already when it runs: `from drake_polish.dmp import
    quaternion` inside drake_polish/dmp/ is no cycle)."""
    parts = name.split(".")
    own = importer.split(".")
    prefixes = [".".join(parts[:i]) for i in range(1, len(parts) + 1)]
    return [p for p in prefixes if p in modules and not (p != name and own[: len(p.split("."))] == p.split("."))]


def import_graph() -> dict[str, set[str]]:
    modules = module_names()
    graph = {}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        edges = set()
        for node in _module_level(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names]
            else:
                base = node.module or ""
                if node.level:
                    anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                    base = ".".join(anchor + ([base] if base else []))
                targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]
            for target in targets:
                edges.update(_resolve(target, modules, name))
        edges.discard(name)
        graph[name] = edges
    return graph


def find_cycle(graph: dict[str, set[str]]) -> list[str] | None:
    """One cycle of the graph as [a, b, ..., a], or None."""
    state, stack = {}, []

    def visit(node):
        state[node] = "open"
        stack.append(node)
        for nxt in sorted(graph.get(node, ())):
            if state.get(nxt) == "open":
                return stack[stack.index(nxt) :] + [nxt]
            if nxt not in state:
                found = visit(nxt)
                if found:
                    return found
        stack.pop()
        state[node] = "done"
        return None

    for node in sorted(graph):
        if node not in state:
            found = visit(node)
            if found:
                return found
    return None


def test_no_import_cycle_inside_the_package():
    graph = import_graph()
    assert (
        "drake_polish.sim.closed_loop" in graph and "drake_polish.sim.physics" in graph["drake_polish.sim.closed_loop"]
    )
    cycle = find_cycle(graph)
    assert cycle is None, "import cycle: " + " -> ".join(cycle)


def test_the_cycle_finder_finds_one():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set()}) is None


def test_project_imports_are_at_module_top():
    """Functions import no project module (except where LAZY_ALLOWED says why)."""
    modules = module_names()
    late = []
    for name, path in modules.items():
        if name.startswith(LAZY_ALLOWED):
            continue
        tree = ast.parse(path.read_text(), str(path))
        top = {id(n) for n in _module_level(tree)}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)) and id(node) not in top:
                mods = [a.name for a in node.names] if isinstance(node, ast.Import) else [node.module or ""]
                if any(m == "drake_polish" or m.startswith("drake_polish.") for m in mods):
                    late.append(f"{path.relative_to(PACKAGE.parent)}:{node.lineno}")
    assert not late, "project imports inside functions: " + ", ".join(late)


@pytest.mark.parametrize(
    "modules",
    [
        "drake_polish.sim, drake_polish.study",
        "drake_polish.sim.closed_loop, drake_polish.study.reproduce",
        "drake_polish.study.collect",
        "drake_polish.feedback.training",
        "drake_polish.bench.runner",
    ],
)
def test_wings_import_on_their_own(modules):
    proc = subprocess.run([sys.executable, "-c", f"import {modules}"], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
