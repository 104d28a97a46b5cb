"""A griffe extension for the API reference (``mkdocs.yml``): the docstrings are written for
readers of the source, in reStructuredText; mkdocstrings renders Markdown. Before rendering,
Sphinx roles (``:func:`aphi.x```) become code spans and each doctest block (lines starting with
``>>>`` and their output) becomes a fenced ``pycon`` block, so that the examples keep their
lines."""

from __future__ import annotations

import re
from typing import Any

import griffe

ROLE = re.compile(r":(?:func|class|mod|data|meth|attr|obj|exc|const|py:\w+):`~?([^`]+)`")


def _fence_doctests(text: str) -> str:
    out: list[str] = []
    block: list[str] = []
    indent = ""
    for line in [*text.splitlines(), ""]:
        stripped = line.lstrip()
        if stripped.startswith(">>>") or (block and stripped.startswith("...")):
            if not block:
                indent = line[: len(line) - len(stripped)]
            block.append(line[len(indent):])
            continue
        if block and stripped:                 # the expected output of the last statement
            block.append(line[len(indent):] if line.startswith(indent) else stripped)
            continue
        if block:
            out += [f"{indent}```pycon", *[f"{indent}{b}" for b in block], f"{indent}```"]
            block = []
        out.append(line)
    return "\n".join(out[:-1]) if out and out[-1] == "" else "\n".join(out)


class ReSTDocstrings(griffe.Extension):
    """Rewrite every docstring of the package (see the module docstring)."""

    def on_package(self, *, pkg: griffe.Module, **kwargs: Any) -> None:
        stack: list[Any] = [pkg]
        seen: set[int] = set()
        while stack:
            obj = stack.pop()
            if id(obj) in seen or obj.is_alias:
                continue
            seen.add(id(obj))
            if obj.docstring is not None:
                value = ROLE.sub(r"`\1`", obj.docstring.value)
                obj.docstring.value = _fence_doctests(value) if ">>>" in value else value
            stack.extend(obj.members.values())
