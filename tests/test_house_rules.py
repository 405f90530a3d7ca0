"""House rules of the package, read from its source with ``ast``: sizes and import layers.

* No module of ``psp_opt`` over :data:`MAX_MODULE_LINES` lines, no function or method over
  :data:`MAX_FUNCTION_LINES` (from ``def`` to its last line), except the files another
  engineer is still splitting (:data:`SPLITTING`).
* No import cycle between ``psp_opt`` modules, counting every import of a module, at its top
  or inside a function (``if TYPE_CHECKING:`` blocks aside, they never run), and every string
  that names a ``psp_opt`` module (a dynamic import, ``importlib.import_module(name)``).
* Imports never run up the layers (:data:`LAYERS`): the model, terrain, planning and control
  never import the figures, the simulation, campaigns, the demo or the CLI.
"""

from __future__ import annotations

import ast
from functools import cache
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGE = ROOT / "psp_opt"

MAX_MODULE_LINES = 500
MAX_FUNCTION_LINES = 80

SPLITTING: tuple[str, ...] = ()
"""Files (or folders, ending in ``/``) being split in other issues: exempt from the sizes."""

LAYERS = {
    "errors": 0,
    "validation": 0,
    "files": 0,
    "lazy": 0,
    "sizes": 0,
    "robot": 0,
    "model": 1,
    "terrain": 2,
    "limits": 3,
    "plan_validation": 3,
    "plan": 3,
    "planning": 4,
    "control": 5,
    "optim": 5,
    "sim": 6,
    "viz": 6,
    "campaign": 7,
    "demo": 8,
    "cli": 9,
}
"""Rank of each top-level module or subpackage: an import may go to the same rank or lower.

``psp_opt/__init__.py``, the package's facade, is not ranked: it imports whatever it
re-exports.
"""

LOWER = ("model", "terrain", "planning", "control")
HIGHER = ("viz", "cli", "sim", "campaign", "demo")

LAYER_EXCEPTIONS: dict[tuple[str, str], str] = {}
"""``(importer, imported)`` module pairs allowed to run up the layers, each with the file's
owner who is to remove it (none today)."""


def _rel(path: Path) -> str:
    return path.relative_to(ROOT).as_posix()


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts.pop()
    return ".".join(parts)


@cache
def _modules() -> dict[str, Path]:
    return {_module_name(p): p for p in sorted(PACKAGE.rglob("*.py"))}


@cache
def _tree(path: Path) -> ast.Module:
    return ast.parse(path.read_text(encoding="utf-8"), filename=str(path))


def _is_type_checking(node: ast.If) -> bool:
    t = node.test
    return (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING") or (
        isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"
    )


def _import_nodes(node: ast.AST):
    """Every import statement under ``node``, skipping ``if TYPE_CHECKING:`` bodies."""
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and _is_type_checking(child):
            for other in child.orelse:
                yield from _import_nodes(other)
            continue
        if isinstance(child, ast.Import | ast.ImportFrom):
            yield child
        yield from _import_nodes(child)


def _owning_module(name: str) -> str | None:
    """The longest prefix of a dotted name that is a ``psp_opt`` module."""
    mods = _modules()
    while name:
        if name in mods:
            return name
        name = name.rpartition(".")[0]
    return None


@cache
def _imports(name: str) -> tuple[tuple[str, int], ...]:
    """``(module, line)`` of every ``psp_opt`` module that module ``name`` imports."""
    path = _modules()[name]
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out = []
    for node in _import_nodes(_tree(path)):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        else:
            if node.level:
                base = package.split(".")[: len(package.split(".")) - node.level + 1]
                source = ".".join(base + ([node.module] if node.module else []))
            else:
                source = node.module or ""
            # ``from pkg import submodule`` imports the submodule; other names come from pkg
            targets = [
                f"{source}.{a.name}" if f"{source}.{a.name}" in _modules() else source
                for a in node.names
            ]
        out += [(t, node.lineno) for t in targets]
    # a dynamic import names its module in a string (``importlib.import_module(name)``)
    for node in ast.walk(_tree(path)):
        if isinstance(node, ast.Constant) and node.value in _modules():
            out.append((node.value, node.lineno))
    deps = []
    for t, line in out:
        if t == "psp_opt" or t.startswith("psp_opt."):
            m = _owning_module(t)
            if m is not None and m != name:
                deps.append((m, line))
    return tuple(dict.fromkeys(deps))


def _layer(name: str) -> str | None:
    parts = name.split(".")
    return parts[1] if len(parts) > 1 else None


def _exempt(rel: str) -> bool:
    return any(rel == s or (s.endswith("/") and rel.startswith(s)) for s in SPLITTING)


