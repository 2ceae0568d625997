"""The package's import structure: the layers in order (no module imports one of a layer
above its own), no import cycle inside drake_polish/, library imports at module top, and the
wings import on their own.

The graph is read from the source with ast (no module is executed): an edge A -> B for every
`import`/`from ... import` that runs when A is imported (statements at module level,
including those under a module-level if/try), and from every module to the packages that
contain what it imports (Python runs those __init__.py files first). `from P import name`
names the submodule P.name when there is one. The layer order reads every import, those
inside functions included, and the module names given as strings (importlib's, bench's
need()).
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

# The layers, lowest first: a module may import its own layer and those below it. The base:
# the package (its version) and errors (stdlib only) <- fileio (numpy) <- scenario (the
# configurations, on pydrake's yaml). Then the numpy DMP <- the data formats (episodes,
# demonstrations, the training target, RTDE) <- the feedback models (torch) <- the simulator
# (Drake) <- the study (collection, reproduction, report) <- the benchmarks (they measure
# the study's collection too) <- the commands <- the command line.
LAYERS = (
    ("drake_polish", "drake_polish.errors"),
    ("drake_polish.fileio",),
    ("drake_polish.scenario",),
    ("drake_polish.dmp",),
    ("drake_polish.data",),
    ("drake_polish.feedback",),
    ("drake_polish.sim",),
    ("drake_polish.study",),
    ("drake_polish.bench",),
    ("drake_polish.commands",),
    ("drake_polish.cli",),
)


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


def _package_of(name: str, path: Path) -> str:
    return name if path.name == "__init__.py" else name.rpartition(".")[0]


def _targets(node, package: str, modules) -> list[str]:
    """The module names an import statement in `package` names."""
    if isinstance(node, ast.Import):
        return [a.name for a in node.names]
    base = node.module or ""
    if node.level:
        anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
        base = ".".join(anchor + ([base] if base else []))
    return [f"{base}.{a.name}" if f"{base}.{a.name}" in modules else base for a in node.names]


def import_graph() -> dict[str, set[str]]:
    modules = module_names()
    graph = {}
    for name, path in modules.items():
        package = _package_of(name, path)
        edges = set()
        for node in _module_level(ast.parse(path.read_text(), str(path))):
            for target in _targets(node, package, modules):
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


def layer_of(name: str, layers=LAYERS) -> int:
    """The index in `layers` of the longest prefix of the module name (the package itself,
    "drake_polish", only by its own name)."""
    best, length = None, -1
    for i, prefixes in enumerate(layers):
        for prefix in prefixes:
            matches = name == prefix or (name.startswith(prefix + ".") and "." in prefix)
            if matches and len(prefix) > length:
                best, length = i, len(prefix)
    if best is None:
        raise KeyError(f"{name} is in no layer of tests/test_imports.py's LAYERS")
    return best


def every_import() -> list[tuple[str, str, int]]:
    """(importer, imported, line) for every project import anywhere in a module: statements
    (module level and inside functions) and module names passed as string constants."""
    modules = module_names()
    out = set()
    for name, path in modules.items():
        package = _package_of(name, path)
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                targets = _targets(node, package, modules)
            elif isinstance(node, ast.Call):
                targets = [a.value for a in node.args if isinstance(a, ast.Constant) and a.value in modules]
            else:
                continue
            out.update((name, t, node.lineno) for t in targets if t == "drake_polish" or t.startswith("drake_polish."))
    return sorted(out)


def upward_imports(imports, layers=LAYERS) -> list[str]:
    """The imports from a layer to one above it, as "importer:line imports module (layers)"."""
    names = [" / ".join(p.removeprefix("drake_polish.") for p in prefixes) for prefixes in layers]
    bad = []
    for importer, imported, line in imports:
        a, b = layer_of(importer, layers), layer_of(imported, layers)
        if b > a:
            bad.append(f"{importer}:{line} ({names[a]}) imports {imported} ({names[b]}, above it)")
    return sorted(bad)


def test_imports_follow_the_layer_order():
    imports = every_import()
    assert ("drake_polish.bench.groups.plant", "drake_polish.sim.press") in {(a, b) for a, b, _ in imports}  # need()
    for name in module_names():
        layer_of(name)  # every module has its layer
    bad = upward_imports(imports)
    order = " <- ".join(" / ".join(p.removeprefix("drake_polish.") for p in prefixes) for prefixes in LAYERS)
    assert not bad, f"imports against the layer order ({order}):\n  " + "\n  ".join(bad)


def test_the_layer_check_finds_an_upward_import():
    layers = (("drake_polish",), ("drake_polish.dmp",), ("drake_polish.sim",), ("drake_polish.sim.systems",))
    assert layer_of("drake_polish.sim.systems.x", layers) == 3 and layer_of("drake_polish.sim.x", layers) == 2
    imports = [
        ("drake_polish.sim.x", "drake_polish.dmp.y", 3),
        ("drake_polish.sim.x", "drake_polish.sim.z", 4),
        ("drake_polish.dmp.y", "drake_polish.sim.x", 5),
    ]
    assert upward_imports(imports, layers) == ["drake_polish.dmp.y:5 (dmp) imports drake_polish.sim.x (sim, above it)"]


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
