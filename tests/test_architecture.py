"""The layers (docs/architecture.md), read from the source: every module's imports, those inside
functions included, parsed with ``ast`` (nothing is imported).

* ``kgvision`` imports neither ``kgsim`` nor ``pipelines``; ``kgsim`` does not import
  ``pipelines`` (``pipelines`` uses both; the record types live in ``kgvision``);
* no circle of imports between modules: module A importing B (at the top or inside a function)
  and B, directly or through others, importing A.

An import names the module it reads from: ``from pkg.mod import name`` is an edge to
``pkg.mod``, or to ``pkg.mod.name`` where that is a module. The parent package that Python runs
first (``pkg/__init__.py``) is not an edge: every submodule would otherwise sit on a circle with
the ``__init__`` that re-exports it.
"""
from __future__ import annotations

import ast
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("kgvision", "kgsim", "pipelines")
# what each package must not import
FORBIDDEN = {"kgvision": ("kgsim", "pipelines"), "kgsim": ("pipelines",), "pipelines": ()}


def _modules(root: Path = ROOT) -> dict[str, tuple[Path, bool]]:
    """Dotted module name -> (file, is a package's __init__)."""
    mods = {}
    for pkg in PACKAGES:
        for f in sorted((root / pkg).rglob("*.py")):
            parts = list(f.relative_to(root).with_suffix("").parts)
            is_pkg = parts[-1] == "__init__"
            mods[".".join(parts[:-1] if is_pkg else parts)] = (f, is_pkg)
    return mods


def _imports(name: str, mods: dict) -> list[tuple[str, int]]:
    """``(imported module, line)`` for every import statement of module ``name``."""
    f, is_pkg = mods[name]
    tree = ast.parse(f.read_text(encoding="utf-8"), str(f))
    here = name if is_pkg else name.rpartition(".")[0]
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out += [(a.name, node.lineno) for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            if node.level:
                base = here.split(".")[: len(here.split(".")) - node.level + 1]
                src = ".".join(base + ([node.module] if node.module else []))
            else:
                src = node.module
            subs = [a.name for a in node.names if f"{src}.{a.name}" in mods]
            if len(subs) < len(node.names):
                out.append((src, node.lineno))
            out += [(f"{src}.{s}", node.lineno) for s in subs]
    return out


def _resolve(target: str, mods: dict) -> str | None:
    """The longest known module that ``target`` names (None outside the three packages)."""
    parts = target.split(".")
    while parts and ".".join(parts) not in mods:
        parts.pop()
    return ".".join(parts) or None


def import_graph(root: Path = ROOT):
    """``(edges, upward)``: module -> set of modules it imports, and the forbidden imports as
    ``"file:line: a imports b"``."""
    mods = _modules(root)
    edges, upward = {}, []
    for m in mods:
        edges[m] = set()
        top = m.split(".")[0]
        for target, line in _imports(m, mods):
            if target.split(".")[0] in FORBIDDEN[top]:
                upward.append(f"{mods[m][0].relative_to(root)}:{line}: {m} imports {target}")
            t = _resolve(target, mods)
            if t is not None and t != m:
                edges[m].add(t)
    return edges, upward


def cycles(edges: dict) -> list[list[str]]:
    """The strongly connected components of more than one module (Tarjan, iterative), each
    given as one circle through its modules."""
    index, low, on, stack, comps, counter = {}, {}, set(), [], [], [0]
    for root in sorted(edges):
        if root in index:
            continue
        work = [(root, iter(sorted(edges[root])))]
        index[root] = low[root] = counter[0]
        counter[0] += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            for w in it:
                if w not in index:
                    index[w] = low[w] = counter[0]
                    counter[0] += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(edges[w]))))
                    break
                if w in on:
                    low[v] = min(low[v], index[w])
            else:
                work.pop()
                if work:
                    low[work[-1][0]] = min(low[work[-1][0]], low[v])
                if low[v] == index[v]:
                    comp = []
                    while True:
                        w = stack.pop()
                        on.discard(w)
                        comp.append(w)
                        if w == v:
                            break
                    if len(comp) > 1:
                        comps.append(_circle(sorted(comp), edges))
    return comps


def _circle(comp: list[str], edges: dict) -> list[str]:
    """A shortest path from the component's first module back to it (breadth first)."""
    inside, start = set(comp), comp[0]
    prev, todo = {start: None}, [start]
    while todo:
        nxt = []
        for v in todo:
            for w in sorted(edges[v] & inside):
                if w == start:
                    path = [v]
                    while prev[path[-1]] is not None:
                        path.append(prev[path[-1]])
                    return path[::-1] + [start]
                if w not in prev:
                    prev[w] = v
                    nxt.append(w)
        todo = nxt
    return comp


def test_no_upward_import():
    _, upward = import_graph()
    assert upward == [], "imports against the layers:\n" + "\n".join(upward)


def test_no_import_circle():
    edges, _ = import_graph()
    found = cycles(edges)
    assert found == [], "import circles:\n" + "\n".join(" -> ".join(c) for c in found)


def test_the_checks_find_what_they_forbid(tmp_path):
    # a tree with one upward import (inside a function) and one circle of three modules: both
    # are found, with the file and line, and the circle is named in order
    for pkg, files in {
        "kgvision": {"__init__.py": "", "a.py": "def f():\n    from kgsim import b\n"},
        "kgsim": {"__init__.py": "", "b.py": "from . import c\n",
                  "c.py": "import kgsim.d\n", "d.py": "from kgsim.b import x\n"},
        "pipelines": {"__init__.py": "", "e.py": "from kgvision import a\nimport kgsim\n"},
    }.items():
        (tmp_path / pkg).mkdir()
        for name, text in files.items():
            (tmp_path / pkg / name).write_text(text)
    edges, upward = import_graph(tmp_path)
    assert upward == [str(Path("kgvision/a.py")) + ":2: kgvision.a imports kgsim.b"]
    assert edges["pipelines.e"] == {"kgvision.a", "kgsim"}
    assert cycles(edges) == [["kgsim.b", "kgsim.c", "kgsim.d", "kgsim.b"]]



def test_commands_are_thin():
    # a command module parses, calls one library function and prints: at most 200 lines, and
    # no class of its own that a library module would have to import from it
    mods = _modules()
    cli = {m for m in mods if m.rpartition(".")[2].startswith("cli")}
    assert {"pipelines.cli_calibrate", "kgvision.cli_measure", "pipelines.cli_demo"} <= cli
    long = [f"{m}: {n} lines" for m in sorted(cli)
            if (n := len(mods[m][0].read_text(encoding="utf-8").splitlines())) > 200]
    assert long == [], "command modules over 200 lines: " + ", ".join(long)
    classes = {m: {n.name for n in ast.parse(mods[m][0].read_text(encoding="utf-8")).body
                   if isinstance(n, ast.ClassDef)} for m in cli}
    used = []
    for m in mods:
        if m in cli:
            continue
        tree = ast.parse(mods[m][0].read_text(encoding="utf-8"))
        for node in ast.walk(tree):
            if isinstance(node, ast.ImportFrom) and node.module in classes:
                used += [f"{m} uses {node.module}.{a.name}" for a in node.names
                         if a.name in classes[node.module]]
    assert used == [], "classes of command modules used elsewhere: " + ", ".join(used)
