"""The import graph of src/shapemetric: no cycles between modules or packages, imports that
point one way (cli/web -> evaluate -> jobs -> datasets/measures -> mesh/metric), torch only
where it belongs. Built from the source with ast, so lazy (function-level) imports count."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "src" / "shapemetric"

#: top-level packages by layer; a package may import only from its own layer's foundations and
#: the layers below it (the lower the number, the lower the layer)
LAYERS = {
    "errors": 0,
    "data": 0,  # the bundled example meshes
    "_lazy": 0,
    "files": 1,
    "progress": 1,
    "cores": 1,  # the caller's share of the machine: BLAS threads, a forked process
    "models": 2,  # bundled model folders and their cards
    "metric": 2,
    "mesh": 2,
    "datasets": 3,
    "measures": 3,
    "viz": 3,
    "saliency": 4,
    "matching": 4,
    "face": 4,
    "learned": 5,  # builds on matching's embeddings
    "human": 5,
    "evaluate": 6,
    "batch": 7,
    "web": 8,
    "cli": 9,
    "__main__": 10,
}


def _modules() -> dict[str, Path]:
    modules = {}
    for path in ROOT.rglob("*.py"):
        parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        modules[".".join(parts)] = path
    return modules


def _resolve(name: str, modules) -> str | None:
    while name and name not in modules:
        name = name.rpartition(".")[0]
    return name or None


def import_graph() -> tuple[dict[str, set[str]], dict[str, set[str]]]:
    """(module -> modules of shapemetric it imports, module -> external top-level packages it
    imports at module level)."""
    modules = _modules()
    edges = {m: set() for m in modules}
    external = {m: set() for m in modules}
    for module, path in modules.items():
        tree = ast.parse(path.read_text())
        package = module.split(".") if path.name == "__init__.py" else module.split(".")[:-1]
        top_level = {id(node) for node in tree.body}
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                names = [(alias.name, None) for alias in node.names]
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[: len(package) - node.level + 1]
                    source = ".".join(base + ([node.module] if node.module else []))
                else:
                    source = node.module or ""
                names = [(source, alias.name) for alias in node.names]
            else:
                continue
            for source, member in names:
                if not source.startswith("shapemetric"):
                    if id(node) in top_level:
                        external[module].add(source.split(".")[0])
                    continue
                candidate = f"{source}.{member}" if member else source
                target = candidate if candidate in modules else _resolve(source, modules)
                if target and target != module:
                    edges[module].add(target)
    return edges, external


def _cycles(edges: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components of more than one node (Tarjan)."""
    index, low, stack, on_stack, found = {}, {}, [], set(), []
    counter = [0]

    def visit(v):
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on_stack.add(v)
        for w in sorted(edges.get(v, ())):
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
                found.append(sorted(component))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return found


def _package(module: str) -> str:
    parts = module.split(".")
    return parts[1] if len(parts) > 1 else ""


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_module_is_in_an_import_cycle():
    edges, _ = import_graph()
    assert len(edges) > 50  # the whole package was read
    assert _cycles(edges) == []


def test_no_package_is_in_an_import_cycle():
    edges, _ = import_graph()
    packages: dict[str, set[str]] = {}
    for module, targets in edges.items():
        for target in targets:
            a, b = _package(module), _package(target)
            if a and b and a != b:
                packages.setdefault(a, set()).add(b)
    assert _cycles(packages) == []


def test_imports_point_one_way():
    edges, _ = import_graph()
    wrong = []
    for module, targets in edges.items():
        a = _package(module)
        if not a:
            continue
        for target in targets:
            b = _package(target)
            if b and b != a and LAYERS[b] >= LAYERS[a]:
                wrong.append(f"{module} -> {target}")
    assert wrong == []


def test_every_package_has_a_layer():
    modules = _modules()
    assert {_package(m) for m in modules if _package(m)} <= set(LAYERS)


@pytest.mark.parametrize("heavy", ["torch"])
def test_torch_is_imported_at_module_level_only_in_learned_and_human(heavy):
    _, external = import_graph()
    users = sorted(m for m, names in external.items() if heavy in names)
    assert users and all(_package(m) in ("learned", "human") for m in users), users


def test_verbs_never_import_each_other():
    edges, _ = import_graph()
    verbs = {m for m in edges if m.startswith("shapemetric.cli.") and "._" not in m}
    crossing = [(m, t) for m in verbs for t in edges[m] if t in verbs]
    assert crossing == []


@pytest.mark.parametrize(
    "package",
    ["shapemetric", "shapemetric.measures", "shapemetric.evaluate", "shapemetric.datasets"],
)
def test_every_lazy_name_resolves_to_its_definition(package):
    import importlib

    module = importlib.import_module(package)
    assert sorted(module.__all__) == sorted(module._NAMES) and module.__all__
    for name in module.__all__:
        value = getattr(module, name)
        assert getattr(value, "__name__", name) == name
    with pytest.raises(AttributeError, match="no attribute"):
        module.not_a_name  # noqa: B018


def test_a_light_module_does_not_import_its_heavy_siblings():
    import subprocess
    import sys

    code = (
        "import sys; import shapemetric.measures.gini; "
        "print('scipy.stats' in sys.modules, 'shapemetric.measures.maps' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.split() == ["False", "False"]


#: lines a library module may hold at most: a longer one holds more than one idea
MODULE_LINES = 800


def test_no_library_module_is_longer_than_the_limit():
    long = {
        str(path.relative_to(ROOT)): n
        for path in ROOT.rglob("*.py")
        if (n := len(path.read_text(encoding="utf-8").splitlines())) > MODULE_LINES
    }
    assert not long, f"modules over {MODULE_LINES} lines (split them by concern): {long}"
