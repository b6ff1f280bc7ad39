"""The package layering (issue 18): every import goes to a lower layer or within its package, and
no module imports itself through others, counting imports inside functions too."""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "src" / "livehps"
# low to high: a package may import its own modules and any package of a lower layer
LAYERS = [
    {
        "config",
        "rotations",
        "files",
        "preprocess",
        "runtime",
        "__init__",
    },  # shared helpers (and the version), below everything
    {"body"},
    {"motion"},
    {"lidar"},
    {"scene"},
    {"synth"},
    {"data"},
    {"models"},
    {"viz"},
    {"eval"},
    {"train"},
    {"capture"},
    {"demo"},
    {"cli", "__main__"},
]
LAYER = {package: level for level, packages in enumerate(LAYERS) for package in packages}


def module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def modules() -> dict[str, Path]:
    return {module_name(path): path for path in ROOT.rglob("*.py")}


def imports(path: Path, known: set[str]) -> set[str]:
    """The livehps modules ``path`` imports (anywhere in the file); ``from a import b`` counts as
    module ``a.b`` where that is a module, else ``a``."""
    found = set()
    for node in ast.walk(ast.parse(path.read_text())):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names if alias.name.startswith("livehps")}
        elif isinstance(node, ast.ImportFrom) and node.module and node.module.startswith("livehps") and not node.level:
            for alias in node.names:
                candidate = f"{node.module}.{alias.name}"
                found.add(candidate if candidate in known else node.module)
    return found


def package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else "__init__"


def test_no_import_goes_up_a_layer():
    known = modules()
    back_edges = []
    for name, path in known.items():
        for target in imports(path, set(known)):
            source_package, target_package = package(name), package(target)
            if source_package != target_package and LAYER[target_package] > LAYER[source_package]:
                back_edges.append(f"{name} -> {target}")
    assert set(LAYER) >= {package(name) for name in known}, "a package without a layer"
    assert not back_edges, back_edges


def test_no_import_cycles():
    known = modules()
    graph = {name: {t for t in imports(path, set(known)) if t in known and t != name} for name, path in known.items()}
    # a package's __init__ importing its own submodules is how packages work, not a cycle
    for name in graph:
        graph[name] = {t for t in graph[name] if not t.startswith(name + ".") and not name.startswith(t + ".")}
    cycles, state = [], {}

    def visit(node: str, stack: list[str]) -> None:
        state[node] = "open"
        for target in sorted(graph[node]):
            if state.get(target) == "open":
                cycles.append(stack[stack.index(target) :] + [target])
            elif target not in state:
                visit(target, stack + [target])
        state[node] = "done"

    for node in sorted(graph):
        if node not in state:
            visit(node, [node])
    assert not cycles, cycles
