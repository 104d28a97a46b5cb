"""Which configuration entries the user set explicitly.

An entry is *explicit* when the user wrote it: in their own TOML file (not in the preset it
starts from), in a ``--set`` override, or by assigning it in Python
(``cfg.sensing.wrench_source = "observer"``). pydantic records the fields given to or assigned
on each model in ``model_fields_set``; :func:`mark_explicit` makes that record say exactly
what the user wrote after a load, and :func:`explicit_paths` reads it back as dotted paths.
Experiments use it to never replace a user's explicit setting with a value of their own
(:mod:`aphi.experiments.settings`).
"""

from __future__ import annotations

import difflib
import inspect
import typing
from typing import Any

from pydantic import BaseModel

__all__ = ["check_path", "closest_names_hint", "explicit_paths", "get_path", "is_explicit",
           "item_model_class", "leaf_paths", "mark_explicit", "model_class", "set_path"]


def leaf_paths(data: dict[str, Any], prefix: str = "") -> set[str]:
    """Dotted paths of the non-table entries of a raw TOML dict (a list of tables, such as
    ``[[experiments.hover_push.push]]``, is one entry; an empty table sets nothing)."""
    out: set[str] = set()
    for k, v in data.items():
        path = f"{prefix}{k}"
        if isinstance(v, dict):
            out |= leaf_paths(v, path + ".")
        else:
            out.add(path)
    return out


def mark_explicit(model: BaseModel, paths: set[str], prefix: str = "") -> None:
    """Set each nested model's ``model_fields_set`` to the fields on ``paths`` (in place)."""
    own = set()
    for name in type(model).model_fields:
        path = f"{prefix}{name}"
        value = getattr(model, name)
        below = any(p.startswith(path + ".") for p in paths)
        if path in paths or below:
            own.add(name)
        if isinstance(value, BaseModel):
            mark_explicit(value, paths if path not in paths else
                          paths | _all_paths(value, path + "."), path + ".")
    object.__setattr__(model, "__pydantic_fields_set__", own)


def _all_paths(model: BaseModel, prefix: str) -> set[str]:
    out: set[str] = set()
    for name in type(model).model_fields:
        value = getattr(model, name)
        out.add(f"{prefix}{name}")
        if isinstance(value, BaseModel):
            out |= _all_paths(value, f"{prefix}{name}.")
    return out


def explicit_paths(model: BaseModel, prefix: str = "") -> set[str]:
    """Dotted paths of the explicit leaf entries of ``model`` (see the module docstring)."""
    out: set[str] = set()
    for name in type(model).model_fields:
        value = getattr(model, name)
        path = f"{prefix}{name}"
        if isinstance(value, BaseModel):
            out |= explicit_paths(value, path + ".")
        elif name in model.model_fields_set:
            out.add(path)
    return out


def _parent(model: BaseModel, path: str) -> tuple[BaseModel, str]:
    parts = path.split(".")
    node: Any = model
    for part in parts[:-1]:
        node = getattr(node, part)
        if not isinstance(node, BaseModel):
            raise KeyError(f"{path}: {part!r} is not a section")
    if parts[-1] not in type(node).model_fields:
        raise KeyError(f"{path}: no such entry")
    return node, parts[-1]


def is_explicit(model: BaseModel, path: str) -> bool:
    """True if the user set the entry at the dotted ``path`` (or an entry below it)."""
    node, name = _parent(model, path)
    value = getattr(node, name)
    if isinstance(value, BaseModel):
        return bool(explicit_paths(value))
    return name in node.model_fields_set


def get_path(model: BaseModel, path: str) -> Any:
    node, name = _parent(model, path)
    return getattr(node, name)


def set_path(model: BaseModel, path: str, value: Any, explicit: bool = False) -> None:
    """Assign (with validation) the entry at ``path``; it stays non-explicit unless
    ``explicit`` (a value an experiment chose is not the user's)."""
    node, name = _parent(model, path)
    was = name in node.model_fields_set
    setattr(node, name, value)
    if not (explicit or was):
        node.model_fields_set.discard(name)


def model_class(annotation: Any) -> type[BaseModel] | None:
    """The model of a field that is a table (its annotation a model class), else None."""
    return annotation if inspect.isclass(annotation) and issubclass(annotation, BaseModel) \
        else None


def item_model_class(annotation: Any) -> type[BaseModel] | None:
    """The item model of a field that is an array of tables (``list[Model]``), else None."""
    if typing.get_origin(annotation) is list:
        args = typing.get_args(annotation)
        if len(args) == 1:
            return model_class(args[0])
    return None


def closest_names_hint(name: str, names: list[str]) -> str:
    """``"; did you mean a, b?"`` with the names closest to ``name``, or the list of all of
    them when none is close (the tail of an unknown-entry message)."""
    near = difflib.get_close_matches(name, names, n=3)
    return f"; did you mean {', '.join(near)}?" if near else \
        f"; its entries are {', '.join(sorted(names))}"


def check_path(path: str, root: type[BaseModel] | None = None) -> None:
    """KeyError (with the closest names) unless ``path`` names an entry of the configuration
    (a leaf or a section) of ``root`` (default :class:`~aphi.config.models.AphiConfig`)."""
    if root is None:
        from aphi.config.models import AphiConfig

        root = AphiConfig
    cls: type[BaseModel] | None = root
    done: list[str] = []
    for part in path.split("."):
        if cls is None:
            raise KeyError(f"{'.'.join(done)} is a value, not a section (in {path!r})")
        fields = cls.model_fields
        if part not in fields:
            where = ".".join(done) or "the configuration"
            raise KeyError(f"unknown config entry {path!r}: {where} has no {part!r}"
                           + closest_names_hint(part, list(fields)))
        cls = model_class(fields[part].annotation)
        done.append(part)
