"""Configurations as TOML text: a commented template to edit, and a full dump.

:func:`config_template` writes the whole model of a preset as TOML: every section with its
meaning, every entry with its meaning and unit (the field's docstring in
:mod:`aphi.config.models`) and, where the preset says why it chose its value, that reason
(the preset file's own comment). Entries are written *commented out* (``# m = 1.49``) under
``base = "paper"``: the file loads as the preset, and each line the user uncomments becomes
their explicit setting (:mod:`aphi.config.explicit`), which an experiment never replaces.
Entries given as overrides are written active. Section headers are always active, so an
uncommented line belongs to the table it is printed under.

:func:`config_toml` writes a validated configuration with every entry active (``aphi config
show --format toml``). Both are generated from the schema, so they cannot drift from it;
:func:`config_template` checks that its text loads back to the configuration it describes.
"""

from __future__ import annotations

import inspect
import json
import math
import re
import tempfile
import textwrap
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import BaseModel

from aphi.config.explicit import explicit_paths, item_model_class, model_class
from aphi.config.loader import ConfigError, list_presets, load_config
from aphi.config.models import AphiConfig
from aphi.config.types import _as_matrix3

__all__ = ["config_template", "config_toml", "preset_comments"]

WIDTH = 99
"""Longest line of the generated text (characters), values excepted."""


