"""The package's shape: layers that import only downwards, no import circles, short files and
functions. Read from the source with ``ast`` (every import counts: module level, inside
functions and under ``TYPE_CHECKING``), so it needs neither Drake nor an import.

Run as a script to print each module's layer and what it imports.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PACKAGE = SRC / "hydroilqr"

#: Bottom first; a module may import from its own layer and the layers before it.
LAYERS: tuple[tuple[str, ...], ...] = (
    ("hydroilqr.core",),
    ("hydroilqr.storage",),
    ("hydroilqr.model",),
    ("hydroilqr.costs",),
    ("hydroilqr.problem",),
    ("hydroilqr.parallel",),
    ("hydroilqr.derivatives",),
    ("hydroilqr.ilqr",),
    ("hydroilqr.control",),
    ("hydroilqr.models",),
    ("hydroilqr.tasks",),
    ("hydroilqr.viz",),
    ("hydroilqr.cli",),
    ("hydroilqr", "hydroilqr._legacy"),  # the public API on top
)
MAX_FILE_LINES = 500
MAX_FUNCTION_LINES = 80


def module_name(path: Path) -> str:
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


def modules() -> dict[str, Path]:
    return {module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


def layer_of(module: str) -> int:
    best, depth = None, -1
    for index, prefixes in enumerate(LAYERS):
        for prefix in prefixes:
            if (module == prefix or module.startswith(prefix + ".")) and len(prefix) > depth:
                best, depth = index, len(prefix)
    if best is None:
        raise AssertionError(f"{module} belongs to no layer: add it to LAYERS")
    return best


def imports_of(module: str, path: Path, known: set[str]) -> set[str]:
    """The hydroilqr modules ``module`` imports (a name imported from a package counts as the
    submodule when there is one)."""
    is_package = path.name == "__init__.py"
    out: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = module.split(".")
                base = base[: len(base) - node.level + (1 if is_package else 0)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            targets = [source] + [f"{source}.{a.name}" for a in node.names]
        else:
            continue
        for target in targets:
            if target.split(".")[0] != "hydroilqr":
                continue
            while target not in known and "." in target:
                target = target.rsplit(".", 1)[0]
            if target in known and target != module:
                out.add(target)
    return out


def graph() -> dict[str, set[str]]:
    found = modules()
    known = set(found)
    return {m: imports_of(m, p, known) for m, p in found.items()}


def _parents(module: str) -> set[str]:
    parts = module.split(".")
    return {".".join(parts[:i]) for i in range(1, len(parts))}


def test_every_module_has_a_layer():
    for module in modules():
        layer_of(module)


def test_no_import_points_up_a_layer():
    upward = []
    for module, targets in graph().items():
        for target in targets:
            # Importing a submodule runs its package's __init__, which is the package's own
            # business: a package may re-export what its own modules define.
            if target in _parents(module) and layer_of(target) == layer_of(module):
                continue
            if layer_of(target) > layer_of(module):
                upward.append(f"{module} -> {target}")
    assert not upward, "imports that point up a layer: " + "; ".join(sorted(upward))


def _cycle(edges: dict[str, set[str]]) -> list[str] | None:
    """One import circle of ``edges`` (a list of modules, first = last), or None."""
    colour: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> list[str] | None:
        colour[node] = 1
        stack.append(node)
        for nxt in sorted(edges.get(node, ())):
            if colour.get(nxt) == 1:
                return [*stack[stack.index(nxt):], nxt]
            if nxt not in colour and (found := visit(nxt)) is not None:
                return found
        stack.pop()
        colour[node] = 2
        return None

    for node in sorted(edges):
        if node not in colour and (found := visit(node)) is not None:
            return found
    return None


def test_no_import_circles():
    edges = graph()
    # A package's __init__ importing its own submodules is not a circle with them.
    for module, targets in edges.items():
        edges[module] = {t for t in targets if module not in _parents(t)}
    circle = _cycle(edges)
    assert circle is None, "import circle: " + " -> ".join(circle)


def test_cycle_finder_finds_a_circle():
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": {"a"}}) == ["a", "b", "c", "a"]
    assert _cycle({"a": {"b"}, "b": {"c"}, "c": set()}) is None


def _generated(path: Path) -> bool:
    return path.suffix != ".py"


@pytest.mark.parametrize("path", sorted(PACKAGE.rglob("*.py")), ids=lambda p: module_name(p))
def test_file_and_function_sizes(path: Path):
    text = path.read_text(encoding="utf-8")
    lines = text.count("\n")
    assert lines <= MAX_FILE_LINES, f"{path.name} has {lines} lines (at most {MAX_FILE_LINES})"
    long = []
    for node in ast.walk(ast.parse(text)):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
            length = node.end_lineno - node.lineno + 1
            if length > MAX_FUNCTION_LINES:
                long.append(f"{node.name} ({length} lines, line {node.lineno})")
    assert not long, f"{path.name}: functions over {MAX_FUNCTION_LINES} lines: {', '.join(long)}"


if __name__ == "__main__":
    for module, targets in sorted(graph().items(), key=lambda kv: (layer_of(kv[0]), kv[0])):
        print(f"{layer_of(module):2d} {module}: {', '.join(sorted(targets)) or '-'}")
    sys.exit(0)
