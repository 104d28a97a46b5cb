"""Load configurations from shipped presets or TOML files, with ``key=value`` overrides."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any

from pydantic import ValidationError

from aphi.config.models import AphiConfig

__all__ = ["ConfigError", "apply_overrides", "list_presets", "load_config", "parse_override"]


class ConfigError(ValueError):
    """A configuration could not be loaded; the message names the field and the reason."""


def list_presets() -> list[str]:
    """Names of the presets shipped with the package."""
    root = resources.files("aphi.config") / "presets"
    return sorted(p.name[:-5] for p in root.iterdir() if p.name.endswith(".toml"))


def _read_source(source: str | Path) -> dict[str, Any]:
    path = Path(source)
    if path.suffix == ".toml" or path.exists():
        if not path.is_file():
            raise ConfigError(f"config file not found: {path}")
        text = path.read_text()
        where = str(path)
    else:
        name = str(source)
        if name not in list_presets():
            raise ConfigError(
                f"unknown preset {name!r}: presets are {list_presets()}, or give a .toml path"
            )
        text = (resources.files("aphi.config") / "presets" / f"{name}.toml").read_text()
        where = f"preset {name!r}"
    try:
        return tomllib.loads(text)
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{where}: not valid TOML: {exc}") from exc


def parse_override(item: str) -> tuple[list[str], Any]:
    """Parse ``a.b.c=value``; the value is read as a TOML literal, else taken as a string."""
    if "=" not in item:
        raise ConfigError(f"override {item!r} must look like key=value (e.g. idapbc.k_d=2.0)")
    key, raw = item.split("=", 1)
    key = key.strip()
    if not key or any(not part for part in key.split(".")):
        raise ConfigError(f"override {item!r} has an empty key")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.split("."), value


def apply_overrides(data: dict[str, Any], overrides: list[str]) -> dict[str, Any]:
    """Apply dotted ``key=value`` overrides to a raw (unvalidated) config dict."""
    for item in overrides:
        path, value = parse_override(item)
        node = data
        for part in path[:-1]:
            child = node.get(part)
            if child is None:
                child = node[part] = {}
            if not isinstance(child, dict):
                raise ConfigError(f"override {item!r}: {part!r} is not a section")
            node = child
        node[path[-1]] = value
    return data


def _format_validation_error(exc: ValidationError) -> str:
    lines = []
    for err in exc.errors():
        loc = ".".join(str(p) for p in err["loc"]) or "<root>"
        msg = err["msg"]
        if err["type"] == "extra_forbidden":
            msg = "unknown key"
        lines.append(f"{loc}: {msg.removeprefix('Value error, ')}")
    return "invalid configuration:\n  " + "\n  ".join(lines)


def config_from_dict(data: dict[str, Any]) -> AphiConfig:
    """Validate a raw dict into an :class:`AphiConfig` (errors as :class:`ConfigError`)."""
    try:
        return AphiConfig.model_validate(data)
    except ValidationError as exc:
        raise ConfigError(_format_validation_error(exc)) from None


def load_config(source: str | Path = "paper", overrides: list[str] | None = None) -> AphiConfig:
    """Load a preset by name (``"paper"``) or a TOML file, then apply ``key=value`` overrides.

    A file may start from a preset with a top-level ``base = "paper"`` key; its own entries
    override the preset's.
    """
    data = _read_source(source)
    base = data.pop("base", None)
    if base is not None:
        merged = _read_source(str(base))
        merged.pop("base", None)
        data = _deep_merge(merged, data)
    data = apply_overrides(data, list(overrides or []))
    return config_from_dict(data)


def _deep_merge(a: dict[str, Any], b: dict[str, Any]) -> dict[str, Any]:
    out = dict(a)
    for k, v in b.items():
        if isinstance(v, dict) and isinstance(out.get(k), dict):
            out[k] = _deep_merge(out[k], v)
        else:
            out[k] = v
    return out
