"""The import graph of dem, bridge, cosserat and dembc_common (issue 16, architecture rules).

Every import is counted, at module level or inside a function (a function-level import
hides a cycle from Python but not from a reader); imports under ``if TYPE_CHECKING:`` are
for annotations only and are not.  Rules:

* no cycle among our modules;
* the library never imports the command layer: only ``bridge.cli`` and ``bridge.commands.*``
  may import ``bridge.commands`` or ``bridge.cli``;
* layering: ``dembc_common`` imports none of our packages, ``cosserat`` and ``dem`` import
  neither each other nor ``bridge``.
"""
from __future__ import annotations

import ast
import pathlib
import sys

SRC = pathlib.Path(__file__).resolve().parents[1] / "src"
PACKAGES = ("dem", "bridge", "cosserat", "dembc_common")
#: which of our packages each package may import (besides itself)
ALLOWED = {"dembc_common": set(), "cosserat": {"dembc_common"}, "dem": {"dembc_common"},
           "bridge": {"dembc_common", "dem", "cosserat"}}


def modules(src: pathlib.Path = SRC) -> dict[str, pathlib.Path]:
    """Dotted module name -> file, for every module of our packages under ``src``."""
    out = {}
    for pkg in PACKAGES:
        for f in sorted((src / pkg).rglob("*.py")):
            parts = list(f.relative_to(src).with_suffix("").parts)
            if parts[-1] == "__init__":
                parts = parts[:-1]
            out[".".join(parts)] = f
    return out


def _walk(node):
    """Every node, except the bodies of ``if TYPE_CHECKING:`` (annotations only, never run)."""
    yield node
    for child in ast.iter_child_nodes(node):
        if isinstance(child, ast.If) and ast.unparse(child.test).endswith("TYPE_CHECKING"):
            yield from (n for c in child.orelse for n in _walk(c))
            continue
        yield from _walk(child)


def imports(name: str, path: pathlib.Path, known: dict) -> set[str]:
    """Our modules that ``name`` imports anywhere in its file."""
    is_pkg = path.name == "__init__.py"
    here = name.split(".") if is_pkg else name.split(".")[:-1]
    found = set()
    for node in _walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                up = here[:len(here) - node.level + 1]
                base = ".".join([*up, *([base] if base else [])])
            # "from pkg import mod" imports the module pkg.mod when there is one
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in known else base
                       for a in node.names]
        else:
            continue
        for t in targets:
            while t and t not in known:            # "import a.b.c" of a package path
                t = t.rpartition(".")[0]
            if t and t != name:
                found.add(t)
    return found


def graph(src: pathlib.Path = SRC) -> dict[str, set[str]]:
    known = modules(src)
    return {m: imports(m, p, known) for m, p in known.items()}


def cycles(g: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index, low, stack, on, out = {}, {}, [], set(), []
    sys.setrecursionlimit(max(10000, sys.getrecursionlimit()))

    def visit(v):
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for w in g.get(v, ()):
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

    for v in sorted(g):
        if v not in index:
            visit(v)
    return out


def _is_cli(m: str) -> bool:
    return m == "bridge.cli" or m == "bridge.commands" or m.startswith("bridge.commands.")


def violations(g: dict[str, set[str]]) -> list[str]:
    bad = [f"cycle: {' <-> '.join(c)}" for c in cycles(g)]
    for m, deps in sorted(g.items()):
        for d in sorted(deps):
            if _is_cli(d) and not _is_cli(m):
                bad.append(f"library module {m} imports the command layer {d}")
            top, dtop = m.split(".")[0], d.split(".")[0]
            if dtop != top and dtop not in ALLOWED[top]:
                bad.append(f"{m} imports {d} ({top} may import only "
                           f"{', '.join(sorted(ALLOWED[top])) or 'nothing of ours'})")
    return bad


def test_import_graph_has_no_cycle_and_the_library_never_imports_the_cli():
    g = graph()
    assert len(g) > 40                                # every module was found
    assert violations(g) == []


def test_the_checker_finds_a_cycle_and_a_library_import_of_the_cli(tmp_path):
    """The rules fail on a tree that breaks them (as main did before issue 16)."""
    for pkg, files in {
        "bridge": {"__init__.py": "", "pipeline.py": "def f():\n    from .commands.sweep import x\n",
                   "cli.py": "", "commands/__init__.py": "",
                   "commands/sweep.py": "from bridge.pipeline import f\n"},
        "dem": {"__init__.py": "", "a.py": "from . import b\n", "b.py": "def g():\n    import dem.a\n"},
        "cosserat": {"__init__.py": "from dem import a\n"}, "dembc_common": {"__init__.py": ""},
    }.items():
        for rel, text in files.items():
            p = tmp_path / pkg / rel
            p.parent.mkdir(parents=True, exist_ok=True)
            p.write_text(text)
    bad = violations(graph(tmp_path))
    assert "cycle: bridge.commands.sweep <-> bridge.pipeline" in bad
    assert "cycle: dem.a <-> dem.b" in bad
    assert "library module bridge.pipeline imports the command layer bridge.commands.sweep" in bad
    assert any(b.startswith("cosserat imports dem.a") for b in bad)
