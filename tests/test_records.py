"""The loop's records: one field list per record, the generated views current, the state's
declared shapes what the loop gets, one class for one vehicle and for a batch."""

from __future__ import annotations

import subprocess
import sys
from typing import Annotated, NamedTuple

import numpy as np
import pytest

from aphi import _codegen
from aphi._numba_cache import sources_digest
from aphi._records import Field, allocate, array_fields, from_config, stack
from aphi.config import load_config
from aphi.model.plant import Body
from aphi.sim.params import SCHEDULED, SimParams, SimState
from aphi.sim.reference import hover_reference
from aphi.sim.scratch import LoopScratch
from aphi.sim.simulator import Scenario, build_params, build_state, delay_lines
from aphi.sim.views import state_at, vehicle_at


def test_the_generated_views_are_current():
    assert _codegen.TARGET.read_text() == _codegen.render(), (
        "src/aphi/sim/views.py is stale: run python -m aphi._codegen")


def test_the_generator_check_mode_sees_a_stale_module(tmp_path, monkeypatch):
    stale = tmp_path / "views.py"
    stale.write_text(_codegen.render().replace("def state_at", "def old_state_at"))
    monkeypatch.setattr(_codegen, "TARGET", stale)
    assert _codegen.main(["--check"]) == 1
    assert _codegen.main([]) == 0                   # writes it
    assert _codegen.main(["--check"]) == 0
    assert stale.read_text() == _codegen.render()


