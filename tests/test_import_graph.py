"""The static import graph of ``src/rtdepth``: no import cycles, and the layer order of docs/ARCHITECTURE.md.

The graph is read with ``ast`` from the sources (nothing is imported): an edge ``a → b`` for every
``import``/``from … import`` of an rtdepth module ``b`` in module ``a``. ``top`` edges are the module-level
imports (under a top-level ``if``/``try`` too); ``all`` edges add the imports inside functions, which hide a
cycle from Python but not from a reader. Imports under ``if TYPE_CHECKING:`` are not run and not counted.
"""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "src" / "rtdepth"


def _modules() -> dict[str, tuple[Path, bool]]:
    mods = {}
    for p in SRC.rglob("*.py"):
        parts = list(p.relative_to(SRC.parent).with_suffix("").parts)
        is_pkg = parts[-1] == "__init__"
        mods[".".join(parts[:-1] if is_pkg else parts)] = (p, is_pkg)
    return mods


def _type_checking(node: ast.AST) -> bool:
    t = getattr(node, "test", None)
    return isinstance(node, ast.If) and (
        (isinstance(t, ast.Name) and t.id == "TYPE_CHECKING")
        or (isinstance(t, ast.Attribute) and t.attr == "TYPE_CHECKING"))


def _imports(node: ast.AST, deep: bool):
    """The import statements under ``node``: module level (also under a top-level if/try/with) or, ``deep``,
    everywhere (function bodies too)."""
    for child in ast.iter_child_nodes(node):
        if _type_checking(child):
            continue
        if isinstance(child, (ast.Import, ast.ImportFrom)):
            yield child
        elif deep or isinstance(child, (ast.If, ast.Try, ast.ExceptHandler, ast.With)):
            yield from _imports(child, deep)


def import_graph(deep: bool) -> dict[str, set[str]]:
    """``{module: rtdepth modules it imports}``; ``from pkg import name`` counts ``pkg.name`` when that is a
    module, else ``pkg``."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, (path, is_pkg) in mods.items():
        pkg = m if is_pkg else m.rpartition(".")[0]
        for n in _imports(ast.parse(path.read_text()), deep):
            if isinstance(n, ast.Import):
                graph[m] |= {a.name for a in n.names if a.name in mods}
                continue
            if n.level:
                base = pkg.split(".")[:len(pkg.split(".")) - (n.level - 1)]
                target = ".".join(base + ([n.module] if n.module else []))
            else:
                target = n.module or ""
            for a in n.names:
                full = f"{target}.{a.name}"
                if full in mods:
                    graph[m].add(full)
                elif target in mods:
                    graph[m].add(target)
    return graph


def cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """The strongly connected components with more than one module (Tarjan), each sorted."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in sorted(graph[v]):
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
            if len(comp) > 1 or v in graph[v]:
                out.append(sorted(comp))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def test_the_cycle_finder_finds_a_cycle():
    g = {"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}, "e": set()}
    assert cycles(g) == [["a", "b", "c"]]
    assert cycles({"a": {"b"}, "b": set()}) == []


@pytest.mark.parametrize("deep", [False, True], ids=["top-level", "with-deferred"])
def test_no_import_cycles(deep):
    found = cycles(import_graph(deep))
    assert not found, "import cycles: " + "; ".join(" ↔ ".join(c) for c in found)


def architecture_layers() -> list[tuple[str, list[str]]]:
    """``[(layer, [packages])]`` from the "Layers" table of docs/ARCHITECTURE.md, top to bottom."""
    text = (ROOT / "docs" / "ARCHITECTURE.md").read_text()
    section = text.split("## Layers", 1)[1].split("\n## ", 1)[0]
    rows = []
    for line in section.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split("|")]
        if len(cells) >= 3 and cells[1].startswith("`rtdepth"):
            rows.append((cells[0], re.findall(r"`(rtdepth\.\w+)`", cells[1])))
    return rows


def test_layers_import_only_from_the_layers_above():
    layers = architecture_layers()
    assert [name for name, _ in layers][:3] == ["helpers", "core", "models"] and len(layers) >= 10
    rank = {pkg: i for i, (_, pkgs) in enumerate(layers) for pkg in pkgs}
    top = {".".join(m.split(".")[:2]) for m in _modules() if m.count(".") >= 1}
    assert top - set(rank) <= {"rtdepth.assets"}, f"packages missing from the Layers table: {top - set(rank)}"
    bad = []
    for a, targets in import_graph(deep=True).items():
        pa = ".".join(a.split(".")[:2])
        for b in targets:
            pb = ".".join(b.split(".")[:2])
            if pa in rank and pb in rank and rank[pb] > rank[pa]:
                bad.append(f"{a} ({layers[rank[pa]][0]}) imports {b} ({layers[rank[pb]][0]})")
    assert not bad, "imports against the layer order of docs/ARCHITECTURE.md:\n" + "\n".join(sorted(bad))
