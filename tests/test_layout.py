"""The package keeps the shape docs/layout.md draws: one-way layers, modules with one stated job.

The import graph is read from the source (every import, including those under TYPE_CHECKING
and inside functions), so a circle that only the type checker sees still fails here.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

PACKAGE = Path(__file__).resolve().parent.parent / "ftpgcs"
MAX_MODULE_LINES = 900

# Bottom (0) to top: a module may import its own layer or any below it, never one above.
# Prefixes match whole dotted components; the longest prefix wins.
LAYERS: dict[str, int] = {
    "ftpgcs.errors": 0,
    "ftpgcs.items": 0,
    "ftpgcs.console": 0,
    "ftpgcs.planning": 1,
    "ftpgcs.geodesy": 1,
    "ftpgcs.terrain": 1,
    "ftpgcs.autopilots": 2,
    "ftpgcs.fence": 2,
    "ftpgcs.scenario": 2,
    "ftpgcs.mission": 3,
    "ftpgcs.validation": 3,
    "ftpgcs.limits": 3,
    "ftpgcs.formats": 4,
    "ftpgcs.link": 5,
    "ftpgcs.telemetry": 6,
    "ftpgcs.sim": 6,
    "ftpgcs.web": 6,  # the web map: a view beside the telemetry it is fed from
    "ftpgcs.demo": 7,
    "ftpgcs.bench": 7,
    "ftpgcs.cli": 8,
    "ftpgcs.__main__": 8,
    "ftpgcs": 8,  # the package's own re-exports sit on top of what they re-export
}


def _modules() -> dict[str, Path]:
    found = {}
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        found[".".join(parts)] = path
    return found


MODULES = _modules()


def _imports(name: str, path: Path) -> set[str]:
    """The ftpgcs modules ``name`` imports, resolved to modules that exist."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    targets: list[str] = []
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets += [alias.name for alias in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            targets += [base, *(f"{base}.{alias.name}" for alias in node.names)]
    found = set()
    for target in targets:
        while target and target not in MODULES:
            target = target.rpartition(".")[0]
        # A package's own submodules importing the package (its __init__) is re-export, not
        # a dependency of the package on them; skip self and ancestors.
        if target and target != name and not name.startswith(target + "."):
            found.add(target)
    return found


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(module: str) -> int:
    parts = module.split(".")
    for cut in range(len(parts), 0, -1):
        prefix = ".".join(parts[:cut])
        if prefix in LAYERS:
            return LAYERS[prefix]
    raise AssertionError(f"{module} is in no layer of tests/test_layout.py: add it")


def _circles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan's algorithm)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    circles: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for nxt in sorted(GRAPH[node]):
            if nxt not in index:
                visit(nxt)
                low[node] = min(low[node], low[nxt])
            elif nxt in on_stack:
                low[node] = min(low[node], index[nxt])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for node in sorted(GRAPH):
        if node not in index:
            visit(node)
    return circles


def test_the_graph_is_read_from_real_imports() -> None:
    # Guards the reader itself: a graph with no edges would pass every test below.
    assert "ftpgcs.planning.problem" in GRAPH["ftpgcs.planning.solve"]
    assert "ftpgcs.errors" in GRAPH["ftpgcs.geodesy"]


def test_no_import_circle() -> None:
    assert _circles() == []


def test_no_import_runs_up_the_layers() -> None:
    upward = [
        f"{module} (layer {_layer(module)}) imports {target} (layer {_layer(target)})"
        for module, targets in GRAPH.items()
        for target in sorted(targets)
        if _layer(target) > _layer(module)
    ]
    assert upward == []


def test_the_planning_core_is_pure() -> None:
    # docs/layout.md: no files, no network, no pyproj, no pymavlink in ftpgcs/planning/.
    banned = ("pyproj", "pymavlink", "mavsdk", "socket", "matplotlib")
    offenders = []
    for name, path in MODULES.items():
        if not name.startswith("ftpgcs.planning"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            mods = []
            if isinstance(node, ast.Import):
                mods = [alias.name for alias in node.names]
            elif isinstance(node, ast.ImportFrom) and node.module:
                mods = [node.module]
            offenders += [f"{name}: {m}" for m in mods if m.split(".")[0] in banned]
    assert offenders == []


@pytest.mark.parametrize("name", sorted(MODULES))
def test_each_module_is_short_and_says_its_job(name: str) -> None:
    source = MODULES[name].read_text(encoding="utf-8")
    lines = source.count("\n")
    assert lines <= MAX_MODULE_LINES, f"{name}: {lines} lines"
    doc = ast.get_docstring(ast.parse(source))
    assert doc, f"{name} opens with no docstring"
    first = doc.strip().splitlines()[0]
    assert len(first.split()) >= 3, f"{name}: docstring's first line says no job: {first!r}"