def _plain(text: str) -> str:
    """Docstring text without reStructuredText markup (roles, double back-quotes)."""
    text = re.sub(r":\w+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def _comment(text: str, indent: str = "# ") -> list[str]:
    """``text`` as wrapped comment lines (paragraphs kept)."""
    out: list[str] = []
    for para in re.split(r"\n\s*\n", _plain(inspect.cleandoc(text))):
        words = " ".join(para.split())
        if words:
            out += [indent + line for line in textwrap.wrap(
                words, WIDTH - len(indent), break_on_hyphens=False, break_long_words=False)]
    return out


def _value(v: Any) -> str:
    """A JSON-like value (from ``model_dump(mode="json")``) as a TOML literal."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if not math.isfinite(v):
            raise ValueError(f"{v!r} has no TOML form in a configuration")
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v, ensure_ascii=False)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k} = {_value(x)}" for k, x in v.items() if x is not None) + "}"
    raise TypeError(f"cannot write {type(v).__name__} as TOML")


def preset_comments(source: str) -> dict[str, str]:
    """The comments a preset's TOML file gives its entries: ``{dotted path: text}``, from a
    comment at the end of the entry's line or on the lines just above it (an array of
    tables' comments go to the array's path). Empty for a name that is not a preset."""
    if source not in list_presets():
        return {}
    text = (resources.files("aphi.config") / "presets" / f"{source}.toml").read_text("utf-8")
    out: dict[str, str] = {}
    table = ""
    pending: list[str] = []
    for raw in text.splitlines():
        line = raw.strip()
        if line.startswith("#"):
            pending.append(line.lstrip("#").strip())
            continue
        header = re.fullmatch(r"\[\[?\s*([\w.]+)\s*\]\]?(\s*#.*)?", line)
        if header:
            table = header.group(1)
            if line.startswith("[[") and pending:
                out.setdefault(table, " ".join(pending))
            pending = []
            continue
        entry = re.match(r"([A-Za-z_][\w]*)\s*=", line)
        if entry:
            path = f"{table}.{entry.group(1)}" if table else entry.group(1)
            own = [p for p in pending if p]
            tail = re.search(r"#\s*(.*)$", line.split("=", 1)[1]) if "#" in line else None
            if tail and '"' not in line.split("#", 1)[0].split("=", 1)[1]:
                own.append(tail.group(1).strip())
            if own:
                out[path] = " ".join(own)
        pending = []
    return out


def _is_matrix3(field: Any) -> bool:
    """Whether a field takes a 3x3 matrix that may be written as its diagonal."""
    return any(getattr(m, "func", None) is _as_matrix3 for m in field.metadata)


def _diagonal(value: Any) -> bool:
    return (isinstance(value, list) and len(value) == 3
            and all(isinstance(r, list) and len(r) == 3 for r in value)
            and all(value[i][j] == 0.0 for i in range(3) for j in range(3) if i != j))


def _emit_entries(lines: list[str], cls: type[BaseModel], data: dict[str, Any], path: str,
                  active: set[str], reasons: dict[str, str], commented: bool) -> None:
    """The leaf entries of one table."""
    for name, field in cls.model_fields.items():
        if model_class(field.annotation) or item_model_class(field.annotation):
            continue
        dotted = f"{path}.{name}" if path else name
        lines.append("")
        lines += _comment(field.description or "")
        if dotted in reasons:
            lines += _comment(f"preset: {reasons[dotted]}")
        value: Any = data.get(name)
        if _is_matrix3(field) and _diagonal(value):
            value = [value[i][i] for i in range(3)]        # 3 numbers: the diagonal
        on = dotted in active or not commented
        if value is None:
            lines.append(f"# {name} =   (unset by default; write a value to set it)")
        else:
            lines.append(("" if on else "# ") + f"{name} = {_value(value)}")


def _emit_table(lines: list[str], cls: type[BaseModel], data: dict[str, Any], path: str,
                active: set[str], reasons: dict[str, str], commented: bool,
                doc: str | None) -> None:
    """A table, its entries, its sub-tables and its arrays of tables."""
    if path:
        lines += ["", ""]
        lines += _comment(doc or cls.__doc__ or "")
        lines.append(f"[{path}]")
    _emit_entries(lines, cls, data, path, active, reasons, commented)
    for name, field in cls.model_fields.items():
        sub = model_class(field.annotation)
        if sub is not None:
            dotted = f"{path}.{name}" if path else name
            _emit_table(lines, sub, data.get(name) or {}, dotted, active, reasons,
                        commented, sub.__doc__ or field.description)
    for name, field in cls.model_fields.items():
        item = item_model_class(field.annotation)
        if item is None:
            continue
        dotted = f"{path}.{name}" if path else name
        on = dotted in active or not commented
        items = data.get(name) or []
        lines += ["", ""]
        lines += _comment((field.description or "") + "\n\n" + (item.__doc__ or ""))
        if dotted in reasons:
            lines += _comment(f"preset: {reasons[dotted]}")
        if not items:
            lines += _comment(f"none by default; add one with a [[{dotted}]] table of these "
                              "entries:")
            for fname, f in item.model_fields.items():
                lines += _comment(f"{fname}: {f.description or ''}", "#   ")
        mark = "" if on else "# "
        for it in items:
            lines.append(f"{mark}[[{dotted}]]")
            lines += [f"{mark}{k} = {_value(v)}" for k, v in it.items() if v is not None]
        if items and not on:
            lines += _comment("(uncomment the whole list to replace it: it is one entry)")


def config_toml(cfg: AphiConfig) -> str:
    """``cfg`` as TOML with every entry active (it loads back to an equal configuration, in
    which every entry is explicit)."""
    lines: list[str] = ["# aphi configuration: every entry, validated (aphi config show)."]
    _emit_table(lines, AphiConfig, cfg.model_dump(mode="json"), "", set(), {}, False, None)
    return "\n".join(lines).lstrip("\n") + "\n"


def config_template(source: str = "paper", overrides: list[str] | None = None) -> str:
    """A commented TOML template of the whole model, starting from the preset ``source``
    (see the module docstring).

    Parameters
    ----------
    source
        A preset name (``aphi config presets``).
    overrides
        ``key=value`` entries written active, validated as ``--set`` is.

    Raises
    ------
    ConfigError
        ``source`` is not a preset, or an override is invalid.
    """
    if source not in list_presets():
        raise ConfigError(f"--from: unknown preset {source!r}; presets are {list_presets()}")
    cfg = load_config(source, list(overrides or []))
    active = explicit_paths(cfg)
    lines = [
        f"# aphi configuration, made by `aphi config init` from the preset {source!r}.",
        "# SI units. Frames in the names: _world (NED world: x north, y east, z down), _body",
        "# (body frame FRD, origin at the centre of mass), _sensor (the F/T sensor's frame).",
        f"# The file loads as the preset {source!r} (base below). Every entry is listed with its",
        "# meaning and the preset's value, commented out: uncomment a line and write your",
        "# value to set it. What you set is yours: an experiment never replaces it (and says",
        "# so when it would have set it itself). Check the result before flying it:",
        "#   aphi config check THIS_FILE.toml [--stack realistic]",
        "",
        f"base = {_value(source)}",
    ]
    _emit_table(lines, AphiConfig, cfg.model_dump(mode="json"), "", active,
                preset_comments(source), True, None)
    text = "\n".join(lines) + "\n"
    _check_round_trip(text, cfg, active)
    return text


def _check_round_trip(text: str, cfg: AphiConfig, active: set[str]) -> None:
    """RuntimeError unless ``text``, read as a file by :func:`load_config`, gives ``cfg`` with
    the entries ``active`` (and only those) set: a template that drifted from the schema is
    never written."""
    with tempfile.TemporaryDirectory(prefix="aphi-template-") as tmp:
        path = Path(tmp) / "template.toml"
        path.write_text(text, encoding="utf-8")
        back = load_config(path)
    if back.model_dump(mode="json") != cfg.model_dump(mode="json") or \
            explicit_paths(back) != active:
        raise RuntimeError("the generated template does not load back to its configuration "
                           "(a bug in aphi.config.template)")