def test_the_generator_runs_as_a_module():
    out = subprocess.run([sys.executable, "-m", "aphi._codegen", "--check"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr


def test_every_state_and_scratch_field_declares_its_shape():
    for cls in (SimState, LoopScratch):
        spec = array_fields(cls)
        assert list(spec) == list(cls._fields)
        assert all(isinstance(f, Field) for f in spec.values())


def test_a_field_without_a_declaration_is_refused():
    class Bad(NamedTuple):
        a: Annotated[np.ndarray, Field((3,))]
        b: np.ndarray

    with pytest.raises(TypeError, match=r"Bad\.b"):
        array_fields(Bad)


def test_allocate_checks_what_it_is_given():
    with pytest.raises(TypeError, match="no field"):
        allocate(SimState, 2, {"B": 1, "L": 1, "S": 1}, nonsense=np.zeros(2))
    with pytest.raises(ValueError, match=r"SimState\.x"):
        allocate(SimState, 2, {"B": 1, "L": 1, "S": 1}, x=np.zeros((2, 3)))
    with pytest.raises(ValueError, match=r"SimState\.k"):
        allocate(SimState, 2, {"B": 1, "L": 1, "S": 1}, k=np.zeros(2))   # float, not int64


@pytest.fixture(scope="module")
def batch():
    cfgs = [load_config("paper", [f"seed={s}"]) for s in (1, 2)]
    cfgs.append(load_config("paper", ["seed=3", "sensing.state_source=estimated",
                                      "vehicle.rotors.enabled=true"]))
    scen = [Scenario(hover_reference(np.array([0.0, 0.0, -1.0])), 1.0)] * 3
    P = build_params(cfgs, scen)
    return cfgs, P, build_state(cfgs, scen, P)


def test_the_built_state_has_the_declared_shapes_and_dtypes(batch):
    cfgs, P, S = batch
    B, L = delay_lines(cfgs)
    sizes = {"B": B, "L": L, "S": P.ftp.sos.shape[1]}
    assert B > 1 and L >= 1                        # the estimated vehicle's delay line
    for name, f in array_fields(SimState).items():
        a = getattr(S, name)
        want = (3, *[sizes[d] if isinstance(d, str) else d for d in f.shape])
        assert a.shape == want, name
        assert a.dtype == np.dtype(f.dtype), name
        assert a.flags.c_contiguous, name


def test_one_vehicle_is_the_same_class_holding_views(batch):
    _, P, S = batch
    S = type(S)(*[a.copy() for a in S])
    st = state_at(S, 1)
    assert type(st) is SimState
    for name, f in array_fields(SimState).items():
        view, whole = getattr(st, name), getattr(S, name)
        assert view.shape == ((1,) if f.scalar else whole.shape[1:]), name
        assert np.shares_memory(view, whole), name
    st.x[2] = 7.5                                  # writes through to vehicle 1 only
    st.k[0] = 11
    assert S.x[1, 2] == 7.5 and S.x[0, 2] != 7.5 and S.x[2, 2] != 7.5
    assert list(S.k) == [0, 11, 0]
    V = vehicle_at(P, S, 2)
    assert type(V) is SimParams
    records = [(comp, getattr(V, comp), getattr(P, comp)) for comp in SimParams._fields]
    for law in P.laws._fields:                     # the laws' records, one level down
        records.append((f"laws.{law}", getattr(V.laws, law), getattr(P.laws, law)))
    assert any(c.startswith("laws.") for c, _, _ in records)
    for comp, one, whole in records:
        assert type(one) is type(whole), comp
        if comp == "laws":
            continue
        for field in type(whole)._fields:
            if comp == SCHEDULED[0] and field in SCHEDULED[1]:
                slot = SCHEDULED[1].index(field)
                assert np.shares_memory(getattr(one, field), S.gains[2, slot]), field
            np.testing.assert_array_equal(np.asarray(getattr(one, field)),
                                          np.asarray(getattr(whole, field))[2],
                                          err_msg=f"{comp}.{field}")


def test_the_kernel_cache_digest_sees_the_records_modules(tmp_path, monkeypatch):
    """The loop reads constants and record classes of modules without kernels (params,
    scratch): a change there must drop the compiled kernels too."""
    import aphi._numba_cache as nc

    root = tmp_path / "pkg"
    root.mkdir()
    (root / "records.py").write_text("# aphi-kernel-constants\nN = 3\n")
    (root / "other.py").write_text("N = 3\n")
    monkeypatch.setattr(nc, "_ROOT", root)
    before = sources_digest()
    (root / "other.py").write_text("N = 4\n")
    assert sources_digest() == before              # not read by kernels
    (root / "records.py").write_text("# aphi-kernel-constants\nN = 4\n")
    assert sources_digest() != before
    # a template that only mentions the decorator (the code generator's) is not a kernel
    before = sources_digest()
    (root / "gen.py").write_text('TEMPLATE = ["@njit(cache=True)", "def f(): pass"]\n')
    assert sources_digest() == before
    (root / "gen.py").write_text("from numba import njit\n\n\n@njit(cache=True)\ndef f():\n"
                                 "    return 1\n")
    assert sources_digest() != before


def test_a_changed_source_drops_the_kernels_numba_cached_below_numba_cache_dir(
        tmp_path, monkeypatch):
    """With ``NUMBA_CACHE_DIR`` numba does not mirror the source path below it: each source
    folder's kernels go to one folder named by the folder's name and a hash of its path. A
    changed digest must drop those (numba's own index would keep a kernel whose callee in
    another file changed), and nothing else of that folder (another package's kernels)."""
    import os
    import subprocess
    import sys

    import aphi._numba_cache as nc

    root = tmp_path / "pkg"
    (root / "sub").mkdir(parents=True)
    (root / "a.py").write_text("from numba import njit\n\n\n@njit(cache=True)\ndef f():\n"
                               "    return 1\n")
    (root / "sub" / "b.py").write_text("from numba import njit\n\n\n@njit(cache=True)\n"
                                       "def g():\n    return 2\n")
    cache = tmp_path / "cache"
    monkeypatch.setattr(nc, "_ROOT", root)
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(cache))
    # where numba itself puts them: compile both in a child with that cache folder
    code = ("import sys; sys.path.insert(0, sys.argv[1]); import a; from sub import b; "
            "a.f(); b.g()")
    subprocess.run([sys.executable, "-c", code, str(root)], check=True, timeout=300,
                   env={**os.environ, "NUMBA_CACHE_DIR": str(cache)})
    ours = sorted(cache.rglob("*.nbi"))
    assert len(ours) == 2
    theirs = cache / "otherpkg_0123" / "h-1.py311.nbi"
    theirs.parent.mkdir()
    theirs.write_text("not ours")
    nc.ensure_fresh_kernel_cache()                 # no stamp yet: a changed digest
    assert not any(f.exists() for f in ours)
    assert theirs.exists()


def test_the_control_step_runs_its_stages_in_the_listed_order():
    """control_input calls each stage of CONTROL_STAGES once, in that order, and nothing
    else (numba cannot loop over a tuple of kernels, so the calls are written out)."""
    import ast
    import inspect
    import textwrap

    from aphi.sim.stages import CONTROL_STAGES, control_input

    tree = ast.parse(textwrap.dedent(inspect.getsource(control_input.py_func)))
    body = tree.body[0]
    assert isinstance(body, ast.FunctionDef)
    calls = sorted((n for stmt in body.body for n in ast.walk(stmt) if isinstance(n, ast.Call)),
                   key=lambda n: (n.lineno, n.col_offset))
    called = [n.func.id if isinstance(n.func, ast.Name) else ast.unparse(n.func)
              for n in calls]
    assert called == [s.__name__ for s in CONTROL_STAGES]
    sig = [list(inspect.signature(s.py_func).parameters) for s in CONTROL_STAGES]
    assert all(p == ["V", "st", "k", "t", "sc"] for p in sig)


class Gyro(NamedTuple):
    """A toy component's record: a rate gyro with a scale factor and a bias."""

    scale: float
    bias: np.ndarray

    @classmethod
    def from_config(cls, cfg, scenario):
        """A scale factor off by the vehicle's mass in percent, the IMU's gyro noise as bias."""
        return Gyro(1.0 + 0.01 * cfg.vehicle.m,
                    np.full(3, cfg.sensing.imu.gyro_noise_std_radps))


class ToyParams(NamedTuple):
    body: Body
    gyro: Gyro


class ToyState(NamedTuple):
    x: Annotated[np.ndarray, Field((4,))]
    n: Annotated[np.ndarray, Field((), "i8")]
    inertia: Annotated[np.ndarray, Field((2, 3, 3), holds=("body", ("J", "J_inv")))]
    ring: Annotated[np.ndarray, Field(("B", 2))]


class ToyScratch(NamedTuple):
    a: Annotated[np.ndarray, Field((3,))]
    k: Annotated[np.ndarray, Field((2,), "i8")]


def test_a_toy_component_goes_through_the_documented_path(tmp_path, monkeypatch):
    """A new component is its record and its state's declaration: the generator writes its
    views (its record held in part by the state), the batch is allocated from the
    declaration, and one vehicle's records are views of the batch's, as for the loop's."""
    import importlib.util

    text = _codegen.render(ToyParams, ToyState, ToyScratch)
    assert "def gyro_at(b: Any, i: int) -> Gyro:" in text
    assert "def body_at(b: Any, i: int, s: np.ndarray) -> Body:" in text   # held in the state
    path = tmp_path / "toy_views.py"
    path.write_text(text)
    monkeypatch.syspath_prepend(str(tmp_path))
    spec = importlib.util.spec_from_file_location("toy_views", path)
    views = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(views)
    J = [np.diag([1.0, 2.0, 3.0]), np.diag([4.0, 5.0, 6.0])]
    P = ToyParams(stack([Body(1.0, 9.81, j, np.linalg.inv(j)) for j in J]),
                  stack([Gyro(1.01, np.zeros(3)), Gyro(0.99, np.ones(3))]))
    S = allocate(ToyState, 2, {"B": 5},
                 inertia=np.stack([np.stack([j, np.linalg.inv(j)]) for j in J]))
    assert S.ring.shape == (2, 5, 2) and S.n.dtype == np.int64
    V, st = views.vehicle_at(P, S, 1), views.state_at(S, 1)
    assert type(V) is ToyParams and type(V.gyro) is Gyro
    assert V.gyro.scale == 0.99 and np.array_equal(V.gyro.bias, np.ones(3))
    assert np.shares_memory(V.body.J, S.inertia[1, 0])
    np.testing.assert_array_equal(V.body.J_inv, np.linalg.inv(J[1]))
    st.n[0] = 3
    assert list(S.n) == [0, 3]
    sc = views.new_scratch()
    assert sc.a.shape == (3,) and sc.k.dtype == np.int64 and not sc.a.any()
    # built from the configuration by each record's own from_config, as the loop's are
    cfg = load_config("paper")
    one = from_config(ToyParams, cfg, None)
    assert one.body.m == cfg.vehicle.m and one.body.g == cfg.vehicle.g
    assert one.gyro.scale == 1.0 + 0.01 * cfg.vehicle.m
    np.testing.assert_array_equal(one.body.J, np.asarray(cfg.vehicle.M_qr))


class Bare(NamedTuple):
    x: float


class Holder(NamedTuple):
    bare: Bare


def test_every_component_record_builds_itself_from_the_configuration():
    """The loop's records come from their own ``from_config`` (no list of builders elsewhere);
    a record without one is refused by name."""
    from typing import get_type_hints

    for name, rec in get_type_hints(SimParams).items():
        assert callable(getattr(rec, "from_config", None)), name

    with pytest.raises(TypeError, match=r"Holder.bare: Bare has no from_config"):
        from_config(Holder, None, None)


def _views_reached_without_refcounting(sources: dict[str, str]) -> set[tuple[str, str]]:
    """``(kernel, view)`` pairs where a view kernel of :mod:`aphi.sim.views` is called, directly
    or through other kernels, from a kernel compiled without numba's reference counting
    (``_nrt=False``): a kernel that sets nothing inherits its caller's setting, and numba
    keeps one compiled version per argument types, so the views would be compiled without
    reference counting and then freed by a kernel that counts them (a heap corruption, seen
    once). Kernels are functions decorated with ``njit`` (bare, called, or as ``numba.njit``);
    calls are matched by the called name (``f(...)`` or ``mod.f(...)``) over ``sources``
    (module name -> source text), kernels of one name in several modules merged; a kernel that
    sets ``_nrt=True`` itself stops the walk."""
    import ast

    from aphi.sim import views

    def name_of(node: ast.expr) -> str:
        return node.id if isinstance(node, ast.Name) else getattr(node, "attr", "")

    view_names = set(views.__all__)
    nrt: dict[str, set[bool]] = {}           # kernel -> the _nrt values it sets (none: inherits)
    calls: dict[str, set[str]] = {}
    for text in sources.values():
        for node in ast.walk(ast.parse(text)):
            if not isinstance(node, ast.FunctionDef):
                continue
            for dec in node.decorator_list:
                head = dec.func if isinstance(dec, ast.Call) else dec
                if name_of(head) != "njit":
                    continue
                calls.setdefault(node.name, set()).update(
                    name_of(c.func) for c in ast.walk(node) if isinstance(c, ast.Call))
                for k in dec.keywords if isinstance(dec, ast.Call) else []:
                    if k.arg == "_nrt" and isinstance(k.value, ast.Constant):
                        nrt.setdefault(node.name, set()).add(bool(k.value.value))
    found: set[tuple[str, str]] = set()
    for root in (k for k, v in nrt.items() if False in v):
        seen, todo = {root}, [root]
        while todo:
            for callee in calls.get(todo.pop(), set()) - seen:
                if callee in view_names:
                    found.add((root, callee))
                elif callee in calls and True not in nrt.get(callee, set()):
                    seen.add(callee)
                    todo.append(callee)
    return found


def test_no_kernel_without_reference_counting_reaches_the_views():
    from pathlib import Path

    import aphi

    root = Path(aphi.__file__).parent
    sources = {str(p.relative_to(root)): p.read_text() for p in root.rglob("*.py")}
    assert _views_reached_without_refcounting(sources) == set()
    # and the check sees one that does (through a kernel that sets nothing)
    toy = ("@njit(cache=True, _nrt=False)\ndef period(P, S):\n    return helper(P, S)\n\n"
           "@njit\ndef helper(P, S):\n    return views.vehicle_view(P, S, 0)\n\n"
           "@numba.njit(_nrt=False)\ndef other(S):\n    return counted(S)\n\n"
           "@njit(_nrt=True)\ndef counted(S):\n    return state_view(S, 0)\n")
    # through a bare-decorated kernel and an attribute call; not through one that counts
    assert _views_reached_without_refcounting({"toy": toy}) == {("period", "vehicle_view")}
