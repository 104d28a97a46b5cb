"""Every parameter of the public API is documented (as python-control's tests do): for each
callable exported by ``aphi`` and each of its packages (their ``__all__``), and each public
method of an exported class, every parameter of its signature has an entry ``name : type`` in its
docstring (a class documents its constructor's parameters, a named tuple its fields)."""

from __future__ import annotations

import inspect
import re

import pytest

import aphi
import aphi.config
import aphi.control
import aphi.design
import aphi.experiments
import aphi.model
import aphi.report
import aphi.sensing
import aphi.sim
import aphi.sweep

MODULES = (aphi, aphi.config, aphi.control, aphi.design, aphi.experiments, aphi.model, aphi.report,
           aphi.sensing, aphi.sim, aphi.sweep)


def _targets():
    for mod in MODULES:
        for name in mod.__all__:
            obj = getattr(mod, name)
            if inspect.isclass(obj):
                if issubclass(obj, BaseException):
                    continue
                init = obj.__dict__.get("__init__") or obj.__dict__.get("__new__")
                if init is not None:
                    yield f"{mod.__name__}.{name}", init, obj.__doc__
                for m, f in vars(obj).items():
                    if not m.startswith("_") and inspect.isfunction(f):
                        yield f"{mod.__name__}.{name}.{m}", f, f.__doc__
            elif inspect.isfunction(obj):
                yield f"{mod.__name__}.{name}", obj, obj.__doc__


def _undocumented(func, doc: str | None) -> list[str]:
    params = [p for p in inspect.signature(func).parameters if p not in ("self", "cls")]
    doc = doc or ""
    return [p for p in params
            if not re.search(rf"^\s*(\w+\s*,\s*)*{re.escape(p)}(\s*,\s*\w+)*\s*:", doc, re.M)]


TARGETS = sorted(_targets(), key=lambda t: t[0])


@pytest.mark.parametrize("label,func,doc", TARGETS, ids=[t[0] for t in TARGETS])
def test_every_public_parameter_is_documented(label, func, doc):
    assert _undocumented(func, doc) == [], label


def test_the_check_sees_an_undocumented_parameter():
    def f(a, b, c=1):
        """Docs.

        Parameters
        ----------
        a, c : int
            Documented.
        """

    assert _undocumented(f, f.__doc__) == ["b"]
    assert len(TARGETS) > 20
