"""Sweeps: sampling, determinism across batch layouts and the Dask path, resume after an
interruption and after a killed worker, failing samples recorded, and bad specs."""

import json
import threading
from pathlib import Path

import numpy as np
import pytest

from aphi import ConfigError
from aphi.sweep import SweepSpec, load_spec, run_chunk, run_sweep, samples

SPEC = """
name = "t"
scenario = "hover-push"
overrides = ["sensing.noise.velocity_mps=0.02", "sensing.noise.wrench=[0.3,0.3,0.3,0,0,0]"]
sampling = "grid"
repeats = 2
chunk_size = 4
duration_s = 1.5
metrics = ["rms_position_error_m", "rms_di_force_N", "rms_co_force_N", "peak_pitch_rad"]
[[param]]
key = "idapbc.k_bar_T"
values = [0.0, 2.0, 4.0]
[[param]]
key = "idapbc.m_d"
values = [1.0, 1.49, -1.0]
"""


@pytest.fixture
def spec(tmp_path) -> SweepSpec:
    f = tmp_path / "s.toml"
    f.write_text(SPEC)
    return load_spec(f)


def _table(path: Path):
    import pyarrow.parquet as pq

    return pq.read_table(path / "samples.parquet").to_pylist()


def test_samples_grid_random_lhs(spec):
    rows = samples(spec)
    assert len(rows) == 3 * 3 * 2
    assert [r["seed"] for r in rows] == list(range(18))
    lhs = spec.model_copy(update={"sampling": "lhs", "n_samples": 10, "param": [
        spec.param[0].model_copy(update={"values": None, "low": 0.1, "high": 10.0, "log": True})]})
    x = np.array([r["idapbc.k_bar_T"] for r in samples(lhs) if r["seed"] % 2 == 0])
    strata = np.floor((np.log(x) - np.log(0.1)) / (np.log(100.0) / 10)).astype(int)
    assert sorted(strata) == sorted(set(strata))        # one sample per stratum


def test_sample_metrics_do_not_depend_on_the_batch(spec):
    rows = [r for r in samples(spec) if r["idapbc.m_d"] > 0][:6]
    js = spec.model_dump_json()
    together = run_chunk(js, rows)
    alone = [run_chunk(js, [r])[0] for r in rows]
    pairs = run_chunk(js, rows[:2]) + run_chunk(js, rows[2:])
    assert together == alone == pairs                   # bit for bit, any layout


def test_failures_are_recorded_and_do_not_stop_the_sweep(spec, tmp_path):
    res = run_sweep(spec, tmp_path / "out")
    bad = [r for r in res.rows if r["status"] != "ok"]
    assert len(bad) == 6 and all("idapbc.m_d" in r["error"] for r in bad)
    assert len(res.rows) == 18
    summary = json.loads((tmp_path / "out" / "summary.json").read_text())
    assert summary["ok"] == 12 and len(summary["failed"]) == 6
    # the disturbance claims of Sec. 2.4 in the table
    for r in res.rows:
        if r["status"] == "ok":
            assert (r["rms_di_force_N"] == 0.0) == (r["idapbc.k_bar_T"] == 0.0)
            assert (r["rms_co_force_N"] == 0.0) == (r["idapbc.m_d"] == 1.49)


def test_interrupted_sweep_resumes_to_the_same_table(spec, tmp_path):
    full = run_sweep(spec, tmp_path / "full")
    part = run_sweep(spec, tmp_path / "part", stop_after_chunks=2)
    assert part.computed == 2 and not (tmp_path / "part" / "samples.parquet").exists()
    with pytest.raises(ConfigError, match="--resume"):
        run_sweep(spec, tmp_path / "part")
    rest = run_sweep(spec, tmp_path / "part", resume=True)
    assert rest.computed == 3                            # only the missing chunks
    assert _table(tmp_path / "part") == _table(tmp_path / "full") == full.rows
    assert len({r["sample"] for r in rest.rows}) == len(rest.rows)   # no duplicates


@pytest.mark.slow
def test_dask_cluster_gives_the_same_table(spec, tmp_path):
    pytest.importorskip("dask.distributed")
    run_sweep(spec, tmp_path / "local")
    run_sweep(spec, tmp_path / "dask", workers=2)
    assert _table(tmp_path / "dask") == _table(tmp_path / "local")


@pytest.mark.slow
def test_killed_dask_worker_is_survived(spec, tmp_path):
    dd = pytest.importorskip("dask.distributed")
    cluster = dd.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                              host="127.0.0.1", dashboard_address=None)
    try:
        killed = threading.Event()

        def kill_one(done, total):
            if done >= 1 and not killed.is_set():
                killed.set()
                name = next(iter(cluster.workers))
                cluster.workers[name].process.process.kill()   # hard kill, mid-sweep

        res = run_sweep(spec, tmp_path / "k", scheduler=cluster.scheduler_address,
                        progress=kill_one)
        assert killed.is_set()
    finally:
        cluster.close()
    run_sweep(spec, tmp_path / "ref")
    assert res.rows == _table(tmp_path / "ref")


def test_bad_specs(tmp_path):
    f = tmp_path / "bad.toml"
    f.write_text(SPEC.replace('scenario = "hover-push"', 'scenario = "nope"'))
    with pytest.raises(ConfigError, match="not sweepable"):
        load_spec(f)
    f.write_text(SPEC.replace('"peak_pitch_rad"', '"magic"'))
    with pytest.raises(ConfigError, match="unknown metrics"):
        load_spec(f)
    f.write_text(SPEC.replace('sampling = "grid"', 'sampling = "random"'))
    with pytest.raises(ConfigError, match="n_samples"):
        load_spec(f)
