"""The package's layers: no import cycle between aphi's modules (module-level or inside a
function), and the physics layers (model, control, sensing, sim) never import the layers
built on them (sweep, experiments, report, the command line). Read from the source with
``ast``, so an import hidden inside a function counts too."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"
PHYSICS = ("aphi.model", "aphi.control", "aphi.sensing", "aphi.sim")
ABOVE = ("aphi.sweep", "aphi.design", "aphi.experiments", "aphi.report", "aphi.cli", "aphi._warmup")


def _modules() -> dict[str, Path]:
    out = {}
    for f in (SRC / "aphi").rglob("*.py"):
        name = ".".join(f.relative_to(SRC).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = f
    return out


def _resolve(name: str, mods: dict[str, Path]) -> str | None:
    """The module that ``name`` (a dotted path inside aphi) names or lives in."""
    while name not in mods and "." in name:
        name = name.rsplit(".", 1)[0]
    return name if name in mods else None


def _graph() -> dict[str, set[str]]:
    """Module -> the aphi modules it imports: ``import aphi.x``, ``from aphi.x import y``
    (an edge to ``aphi.x.y`` where that is a module, else to ``aphi.x``) and ``from aphi
    import x``, at module level or inside a function; a package's ``__init__`` counts as the
    module named by the package."""
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            targets: list[str] = []
            if isinstance(node, ast.Import):
                targets = [a.name for a in node.names if a.name.startswith("aphi")]
            elif (isinstance(node, ast.ImportFrom) and node.module
                  and node.module.split(".")[0] == "aphi"):
                for a in node.names:
                    sub = f"{node.module}.{a.name}"
                    targets.append(sub if sub in mods else node.module)
            for t in targets:
                tgt = _resolve(t, mods)
                if tgt is not None and tgt != m:
                    graph[m].add(tgt)
    return graph


ALLOWED_CYCLES: list[str] = []
"""Edges ``"a -> b"`` the cycle check ignores: none (the experiments' registry imported its
package lazily until importing the registry was shown to import the package first)."""


def _without_allowed(graph: dict[str, set[str]]) -> dict[str, set[str]]:
    out = {m: set(t) for m, t in graph.items()}
    for edge in ALLOWED_CYCLES:
        a, b = edge.split(" -> ")
        out[a].discard(b)
    return out


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan, iterative)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = 0
    for root in graph:
        if root in index:
            continue
        work = [(root, iter(sorted(graph[root])))]
        index[root] = low[root] = counter
        counter += 1
        stack.append(root)
        on.add(root)
        while work:
            v, it = work[-1]
            w = next(it, None)
            if w is not None:
                if w not in index:
                    index[w] = low[w] = counter
                    counter += 1
                    stack.append(w)
                    on.add(w)
                    work.append((w, iter(sorted(graph[w]))))
                elif w in on:
                    low[v] = min(low[v], index[w])
                continue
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
                    out.append(sorted(comp))
    return out


def test_no_import_cycle_between_modules():
    graph = _graph()
    for edge in ALLOWED_CYCLES:                 # each allowed edge exists (and is the only one)
        a, b = edge.split(" -> ")
        assert b in graph[a], edge
    assert _cycles(_without_allowed(graph)) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_graph_sees_every_kind_of_import(tmp_path, monkeypatch):
    """``import aphi.x``, ``from aphi.x import submodule``, ``from aphi import x`` and imports
    inside functions are edges (a cycle or an upward import written any of these ways is
    seen)."""
    pkg = tmp_path / "aphi"
    (pkg / "sim").mkdir(parents=True)
    (pkg / "experiments").mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "sim" / "__init__.py").write_text("")
    (pkg / "experiments" / "__init__.py").write_text("")
    (pkg / "sim" / "a.py").write_text("def f():\n    from aphi import experiments\n")
    (pkg / "sim" / "b.py").write_text("import aphi.experiments.c\n")
    (pkg / "experiments" / "c.py").write_text("from aphi.sim import b\n")
    monkeypatch.setattr(__import__(__name__), "SRC", tmp_path)
    g = _graph()
    assert g["aphi.sim.a"] == {"aphi.experiments"}
    assert g["aphi.sim.b"] == {"aphi.experiments.c"}
    assert g["aphi.experiments.c"] == {"aphi.sim.b"}
    assert _cycles(g) == [["aphi.experiments.c", "aphi.sim.b"]]


def test_the_physics_layers_do_not_import_the_layers_built_on_them():
    bad = [(m, t) for m, targets in _graph().items() if m.startswith(PHYSICS)
           for t in targets if t.startswith(ABOVE)]
    assert bad == []


MAX_MODULE_LINES = 500


def test_no_module_is_over_500_lines():
    """A module is one component or one stage of the work: past 500 lines it has become
    several (split it into a package, as hover_push, ceiling and the command line are)."""
    long = {str(f.relative_to(SRC)): n for f in (SRC / "aphi").rglob("*.py")
            if (n := len(f.read_text().splitlines())) > MAX_MODULE_LINES}
    assert long == {}


MAX_KERNEL_ARGS = 8


def test_no_kernel_takes_more_than_8_arguments():
    """A compiled kernel takes its component's record (and the records of what it reads),
    not a long positional list in which two same-shaped arrays can be swapped unnoticed."""
    long = []
    for f in (SRC / "aphi").rglob("*.py"):
        for node in ast.walk(ast.parse(f.read_text())):
            if (isinstance(node, ast.FunctionDef)
                    and any("njit" in ast.unparse(d) for d in node.decorator_list)
                    and len(node.args.args) > MAX_KERNEL_ARGS):
                long.append(f"{f.relative_to(SRC)}:{node.name} ({len(node.args.args)})")
    assert long == []


def test_the_kernel_argument_count_sees_a_long_kernel(tmp_path, monkeypatch):
    pkg = tmp_path / "aphi"
    pkg.mkdir()
    (pkg / "k.py").write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                              "def f(a, b, c, d, e, f, g, h, i):\n    return a\n")
    monkeypatch.setattr(__import__(__name__), "SRC", tmp_path)
    with pytest.raises(AssertionError, match=r"k\.py:f \(9\)"):
        test_no_kernel_takes_more_than_8_arguments()
