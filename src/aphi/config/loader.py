"""Load configurations from shipped presets or TOML files, with ``key=value`` overrides.

Layers, lowest first: a preset (or a file's ``base``, which may itself have a ``base``), the
file's own entries, then the ``--set`` overrides. The entries the user wrote (the file's own
and the overrides, not the preset's) are recorded as *explicit* on the returned config
(:mod:`aphi.config.explicit`): an experiment never replaces an explicit entry with a value of
its own.
"""

from __future__ import annotations

import inspect
import os
import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, TypeVar

from pydantic import BaseModel, ValidationError

from aphi.config.explicit import (
    closest_names_hint,
    item_model_class,
    leaf_paths,
    mark_explicit,
    model_class,
)
from aphi.config.models import AphiConfig

__all__ = ["ConfigError", "apply_overrides", "config_from_dict", "list_presets",
           "load_config", "parse_override", "read_layers"]


class ConfigError(ValueError):
    """A configuration could not be loaded; the message names the field and the reason."""


def list_presets() -> list[str]:
    """Names of the presets shipped with the package."""
    root = resources.files("aphi.config") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def is_path(name: str) -> bool:
    """Whether a configuration source names a file (a ``.toml`` suffix or a path separator,
    as in ``./paper``) rather than a preset: a preset name never reads the current folder."""
    return name.endswith(".toml") or "/" in name or os.sep in name


def read_text_file(path: Path, what: str) -> str:
    """The UTF-8 text of ``path``; :class:`ConfigError` naming ``what`` and the reason
    otherwise (missing, a folder, unreadable, not UTF-8)."""
    if path.is_dir():
        raise ConfigError(f"{what} {path} is a folder, not a file")
    if not path.is_file():
        raise ConfigError(f"{what} not found: {path}")
    try:
        return path.read_bytes().decode("utf-8")
    except UnicodeDecodeError as exc:
        raise ConfigError(f"{what} {path} is not UTF-8 text (byte {exc.start}: "
                          f"{exc.reason}); save it as UTF-8") from None
    except OSError as exc:
        raise ConfigError(f"{what} {path} cannot be read: {exc.strerror}") from None


MAX_DEPTH = 16
"""The deepest nesting of tables and arrays a configuration may have (a matrix of tables in
a list is 4)."""
MAX_TEXT_BYTES = 8 * 2**20
"""The largest configuration file or ``--set`` value read (bytes)."""


def _check_depth(value: Any, where: str) -> None:
    """ConfigError if ``value`` nests tables or arrays deeper than :data:`MAX_DEPTH`."""
    stack = [(value, 0)]
    while stack:
        v, d = stack.pop()
        if d > MAX_DEPTH:
            raise ConfigError(f"{where}: tables and arrays nested deeper than {MAX_DEPTH} "
                              "levels; no configuration entry needs that")
        if isinstance(v, dict):
            stack += [(x, d + 1) for x in v.values()]
        elif isinstance(v, list):
            stack += [(x, d + 1) for x in v]


def _toml_loads(text: str, where: str) -> dict[str, Any]:
    """``tomllib.loads`` with the size and nesting bounds (tomllib recurses per level, so a
    deep value is refused before it is parsed)."""
    if len(text) > MAX_TEXT_BYTES:
        raise ConfigError(f"{where}: {len(text)} characters, more than the {MAX_TEXT_BYTES} "
                          "a configuration may have")
    depth = 0
    for ch in text:        # an upper bound of the nesting (brackets inside strings count too)
        if ch in "[{":
            depth += 1
            if depth > 4 * MAX_DEPTH:
                raise ConfigError(f"{where}: tables and arrays nested deeper than "
                                  f"{MAX_DEPTH} levels; no configuration entry needs that")
        elif ch in "]}":
            depth = max(0, depth - 1)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}") from None
    except RecursionError:
        raise ConfigError(f"{where}: nested too deeply to be read") from None
    _check_depth(data, where)
    return data


