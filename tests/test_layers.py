"""The package's layers point one way, and no module imports itself back through others.

Every module of ``alliance`` is parsed (not imported) with :mod:`ast`; every import counts, at module level
and inside functions, ``import x`` and ``from x import y`` alike, relative ones resolved. The layers, lowest
first: ``alliance.optim`` < ``alliance.walk`` < ``alliance.harness`` < ``alliance.cli``
(``alliance.integrations``, the optimizers in other libraries' protocols, sits on ``alliance.optim`` beside
``alliance.walk``). A module may import its own subpackage and lower layers; ``alliance.errors`` and the
top-level ``alliance`` by anyone, and the top level itself only ``alliance.optim``.
"""

from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "alliance"

#: Each subpackage's layer: a module may import only its own subpackage and those of lower layers.
LAYERS = {"alliance.optim": 0, "alliance.integrations": 1, "alliance.walk": 1, "alliance.harness": 2, "alliance.cli": 3}
#: The command's entry point (``alliance`` and ``python -m alliance``), the one module above the command line.
ENTRY = "alliance.__main__"
#: Importable from every layer (the top level imports only the optimizers and the errors).
SHARED = {"alliance", "alliance.errors"}


def module_name(path: Path) -> str:
    parts = path.relative_to(ROOT.parent).with_suffix("").parts
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def imports(name: str) -> set[str]:
    """The modules of ``alliance`` that module ``name`` imports, anywhere in it.

    ``from package import name`` counts as importing ``package.name`` when that is a module, else ``package``.
    """
    path = MODULES[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"), str(path))):
        if isinstance(node, ast.Import):
            found.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = package.split(".")
                base = base[: len(base) - (node.level - 1)]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            for alias in node.names:
                found.add(f"{source}.{alias.name}" if f"{source}.{alias.name}" in MODULES else source)
    return {m for m in found if m == "alliance" or m.startswith("alliance.")}


GRAPH = {name: imports(name) for name in MODULES}


def layer_of(name: str) -> str | None:
    return next((package for package in LAYERS if name == package or name.startswith(package + ".")), None)


def allowed(importer: str, imported: str) -> bool:
    if importer == ENTRY:
        return imported in SHARED or layer_of(imported) == "alliance.cli"
    if importer == "alliance":
        return imported in SHARED or layer_of(imported) == "alliance.optim"
    if imported in SHARED:
        return True
    mine, theirs = layer_of(importer), layer_of(imported)
    if mine is None or theirs is None:  # a module beside the subpackages (alliance.errors) imports none of them
        return False
    return mine == theirs or LAYERS[theirs] < LAYERS[mine]


def test_every_subpackage_has_a_layer():
    assert {layer_of(name) for name in MODULES} - {None} == set(LAYERS)
    assert {name for name in MODULES if layer_of(name) is None} == SHARED | {ENTRY}


def test_no_layer_imports_a_higher_one():
    wrong = sorted(f"{a} imports {b}" for a, targets in GRAPH.items() for b in targets if not allowed(a, b))
    assert not wrong, "imports against the layers optim < walk < harness < cli:\n" + "\n".join(wrong)


def test_the_check_sees_imports_inside_functions_and_relative_ones(tmp_path, monkeypatch):
    tree = ast.parse("def f():\n    from ..harness import executors\n    import alliance.cli\n")
    names = [n for n in ast.walk(tree) if isinstance(n, ast.Import | ast.ImportFrom)]
    assert len(names) == 2  # ast.walk reaches into function bodies, which the checks rely on
    monkeypatch.setitem(MODULES, "alliance.walk.fake", tmp_path / "fake.py")
    (tmp_path / "fake.py").write_text(ast.unparse(tree))
    found = imports("alliance.walk.fake")
    assert found == {"alliance.harness.executors", "alliance.cli"}
    assert not any(allowed("alliance.walk.fake", m) for m in found)


def cycles(graph: dict[str, set[str]]) -> list[set[str]]:
    """The strongly connected components of more than one module (Tarjan's algorithm), and self-imports."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[set[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph.get(v, ()):
            if w not in graph:
                continue
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = set()
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.add(w)
                if w == v:
                    break
            if len(component) > 1 or v in graph.get(v, ()):
                found.append(component)

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return found


def test_cycles_finds_a_cycle_and_only_that():
    assert cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [{"a", "b", "c"}]
    assert cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_cycle_between_modules():
    found = [sorted(c) for c in cycles(GRAPH)]
    assert not found, f"import cycles (each a set of modules that import each other, directly or not): {found}"
