"""Logs a person and another tool can read: every signal described (unit, frame, meaning,
components), the description on every Parquet column, the schema page generated from it,
a pandas view, a readable repr, and the provenance of every output."""

from __future__ import annotations

import importlib.util
import json
import sys
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from aphi import load_config
from aphi.provenance import config_sha256, provenance
from aphi.sim import Scenario, simulate
from aphi.sim.log import SimLog
from aphi.sim.log_schema import SIGNALS
from aphi.sim.loop import LOG_FIELDS

ROOT = Path(__file__).resolve().parents[1]


def test_every_logged_signal_is_described_with_its_components():
    assert [n for n, _ in LOG_FIELDS] == list(SIGNALS)          # none missing, none extra
    for name, width in LOG_FIELDS:
        s = SIGNALS[name]
        assert s.description.strip(), name
        assert len(s.components) == (0 if width == 1 else width), name
        assert isinstance(s.unit, str) or len(s.unit) == width, name
        if width > 1:
            assert s.frame, name


@pytest.fixture(scope="module")
def log() -> SimLog:
    cfg = load_config("paper")
    return simulate(cfg, Scenario.hover(cfg, 0.3, wrenches=cfg.experiments.hover_push.push))


def test_parquet_columns_carry_unit_frame_and_description(log, tmp_path):
    path = log.to_parquet(tmp_path / "log.parquet")
    schema = pq.read_schema(path)
    assert len(schema) == sum(w for _, w in LOG_FIELDS)
    meta = {f.name: {k.decode(): v.decode() for k, v in f.metadata.items()} for f in schema}
    assert meta["w_ext_3"] == {"unit": "N m", "frame": "world force, body torque",
                               "description": SIGNALS["w_ext"].description,
                               "signal": "w_ext", "component": "tau_x"}
    assert meta["w_ext_0"]["unit"] == "N" and meta["p_2"]["component"] == "z"
    assert all(m["unit"] and m["description"] for m in meta.values())
    # a reader that knows nothing of aphi gets the same numbers back
    table = pq.read_table(path)
    np.testing.assert_array_equal(np.asarray(table.column("eta_1")), log["eta"][:, 1])
    back = SimLog.from_parquet(path)
    np.testing.assert_array_equal(np.nan_to_num(back.data), np.nan_to_num(log.data))
    prov = json.loads(schema.metadata[b"provenance"])
    assert prov["versions"]["aphi"] and prov["versions"]["numpy"] == np.__version__


def test_the_log_schema_page_is_generated_from_the_schema():
    spec = importlib.util.spec_from_file_location("log_schema_page",
                                                  ROOT / "docs" / "scripts" / "log_schema.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    assert (ROOT / "docs" / "log-schema.md").read_text() == mod.page(), \
        "regenerate: python docs/scripts/log_schema.py > docs/log-schema.md"


def test_pandas_view_and_repr(log):
    pytest.importorskip("pandas")
    df = log.to_pandas()
    assert df.shape == (len(log), sum(w for _, w in LOG_FIELDS))
    np.testing.assert_array_equal(df["f_normal"].to_numpy(), log["f_normal"])
    assert df.attrs["columns"]["rotor_speed_2"]["unit"] == "rad/s"
    text = repr(log)
    assert f"{len(log)} rows" in text and "status='ok'" in text and "0.3 s" in text


def test_provenance_names_versions_config_and_command():
    cfg = load_config("paper")
    prov = provenance(cfg)
    assert prov["command"] == list(sys.argv)
    assert prov["config_sha256"] == config_sha256(cfg.model_dump(mode="json"))
    other = load_config("paper", ["idapbc.k_d=2"])
    assert config_sha256(other) != prov["config_sha256"]
    assert config_sha256(load_config("paper")) == prov["config_sha256"]
    git = prov["git"]
    if git is not None:                       # a checkout (the tests run from one in CI)
        assert len(git["commit"]) == 40 and isinstance(git["dirty"], bool)
