"""The package's layers: no import cycle between aphi's modules (module-level or inside a
function), and the physics layers (model, control, sensing, sim) never import the layers
built on them (sweep, experiments, report, the command line). Read from the source with
``ast``, so an import hidden inside a function counts too."""

from __future__ import annotations

import ast
from pathlib import Path

SRC = Path(__file__).resolve().parents[1] / "src"
PHYSICS = ("aphi.model", "aphi.control", "aphi.sensing", "aphi.sim")
ABOVE = ("aphi.sweep", "aphi.experiments", "aphi.report", "aphi.cli", "aphi._warmup")


def _modules() -> dict[str, Path]:
    out = {}
    for f in (SRC / "aphi").rglob("*.py"):
        name = ".".join(f.relative_to(SRC).with_suffix("").parts)
        out[name.removesuffix(".__init__")] = f
    return out


def _graph() -> dict[str, set[str]]:
    mods = _modules()
    graph: dict[str, set[str]] = {m: set() for m in mods}
    for m, f in mods.items():
        for node in ast.walk(ast.parse(f.read_text())):
            if not (isinstance(node, ast.ImportFrom) and node.module
                    and node.module.startswith("aphi")):
                continue
            tgt = node.module
            while tgt not in mods and "." in tgt:
                tgt = tgt.rsplit(".", 1)[0]
            # the package root re-exports; a package's own __init__ is not an edge
            if tgt in mods and tgt not in (m, "aphi") and not m.startswith(tgt + "."):
                graph[m].add(tgt)
    return graph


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
    assert _cycles(_graph()) == []


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]


def test_the_physics_layers_do_not_import_the_layers_built_on_them():
    bad = [(m, t) for m, targets in _graph().items() if m.startswith(PHYSICS)
           for t in targets if t.startswith(ABOVE)]
    assert bad == []
