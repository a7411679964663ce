"""The package's layers import downwards only, and no modules import each other in a circle.

Every module of the package is placed in one layer below (a new module must be placed
to pass); an import, at module level or inside a function, may reach the same layer or
a lower one, never a higher one; and the import graph as a whole has no cycle.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

import filament

PACKAGE = Path(filament.__file__).resolve().parent

#: bottom to top; a name ending in ".*" takes the package and everything in it
LAYERS = [
    ("base", ["filament.version", "filament.errors", "filament.laws", "filament.grid",
              "filament.analytic", "filament.centreline_file", "filament.kernels.*",
              "filament.regrid", "filament.fastsum"]),
    ("scene", ["filament.bundled", "filament.scene", "filament.flows"]),
    ("writers", ["filament.output.*", "filament.runs", "filament.progress"]),
    ("models", ["filament.reduced.*", "filament.engine", "filament.multi", "filament.simulation"]),
    ("runs", ["filament.runner", "filament.convert", "filament.warmup"]),
    ("studies", ["filament.studies.*", "filament.benchmarks.*"]),
    ("commands", ["filament.cli", "filament.bench", "filament"]),
]


def module_name(path: Path) -> str:
    parts = list(path.relative_to(PACKAGE.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


MODULES = {module_name(p): p for p in PACKAGE.rglob("*.py")
           if not {"scenarios", "viz", "__pycache__"} & set(p.relative_to(PACKAGE).parts)}


def layer_of(module: str) -> int | None:
    for k, (_, members) in enumerate(LAYERS):
        for m in members:
            if module == m or (m.endswith(".*") and (module == m[:-2] or module.startswith(m[:-1]))):
                return k
    return None


def imports(path: Path) -> set[str]:
    """The package's modules that ``path`` imports (``from .x import y`` counts as the
    module ``x.y`` where that is a module, else ``x``)."""
    package = ["filament"] + list(path.relative_to(PACKAGE).parent.parts)
    if path.name == "__init__.py":
        package = ["filament"] + list(path.relative_to(PACKAGE).parent.parts)
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.ImportFrom):
            base = package[:len(package) - node.level + 1] if node.level else []
            mod = ".".join(base + ([node.module] if node.module else []))
            for a in node.names:
                full = f"{mod}.{a.name}"
                found.add(full if full in MODULES else mod)
        elif isinstance(node, ast.Import):
            found.update(a.name for a in node.names)
    return {m for m in found if m in MODULES and m != module_name(path)}


GRAPH = {m: imports(p) for m, p in MODULES.items()}


def test_every_module_is_in_a_layer():
    missing = sorted(m for m in MODULES if layer_of(m) is None)
    assert not missing, f"place these modules in a layer of tests/test_layers.py: {missing}"


@pytest.mark.parametrize("module", sorted(MODULES))
def test_imports_reach_no_higher_layer(module):
    own = layer_of(module)
    upward = sorted(m for m in GRAPH[module] if (layer_of(m) or 0) > (own or 0))
    assert not upward, f"{module} ({LAYERS[own][0]}) imports {upward}"


def find_cycle(graph: dict[str, set[str]]) -> list[str]:
    """One cycle of ``graph`` as a list of modules (empty: none)."""
    state: dict[str, int] = {}
    stack: list[str] = []

    def visit(m):
        state[m] = 1
        stack.append(m)
        for n in sorted(graph.get(m, ())):
            if state.get(n) == 1:
                return stack[stack.index(n):] + [n]
            if n not in state:
                found = visit(n)
                if found:
                    return found
        stack.pop()
        state[m] = 2
        return []

    for m in sorted(graph):
        if m not in state:
            found = visit(m)
            if found:
                return found
    return []


def test_no_import_circle():
    cycle = find_cycle(GRAPH)
    assert not cycle, " -> ".join(cycle)


def test_the_cycle_finder_finds_a_circle():
    assert find_cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert find_cycle({"a": {"b"}, "b": set(), "c": {"a", "b"}}) == []


def test_the_import_check_resolves_relative_imports():
    found = imports(PACKAGE / "kernels" / "skein.py")
    assert {"filament.laws", "filament.kernels.layout"} <= found
    assert "filament.scene" in imports(PACKAGE / "reduced" / "cases.py")
    assert "filament.kernels.cache" in imports(PACKAGE / "kernels" / "__init__.py")


def test_the_version_is_the_distributions():
    import tomllib

    meta = tomllib.loads((PACKAGE.parent / "pyproject.toml").read_text())
    assert meta["project"]["version"] == filament.__version__
