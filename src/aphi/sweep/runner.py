"""Running sweeps: chunks of samples advanced side by side in the compiled batched loop, in
process or on a Dask cluster; finished chunks are written as they complete and a sweep
resumes from them.

Output folder::

    chunks/chunk_00000.parquet ...   one file per finished chunk (written atomically)
    samples.parquet  (or .csv)       all rows, sorted by sample, once the sweep is complete
    summary.json                     counts, failures, per-metric statistics
    spec.json                        the spec that produced it (checked on --resume)
"""

from __future__ import annotations

import copy
import json
import os
import time
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.loader import ConfigError, _deep_merge, _read_source, apply_overrides
from aphi.config.loader import config_from_dict as _validate
from aphi.sweep.scenarios import METRICS, SCENARIOS
from aphi.sweep.spec import SweepSpec, samples

__all__ = ["SweepResult", "run_chunk", "run_sweep"]

Progress = Callable[[int, int], None]


def _base_dict(spec: SweepSpec) -> dict[str, Any]:
    data = _read_source(spec.base)
    base = data.pop("base", None)
    if base is not None:
        data = _deep_merge(_read_source(str(base)), data)
    return apply_overrides(data, list(spec.overrides))


def _value_literal(v: Any) -> str:
    """A sample value as a TOML literal for an override (JSON numbers, strings and arrays
    are valid TOML)."""
    return json.dumps(v)


def sample_config(spec: SweepSpec, row: dict[str, Any], base: dict[str, Any] | None = None):
    """The validated config of one sample (raises ConfigError for an invalid combination)."""
    data = copy.deepcopy(_base_dict(spec) if base is None else base)
    over = [f"{p.key}={_value_literal(row[p.key])}" for p in spec.param]
    over.append(f"seed={int(row['seed'])}")
    return _validate(apply_overrides(data, over))