def _parse_toml(text: str, where: str) -> dict[str, Any]:
    return _toml_loads(text, where)


def _read_one(source: str | Path, relative_to: Path | None) -> tuple[dict[str, Any], str,
                                                                      Path | None]:
    """``(data, where, file)`` of a preset name or a TOML path (``file`` None for presets).
    A relative path is taken relative to ``relative_to`` (the folder of the file naming it)."""
    name = str(source)
    if isinstance(source, Path) or is_path(name):
        path = Path(name)
        if relative_to is not None and not path.is_absolute():
            path = relative_to / path
        text = read_text_file(path, "config file")
        return _parse_toml(text, str(path)), str(path), path
    if name not in list_presets():
        hint = ""
        if Path(name).exists():
            hint = f" (to read the file {name!r} in this folder, write ./{name})"
        raise ConfigError(f"unknown preset {name!r}: presets are {list_presets()}, or give "
                          f"a path (a .toml file, or one with a /){hint}")
    text = (resources.files("aphi.config") / "presets" / f"{name}.toml").read_text("utf-8")
    return _parse_toml(text, f"preset {name!r}"), f"preset {name!r}", None


def read_layers(source: str | Path) -> tuple[dict[str, Any], set[str]]:
    """The raw (unvalidated) config of ``source`` with its ``base`` chain merged in, and the
    dotted paths the user wrote (a preset's entries are not the user's)."""
    chain: list[dict[str, Any]] = []
    seen: list[str] = []
    explicit: set[str] = set()
    src: str | Path = source
    rel: Path | None = None
    while True:
        data, where, path = _read_one(src, rel)
        if where in seen:
            raise ConfigError(f"config base chain loops: {' -> '.join([*seen, where])}")
        seen.append(where)
        base = data.pop("base", None)
        if path is not None:
            explicit |= leaf_paths(data)
        chain.append(data)
        if base is None:
            break
        if not isinstance(base, str) or not base:
            raise ConfigError(f"{where}: base must be a preset name or a TOML path, got "
                              f"{base!r}")
        src, rel = base, (path.parent if path is not None else None)
    merged: dict[str, Any] = {}
    for layer in reversed(chain):
        merged = _deep_merge(merged, layer)
    return merged, explicit


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value``; the value is read as a TOML literal, else taken as a string."""
    if "=" not in item:
        raise ConfigError(f"override {item!r} must look like key=value (e.g. idapbc.k_d=2.0)")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key or any(not part.strip() for part in key.split(".")):
        raise ConfigError(f"override {item!r} has an empty key")
    raw = raw.strip()
    if not raw:
        raise ConfigError(f"override {item!r} has no value")
    try:
        value = _toml_loads(f"v = {raw}", f"override {key}")["v"]
    except ConfigError as exc:
        if "not valid TOML" not in str(exc):
            raise
        value = raw
    return [p.strip() for p in key.split(".")], value


def apply_overrides(data: dict[str, Any], overrides: list[str],
                    explicit: set[str] | None = None) -> dict[str, Any]:
    """Apply dotted ``key=value`` overrides to a raw (unvalidated) config dict.

    Parameters
    ----------
    data : dict
        The raw configuration (changed in place and returned).
    overrides : list of str
        ``section.key=value`` items (the value in TOML syntax).
    explicit : set of str or None
        When given, the paths the overrides set are added to it.
    """
    for item in overrides:
        path, value = parse_override(item)
        node = data
        for j, part in enumerate(path[:-1]):
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"override {item!r}: {'.'.join(path[:j + 1])!r} is a value, "
                                  "not a section")
            node = child
        node[path[-1]] = value
        if explicit is not None:
            dotted = ".".join(path)
            explicit |= ({f"{dotted}.{p}" for p in leaf_paths(value)}
                         if isinstance(value, dict) else {dotted})
    return data


def _section_class(loc: tuple[Any, ...]) -> type[BaseModel] | None:
    """The model class of the table at ``loc`` (list indices skipped), None if it is none."""
    cls: type[BaseModel] | None = AphiConfig
    for part in loc:
        if isinstance(part, int):
            continue
        field = cls.model_fields.get(str(part)) if cls is not None else None
        if field is None:
            return None
        cls = model_class(field.annotation) or item_model_class(field.annotation)
    return cls


def unknown_key_hint(loc: tuple[Any, ...]) -> str:
    """What to write instead of the unknown key at ``loc``: the closest entry names of its
    table, or what a derived (read-only) quantity of that name is computed from."""
    cls = _section_class(loc[:-1])
    name = str(loc[-1])
    if cls is None:
        return ""
    hint = ""
    attr = inspect.getattr_static(cls, name, None)
    if isinstance(attr, property):
        doc = " ".join((attr.__doc__ or "").replace("``", "").split()).rstrip(".")
        hint = f"; {name} is derived from the entries ({doc}), not one of them"
    return hint + closest_names_hint(name, list(cls.model_fields))


def _format_validation_error(exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "<root>"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key" + unknown_key_hint(tuple(err["loc"]))
        lines.append(f"{loc}: {msg.removeprefix('Value error, ')}")
    return "invalid configuration:\n  " + "\n  ".join(lines)


_Spec = TypeVar("_Spec", bound=BaseModel)


def read_spec(path: str | Path, model: type[_Spec], what: str) -> _Spec:
    """A spec file (TOML) validated as ``model``; a relative ``base`` entry is taken
    relative to the spec's folder. Errors as :class:`ConfigError`, one line per field.

    Parameters
    ----------
    path : str or Path
        The spec's TOML file.
    model : type
        The pydantic model of the spec.
    what : str
        What the file is, for the messages (``"sweep spec"``).
    """
    p = Path(path)
    text = read_text_file(p, what)
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{p}: not valid TOML: {exc}") from None
    base = data.get("base")
    if isinstance(base, str) and is_path(base) and not Path(base).is_absolute():
        data["base"] = str((p.parent / base).resolve())
    try:
        return model.model_validate(data)
    except ValidationError as exc:
        lines = [f"{'.'.join(str(x) for x in e['loc']) or '<root>'}: "
                 f"{e['msg'].removeprefix('Value error, ')}" for e in exc.errors()]
        raise ConfigError(f"invalid {what} {p}:\n  " + "\n  ".join(lines)) from None


def config_from_dict(data: dict[str, Any], explicit: set[str] | None = None) -> AphiConfig:
    """Validate a raw dict into an :class:`AphiConfig` (errors as :class:`ConfigError`).

    Parameters
    ----------
    data : dict
        The raw configuration.
    explicit : set of str or None
        The dotted paths the user set; None takes every entry of ``data`` as explicit
        (pydantic's rule for the fields given to a model).
    """
    try:
        cfg = AphiConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc)) from None
    if explicit is not None:
        mark_explicit(cfg, explicit)
    return cfg


def load_config(source: str | Path = "paper", overrides: list[str] | None = None) -> AphiConfig:
    """Load a preset by name (``"paper"``) or a TOML file, then apply ``key=value`` overrides.

    A file may start from a preset or another file with a top-level ``base = "paper"`` key
    (a relative path is relative to the file); its own entries override the base's. The
    entries of the file and of ``overrides`` are the user's explicit settings
    (:func:`aphi.config.explicit.explicit_paths`).

    Parameters
    ----------
    source : str or Path
        A preset's name (``aphi config presets``) or the path of a TOML file.
    overrides : list of str or None
        ``key=value`` entries (dotted paths, TOML values), applied after the file.
    """
    data, explicit = read_layers(source)
    data = apply_overrides(data, list(overrides or []), explicit)
    return config_from_dict(data, explicit)


def _deep_merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out
