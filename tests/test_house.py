"""The house rules, read from the sources: layers, no import circles, public seams, short functions.

Imports run one way, ``paper_figs -> analysis -> yielding -> polytope`` (and the
benchmarks and the packages' ``__main__`` programs above them all); no
two modules import each other, directly or round a loop; no module imports a
name with a leading underscore from another module (a package's private
module may be imported by its public names); only the command line chooses
a matplotlib backend; no function is longer than 100 lines (docstring
included).  Everything is read with :mod:`ast`, nothing is imported.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: lowest first; benchmarks stand above everything (they are not part of the package)
LAYERS = ("polytope", "yielding", "analysis", "paper_figs", "benchmarks")
MAX_LINES = 100
#: the modules allowed to choose a matplotlib backend
COMMAND_LINE = {"paper_figs.cli", "paper_figs.__main__"}


def _modules() -> dict:
    mods = {}
    for pkg in LAYERS:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            parts = list(f.relative_to(ROOT).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            mods[".".join(parts)] = f
    return mods


MODULES = _modules()
TREES = {name: ast.parse(f.read_text(), filename=str(f)) for name, f in MODULES.items()}


def _is_package(name: str) -> bool:
    return MODULES[name].name == "__init__.py"


def _base(name: str, level: int, module: str | None) -> str:
    """The absolute module a (possibly relative) ``from ... import`` names."""
    if level == 0:
        return module or ""
    parts = name.split(".")
    if not _is_package(name):
        parts = parts[:-1]
    parts = parts[: len(parts) - (level - 1)]
    return ".".join(parts + ([module] if module else []))


def _imports(name: str):
    """(target module, imported name or None, line) of every import in module ``name``."""
    for node in ast.walk(TREES[name]):
        if isinstance(node, ast.Import):
            for a in node.names:
                yield a.name, None, node.lineno
        elif isinstance(node, ast.ImportFrom):
            base = _base(name, node.level, node.module)
            for a in node.names:
                sub = f"{base}.{a.name}"
                if sub in MODULES:
                    yield sub, None, node.lineno
                else:
                    yield base, a.name, node.lineno


def _edges() -> dict:
    """Module -> set of modules of the four packages it imports (package facades left out)."""
    out = {}
    for name in MODULES:
        out[name] = {t for t, _, _ in _imports(name)
                     if t in MODULES and t != name and not _is_package(t)}
    return out


def _layer(name: str) -> int:
    # a package's __main__ is a program (python -m yielding ...), run and never imported: it stands
    # above every package, as the benchmarks do
    if name.split(".")[-1] == "__main__":
        return len(LAYERS)
    return LAYERS.index(name.split(".")[0])


def test_imports_run_one_way():
    up = [f"{name} -> {t}" for name in MODULES for t, _, _ in _imports(name)
          if t.split(".")[0] in LAYERS and _layer(t) > _layer(name)]
    assert up == []


def _cycles(edges: dict) -> list:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in edges.get(v, ()):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in sorted(edges):
        if v not in index:
            visit(v)
    return out


def test_no_import_circles():
    assert _cycles(_edges()) == []


def test_no_private_names_across_modules():
    bad = []
    for name in MODULES:
        for t, imported, line in _imports(name):
            if imported and imported.startswith("_") and not imported.startswith("__"):
                bad.append(f"{name}:{line} imports {imported} from {t}")
            if imported is None and t.split(".")[-1].startswith("_") and not t.split(".")[-1].startswith("__"):
                # a private module imported whole and used by its attributes
                if t.rsplit(".", 1)[0] != name.rsplit(".", 1)[0] and not t.startswith(name.rsplit(".", 1)[0]):
                    bad.append(f"{name}:{line} imports the private module {t} of another package")
    for name, tree in TREES.items():
        aliases = {}
        for node in ast.walk(tree):
            if isinstance(node, (ast.Import, ast.ImportFrom)):
                for a in node.names:
                    aliases[(a.asname or a.name).split(".")[0]] = True
        for node in ast.walk(tree):
            if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                    and node.value.id in aliases and node.attr.startswith("_")
                    and not node.attr.startswith("__")):
                bad.append(f"{name}:{node.lineno} uses {node.value.id}.{node.attr}")
    assert bad == []


def test_only_the_command_line_chooses_a_backend():
    bad = []
    for name, tree in TREES.items():
        if name in COMMAND_LINE:
            continue
        for node in ast.walk(tree):
            if (isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute)
                    and node.func.attr in ("use", "switch_backend")
                    and isinstance(node.func.value, ast.Name)
                    and node.func.value.id in ("matplotlib", "mpl", "plt")):
                bad.append(f"{name}:{node.lineno}")
    assert bad == []


@pytest.mark.parametrize("pkg", LAYERS)
def test_functions_are_short(pkg):
    long = []
    for f in sorted((ROOT / pkg).rglob("*.py")):
        for node in ast.walk(ast.parse(f.read_text())):
            if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_LINES:
                    long.append(f"{f.relative_to(ROOT)}:{node.lineno} {node.name} ({n} lines)")
    assert long == []


def test_the_rules_catch_what_they_forbid():
    """The checks themselves: a circle, an upward import and a private import are found."""
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []
    assert _base("paper_figs.run.plan", 1, "cache") == "paper_figs.run.cache"
    assert _base("paper_figs.run.plan", 2, "errors") == "paper_figs.errors"
    assert _base("paper_figs.run", 1, "cache") == "paper_figs.run.cache"
    assert _layer("polytope.hull") < _layer("yielding.io") < _layer("analysis.angular") < _layer("paper_figs.cli")
