"""The package's layers: each imports only from the ones before it, with no import cycle.

Every import statement counts, those inside functions included (they run as surely as
top-level ones, only later), and so do the lazy re-exports of a package's ``__init__``
(its ``_EXPORTS`` table). The graph is read from the source with ``ast``, so a test
breaks the moment a module is written against the layers, whether or not any test runs
that import.
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest
from conftest import parsed_source

PACKAGE = Path(__file__).resolve().parents[1] / "misalign"

# In order: a module may import its own layer (acyclically) and those before it.
LAYERS = (
    "misalign",
    "util",
    "settings",
    "wrist",
    "d2",
    "trajectory",
    "plant",
    "levels",
    "runs",
    "batch",
    "viewer",
    "cli",
)
# The commands' stable names (python -m misalign.study|view|fit|design) are the cli layer.
COMMAND_MODULES = {"misalign.study", "misalign.view", "misalign.fit", "misalign.design"}


def _modules(root: Path = PACKAGE) -> dict[str, Path]:
    modules = {}
    for path in sorted(root.rglob("*.py")):
        parts = list(path.relative_to(root.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _exports(tree: ast.Module) -> dict[str, str]:
    for node in tree.body:
        if (
            isinstance(node, ast.Assign)
            and len(node.targets) == 1
            and isinstance(node.targets[0], ast.Name)
            and node.targets[0].id == "_EXPORTS"
        ):
            return ast.literal_eval(node.value)
    return {}


def import_graph(root: Path = PACKAGE) -> dict[str, set[str]]:
    """Module -> the misalign modules it imports anywhere in its source."""
    modules = _modules(root)
    trees = {name: parsed_source(path)[1] for name, path in modules.items()}
    exports = {name: _exports(tree) for name, tree in trees.items()}
    graph: dict[str, set[str]] = {}
    for name, tree in trees.items():
        is_package = modules[name].name == "__init__.py"
        package = name if is_package else name.rpartition(".")[0]
        edges = set()
        for node in ast.walk(tree):
            targets: list[tuple[str, list[str]]] = []
            if isinstance(node, ast.Import):
                targets = [(alias.name, []) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package.split(".")[: len(package.split(".")) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                targets = [(source, [alias.name for alias in node.names])]
            for source, names in targets:
                if not source.split(".")[0] == "misalign":
                    continue
                # "import a.b.c" runs a, a.b and a.b.c; their lazy __init__s import nothing.
                resolved = {source} if not names and source in modules else set()
                for imported in names:
                    if f"{source}.{imported}" in modules:
                        resolved.add(f"{source}.{imported}")
                    elif imported in exports.get(source, {}):
                        resolved.add(f"{source}.{exports[source][imported]}")
                    else:
                        resolved.add(source)
                edges |= {target for target in resolved if target in modules}
        for exported_module in set(exports[name].values()):
            edges.add(f"{name}.{exported_module}")
        edges.discard(name)
        graph[name] = edges
    return graph


def layer_of(module: str) -> int:
    if module in COMMAND_MODULES:
        return LAYERS.index("cli")
    parts = module.split(".")
    if len(parts) == 1:
        return 0
    if parts[1] in ("models", "studies"):
        return 0
    if parts[1] not in LAYERS:
        raise AssertionError(f"{module} is in no layer: put it in one of {LAYERS[1:]}")
    return LAYERS.index(parts[1])


def layer_violations(graph: dict[str, set[str]]) -> list[str]:
    return sorted(
        f"{module} ({LAYERS[layer_of(module)]}) imports {target} ({LAYERS[layer_of(target)]})"
        for module, targets in graph.items()
        for target in targets
        if layer_of(target) > layer_of(module)
    )


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Every strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(node: str) -> None:
        index[node] = low[node] = len(index)
        stack.append(node)
        on_stack.add(node)
        for target in sorted(graph.get(node, ())):
            if target not in index:
                visit(target)
                low[node] = min(low[node], low[target])
            elif target in on_stack:
                low[node] = min(low[node], index[target])
        if low[node] == index[node]:
            component = []
            while True:
                member = stack.pop()
                on_stack.discard(member)
                component.append(member)
                if member == node:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for node in sorted(graph):
        if node not in index:
            visit(node)
    return found


def test_every_module_belongs_to_a_layer():
    for module in _modules():
        layer_of(module)


@pytest.fixture(scope="module")
def package_graph():
    """The package's import graph, read once for the two checks on it (parsing every
    module is most of their time)."""
    return import_graph()


def test_layers_import_only_from_earlier_layers(package_graph):
    violations = layer_violations(package_graph)
    assert not violations, "\n".join(violations)


def test_no_import_cycle_function_level_imports_included(package_graph):
    found = cycles(package_graph)
    assert not found, "\n".join(" <-> ".join(component) for component in found)


def test_the_check_sees_function_level_imports_and_lazy_exports(tmp_path):
    """The checker itself: a cycle closed only by an import inside a function, and an
    upward import only through a package's lazy table, are both caught."""
    root = tmp_path / "misalign"
    for package in ("settings", "plant"):
        (root / package).mkdir(parents=True)
    (root / "__init__.py").write_text("")
    (root / "settings" / "__init__.py").write_text('_EXPORTS = {"S": "_a"}\n')
    (root / "settings" / "_a.py").write_text("def f():\n    from misalign.settings._b import g\n")
    (root / "settings" / "_b.py").write_text(
        "from misalign.settings import S\n\ndef g():\n    from misalign.plant import P\n"
    )
    (root / "plant" / "__init__.py").write_text('_EXPORTS = {"P": "_p"}\n')
    (root / "plant" / "_p.py").write_text("")
    graph = import_graph(root)
    assert cycles(graph) == [["misalign.settings._a", "misalign.settings._b"]]
    assert layer_violations(graph) == [
        "misalign.settings._b (settings) imports misalign.plant._p (plant)"
    ]


@pytest.mark.parametrize(
    "package", [name for name, path in _modules().items() if path.name == "__init__.py"]
)
def test_every_public_name_of_a_package_resolves(package):
    module = importlib.import_module(package)
    for name in getattr(module, "__all__", ()):
        assert getattr(module, name) is not None or name.isupper(), (package, name)