def size_violations() -> list[str]:
    """``file:line what`` of every module or function over the limits, exemptions aside."""
    out = []
    for path in _modules().values():
        rel = _rel(path)
        if _exempt(rel):
            continue
        n_lines = len(path.read_text(encoding="utf-8").splitlines())
        if n_lines > MAX_MODULE_LINES:
            out.append(f"{rel}: module of {n_lines} lines > {MAX_MODULE_LINES}")
        for node in ast.walk(_tree(path)):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                length = node.end_lineno - node.lineno + 1
                if length > MAX_FUNCTION_LINES:
                    out.append(
                        f"{rel}:{node.lineno} {node.name}() of {length} lines "
                        f"> {MAX_FUNCTION_LINES}"
                    )
    return out


def import_cycles() -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan)."""
    graph = {m: [d for d, _ in _imports(m)] for m in _modules()}
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    cycles = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                cycles.append(sorted(comp))

    for v in graph:
        if v not in index:
            visit(v)
    return cycles


def layer_violations() -> list[str]:
    """``file:line importer -> imported`` of every import that runs up the layers."""
    out = []
    for name, path in _modules().items():
        a = _layer(name)
        if a is None:
            continue
        for dep, line in _imports(name):
            b = _layer(dep)
            if b is None or (name, dep) in LAYER_EXCEPTIONS:
                continue
            up = LAYERS[b] > LAYERS[a] or (a in LOWER and b in HIGHER)
            if up:
                out.append(f"{_rel(path)}:{line} {name} -> {dep}")
    return out


# --- the rules ---------------------------------------------------------------------------
def test_every_top_level_module_and_subpackage_has_a_layer():
    layers = {_layer(m) for m in _modules()} - {None}
    assert layers <= set(LAYERS), sorted(layers - set(LAYERS))
    assert set(LOWER) | set(HIGHER) <= set(LAYERS)
    assert max(LAYERS[x] for x in LOWER) < min(LAYERS[x] for x in HIGHER)


def test_no_module_or_function_over_the_size_limits():
    assert size_violations() == []


def test_the_size_exemptions_name_existing_files():
    # (an exempted file that meets the limits is to be taken off the list)
    for entry in SPLITTING:
        paths = [p for p in _modules().values() if _exempt(_rel(p)) and _rel(p).startswith(entry)]
        assert paths, f"{entry}: no such file"


def test_no_import_cycles():
    assert import_cycles() == []


def test_imports_never_run_up_the_layers():
    assert layer_violations() == []


def test_layer_exceptions_are_still_imports():
    for importer, imported in LAYER_EXCEPTIONS:
        assert imported in dict(_imports(importer)), (importer, imported)


# --- the checker itself ------------------------------------------------------------------
def test_the_checker_sees_sizes_cycles_and_layers(tmp_path, monkeypatch):
    """A fake package with one long function, a cycle and an upward import is caught."""
    pkg = tmp_path / "psp_opt"
    (pkg / "model").mkdir(parents=True)
    (pkg / "viz").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "model" / "__init__.py").write_text("")
    (pkg / "viz" / "__init__.py").write_text("")
    body = "\n".join(f"    x{i} = {i}" for i in range(MAX_FUNCTION_LINES))
    (pkg / "model" / "a.py").write_text(
        "from typing import TYPE_CHECKING\n"
        "from psp_opt.model import b\n"
        "if TYPE_CHECKING:\n    from psp_opt.viz import fig  # never runs\n"
        f"def long():\n{body}\n"
        "def lazy():\n    from psp_opt.viz.fig import draw\n"
    )
    (pkg / "model" / "b.py").write_text(
        "from psp_opt.model.a import long\n_LAZY = {'draw': 'psp_opt.viz.fig'}\n"
    )
    (pkg / "viz" / "fig.py").write_text("def draw():\n    pass\n")
    for f in (_modules, _tree, _imports):
        f.cache_clear()
    monkeypatch.setitem(globals(), "ROOT", tmp_path)
    monkeypatch.setitem(globals(), "PACKAGE", pkg)
    try:
        assert size_violations() == [
            f"psp_opt/model/a.py:5 long() of {MAX_FUNCTION_LINES + 1} lines > {MAX_FUNCTION_LINES}"
        ]
        assert import_cycles() == [["psp_opt.model.a", "psp_opt.model.b"]]
        lazy_line = 5 + MAX_FUNCTION_LINES + 2  # after long()'s def and body, and lazy()'s def
        assert layer_violations() == [
            f"psp_opt/model/a.py:{lazy_line} psp_opt.model.a -> psp_opt.viz.fig",
            "psp_opt/model/b.py:2 psp_opt.model.b -> psp_opt.viz.fig",
        ]
    finally:
        for f in (_modules, _tree, _imports):
            f.cache_clear()