def run_chunk(spec_json: str, rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Run one chunk of samples as one batch; every row comes back with its metrics or its
    error (an invalid combination or a diverged run does not stop the chunk)."""
    import warnings

    from aphi.sim.simulator import simulate_batch

    spec = SweepSpec.model_validate_json(spec_json)
    base = _base_dict(spec)
    out: list[dict[str, Any]] = []
    empty: dict[str, Any] = {name: None for name in spec.metrics}
    cfgs, scenarios, ok_rows = [], [], []
    for row in rows:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                cfg = sample_config(spec, row, base)
            sc = SCENARIOS[spec.scenario](cfg, spec.duration_s)
            sc.log_every = spec.log_every
        except (ConfigError, ValueError) as exc:
            out.append({**row, "status": "invalid", "error": str(exc), **empty})
            continue
        cfgs.append(cfg)
        scenarios.append(sc)
        ok_rows.append(row)
    if cfgs:
        logs = simulate_batch(cfgs, scenarios, raise_on_failure=False)
        for row, cfg, log in zip(ok_rows, cfgs, logs, strict=True):
            if log.status != "ok":
                out.append({**row, "status": "failed", "error": log.status, **empty})
                continue
            res = {**row, "status": "ok", "error": ""}
            for name in spec.metrics:
                res[name] = float(METRICS[name](cfg, log))
            out.append(res)
    return sorted(out, key=lambda r: r["sample"])


def _chunks(rows: list[dict[str, Any]], size: int) -> list[list[dict[str, Any]]]:
    return [rows[i: i + size] for i in range(0, len(rows), size)]


def _write_table(rows: list[dict[str, Any]], path: Path) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    tmp = path.with_suffix(path.suffix + ".tmp")
    cols: dict[str, list[Any]] = {}
    for r in rows:
        for k in r:
            cols.setdefault(k, [])
    for r in rows:
        for k in cols:
            v = r.get(k)
            cols[k].append(json.dumps(v) if isinstance(v, list | dict) else v)
    pq.write_table(pa.table(cols), tmp)
    os.replace(tmp, path)                     # a chunk file is either complete or absent


def _read_table(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


class SweepResult:
    def __init__(self, out: Path, rows: list[dict[str, Any]], computed: int) -> None:
        self.out = out
        self.rows = rows
        self.computed = computed
        """How many chunks this call computed (the rest were found on disk)."""

    def column(self, name: str) -> np.ndarray:
        return np.array([r.get(name) for r in self.rows], dtype=float)


def run_sweep(
    spec: SweepSpec,
    out: Path,
    resume: bool = False,
    workers: int = 0,
    scheduler: str | None = None,
    csv: bool = False,
    progress: Progress | None = None,
    stop_after_chunks: int | None = None,
) -> SweepResult:
    """Run (or resume) a sweep into ``out``. ``workers > 0`` starts a local Dask cluster of
    that many worker processes; ``scheduler`` connects to a running one; neither: in process.
    ``stop_after_chunks`` stops early (used to test resuming)."""
    out.mkdir(parents=True, exist_ok=True)
    chunk_dir = out / "chunks"
    chunk_dir.mkdir(exist_ok=True)
    spec_json = spec.model_dump_json()
    stamp = out / "spec.json"
    if stamp.exists() and not resume and any(chunk_dir.glob("chunk_*.parquet")):
        raise ConfigError(f"{out} already holds a sweep; pass --resume to continue it or "
                          "choose another --out")
    if resume and stamp.exists() and json.loads(stamp.read_text()) != json.loads(spec_json):
        raise ConfigError(f"{out} holds a different sweep spec; cannot resume it with this one")
    stamp.write_text(spec_json)
    rows = samples(spec)
    chunks = _chunks(rows, spec.chunk_size)
    todo = [i for i in range(len(chunks))
            if not (chunk_dir / f"chunk_{i:05d}.parquet").exists()]
    done = len(chunks) - len(todo)
    if progress:
        progress(done, len(chunks))
    computed = 0
    for i, result in _execute(spec_json, chunks, todo, workers, scheduler):
        _write_table(result, chunk_dir / f"chunk_{i:05d}.parquet")
        computed += 1
        done += 1
        if progress:
            progress(done, len(chunks))
        if stop_after_chunks is not None and computed >= stop_after_chunks:
            break
    all_rows: list[dict[str, Any]] = []
    for i in range(len(chunks)):
        f = chunk_dir / f"chunk_{i:05d}.parquet"
        if f.exists():
            all_rows += _read_table(f)
    all_rows.sort(key=lambda r: r["sample"])
    if done == len(chunks):
        _write_table(all_rows, out / "samples.parquet")
        if csv:
            _write_csv(all_rows, out / "samples.csv")
        _write_summary(spec, all_rows, out / "summary.json")
    return SweepResult(out, all_rows, computed)


def _execute(spec_json: str, chunks: list[list[dict[str, Any]]], todo: list[int],
             workers: int, scheduler: str | None) -> Iterable[tuple[int, list[dict[str, Any]]]]:
    if not workers and not scheduler:
        for i in todo:
            yield i, run_chunk(spec_json, chunks[i])
        return
    from dask.distributed import Client, LocalCluster, as_completed

    cluster = None
    if scheduler:
        client = Client(scheduler)
    else:
        cluster = LocalCluster(n_workers=workers, threads_per_worker=1, processes=True,
                               host="127.0.0.1", dashboard_address=None)
        client = Client(cluster)
    try:
        futures = {client.submit(run_chunk, spec_json, chunks[i], key=f"aphi-chunk-{i}-"
                                 f"{hash(spec_json) & 0xFFFFFFFF:x}", retries=2): i
                   for i in todo}
        for fut in as_completed(futures):
            yield futures[fut], fut.result()
    finally:
        client.close()
        if cluster is not None:
            cluster.close()


def _write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    import csv as _csv

    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    with path.open("w", newline="") as fh:
        w = _csv.DictWriter(fh, fieldnames=keys)
        w.writeheader()
        for r in rows:
            w.writerow(r)


def _write_summary(spec: SweepSpec, rows: list[dict[str, Any]], path: Path) -> None:
    ok = [r for r in rows if r["status"] == "ok"]
    stats = {}
    for m in spec.metrics:
        v = np.array([r[m] for r in ok], dtype=float)
        stats[m] = ({"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}
                    if v.size else None)
    summary = {"name": spec.name, "samples": len(rows), "ok": len(ok),
               "failed": [{"sample": r["sample"], "status": r["status"], "error": r["error"]}
                          for r in rows if r["status"] != "ok"],
               "metrics": stats, "written": time.strftime("%Y-%m-%dT%H:%M:%S")}
    path.write_text(json.dumps(summary, indent=2))
