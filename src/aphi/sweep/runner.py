"""Running sweeps: chunks of samples advanced side by side in the compiled batched loop, in
process or on a Dask cluster; finished chunks are written as they complete and a sweep
resumes from them.

Output folder::

    spec.json                        the spec that produced it (checked on --resume)
    chunks/chunk_00000.parquet ...   one file per finished chunk (written atomically)
    samples.parquet  (or .csv)       all rows, sorted by sample, once the sweep is complete
    *.png                            figures (from the command line)
    summary.json                     written last: counts, failures, per-metric statistics,
                                     and the SHA-256 of every output file

Every row records ``config_sha256``, a hash of the fully resolved configuration of its sample
(base file, overrides, parameter values, seed) and of the scenario; ``--resume`` recomputes it
for every sample and refuses chunks computed with another configuration, so a table never
mixes two. A chunk file that cannot be read (a truncated write) or that holds other samples
is named and recomputed.

Before any sample runs, the whole sweep is checked: the spec, every sample's configuration
(an invalid combination becomes a row with status ``invalid``; a sweep in which no sample is
valid is refused), the log size of a chunk, the output folder and the Dask scheduler.
"""

from __future__ import annotations

import hashlib
import json
import time
from collections.abc import Callable, Iterable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from aphi.config.loader import ConfigError
from aphi.config.models import AphiConfig
from aphi.provenance import provenance
from aphi.sweep.cluster import dask_client, scheduler_address
from aphi.sweep.folder import SweepFolder
from aphi.sweep.scenarios import METRICS, SCENARIOS
from aphi.sweep.spec import SweepSpec, base_config, base_layers, sample_config, samples

__all__ = ["SweepResult", "base_config", "config_sha256", "run_chunk", "run_sweep",
           "sample_config"]

Progress = Callable[[int, int], None]


def config_sha256(spec: SweepSpec, cfg: AphiConfig) -> str:
    """SHA-256 of what determines a sample's run: its resolved configuration and the
    scenario (name, duration, log decimation)."""
    blob = json.dumps({"config": cfg.model_dump(mode="json"), "scenario": spec.scenario,
                       "duration_s": spec.duration_s, "log_every": spec.log_every},
                      sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()


Prepared = tuple[dict[str, Any], AphiConfig | None, str]
"""``(row, its config or None if invalid, its config hash or the error)``."""


def _prepare(spec: SweepSpec, rows: list[dict[str, Any]], base_json: str | None
             ) -> list[Prepared]:
    """The :data:`Prepared` record of every row."""
    base = base_layers(spec, base_json)
    out: list[Prepared] = []
    for row in rows:
        try:
            cfg = sample_config(spec, row, base)
            SCENARIOS[spec.scenario](cfg, spec.duration_s)
        except (ConfigError, ValueError) as exc:
            out.append((row, None, str(exc)))
            continue
        out.append((row, cfg, config_sha256(spec, cfg)))
    return out


def _first_valid(spec: SweepSpec, rows: list[dict[str, Any]], base_json: str | None
                 ) -> AphiConfig | None:
    """The configuration of the first valid sample of ``rows`` (None if none is valid)."""
    base = base_layers(spec, base_json)
    for row in rows:
        try:
            cfg = sample_config(spec, row, base)
            SCENARIOS[spec.scenario](cfg, spec.duration_s)
        except (ConfigError, ValueError):
            continue
        return cfg
    return None


def run_chunk(spec_json: str, rows: list[dict[str, Any]], base_json: str | None = None
              ) -> list[dict[str, Any]]:
    """Run one chunk of samples as one batch; every row comes back with its metrics or its
    error (an invalid combination or a diverged run does not stop the chunk).

    Parameters
    ----------
    spec_json : str
        The sweep's spec (JSON; what a Dask worker receives).
    rows : list of dict
        The chunk's samples (:func:`~aphi.sweep.spec.samples`).
    base_json : str or None
        A full configuration (JSON) instead of the spec's base.
    """
    from aphi.sim.simulator import simulate_batch

    spec = SweepSpec.model_validate_json(spec_json)
    out: list[dict[str, Any]] = []
    empty: dict[str, Any] = dict.fromkeys(spec.metrics)
    cfgs, scenarios, ok_rows = [], [], []
    for row, cfg, info in _prepare(spec, rows, base_json):
        if cfg is None:
            out.append({**row, "status": "invalid", "error": info, "config_sha256": None,
                        **empty})
            continue
        sc = SCENARIOS[spec.scenario](cfg, spec.duration_s)
        sc.log_every = spec.log_every
        cfgs.append(cfg)
        scenarios.append(sc)
        ok_rows.append((row, info))
    if cfgs:
        logs = simulate_batch(cfgs, scenarios, raise_on_failure=False)
        for (row, digest), cfg, log in zip(ok_rows, cfgs, logs, strict=True):
            if log.status != "ok":
                out.append({**row, "status": "failed", "error": log.status,
                            "config_sha256": digest, **empty})
                continue
            res = {**row, "status": "ok", "error": "", "config_sha256": digest}
            for name in spec.metrics:
                res[name] = float(METRICS[name](cfg, log))
            out.append(res)
    return sorted(out, key=lambda r: r["sample"])


def _chunks(rows: list[dict[str, Any]], size: int) -> list[list[dict[str, Any]]]:
    return [rows[i: i + size] for i in range(0, len(rows), size)]


def _stored(v: Any) -> Any:
    """A value as a table stores it (lists and tables as their JSON text)."""
    return json.dumps(v) if isinstance(v, list | dict) else v


def _table_bytes(rows: list[dict[str, Any]]) -> bytes:
    import io

    import pyarrow as pa
    import pyarrow.parquet as pq

    cols: dict[str, list[Any]] = {}
    for r in rows:
        for k in r:
            cols.setdefault(k, [])
    for r in rows:
        for k in cols:
            cols[k].append(_stored(r.get(k)))
    buf = io.BytesIO()
    pq.write_table(pa.table(cols), buf)
    return buf.getvalue()


def _read_table(path: Path) -> list[dict[str, Any]]:
    import pyarrow.parquet as pq

    return pq.read_table(path).to_pylist()


class SweepResult:
    """A sweep's rows.

    Parameters
    ----------
    out : Path
        The sweep's folder.
    rows : list of dict
        One row per sample: its parameters, metrics or error.
    computed : int
        Chunks this call computed (the rest were found on disk).
    notices : list of str or None
        What the run found and handled (for example a truncated chunk it recomputed).
    """

    def __init__(self, out: Path, rows: list[dict[str, Any]], computed: int,
                 notices: list[str] | None = None) -> None:
        self.out = out
        self.rows = rows
        self.computed = computed
        """How many chunks this call computed (the rest were found on disk)."""
        self.notices = notices or []
        """What the run found and handled (e.g. a truncated chunk it recomputed)."""

    @property
    def complete(self) -> bool:
        return (self.out / "summary.json").exists()

    def column(self, name: str) -> np.ndarray:
        """The column ``name`` (a parameter or metric) over the rows, as floats (NaN: none).

        Parameters
        ----------
        name : str
            A parameter key or metric name.
        """
        return np.array([r.get(name) for r in self.rows], dtype=float)


def _verify_chunk(folder: SweepFolder, i: int, expected: list[Prepared]) -> str | None:
    """None if the chunk file holds exactly the expected samples computed with the same
    configurations; ``"corrupt: ..."`` if it must be recomputed (its bytes do not match the
    checksum listed when it was written, it cannot be read, or it holds other samples);
    raises ConfigError if it was computed with another configuration."""
    rel = f"chunks/chunk_{i:05d}.parquet"
    path = folder.out / rel
    if not folder.intact(rel):
        return f"corrupt: {path.name} does not match the checksum aphi wrote for it"
    try:
        rows = _read_table(path)
    except Exception as exc:  # pyarrow raises many kinds of errors for a damaged file
        return f"corrupt: {path.name} cannot be read ({type(exc).__name__}: {exc})"
    if [r.get("sample") for r in rows] != [row["sample"] for row, _, _ in expected]:
        return f"corrupt: {path.name} holds other samples than chunk {i}"
    for r, (row, cfg, info) in zip(rows, expected, strict=True):
        if any(r.get(k) != _stored(v) for k, v in row.items()):
            return f"corrupt: {path.name} sample {row['sample']} has other parameter values"
        want = info if cfg is not None else None
        if r.get("config_sha256") != want:
            raise ConfigError(
                f"{path} (sample {row['sample']}) was computed with another configuration "
                "than this spec gives now (its base file or the presets changed, or it was "
                "written by an older aphi): resuming would mix two configurations in one "
                "table; start a new --out")
    return None


MIN_LOGGED = 10
"""The fewest logged samples per run from which a sweep computes its metrics."""

def run_sweep(
    spec: SweepSpec,
    out: Path,
    resume: bool = False,
    workers: int = 0,
    scheduler: str | None = None,
    csv: bool = False,
    progress: Progress | None = None,
    stop_after_chunks: int | None = None,
    base_json: str | None = None,
    figures: bool = False,
    wait_workers_s: float = 60.0,
) -> SweepResult:
    """Run (or resume) a sweep into ``out`` (the scheduler address is checked before the
    folder is touched).

    Parameters
    ----------
    spec : SweepSpec
        The validated spec.
    out : Path
        The sweep's folder (aphi's own or new).
    resume, csv, figures : bool
        Go on from the chunks on disk; also write ``results.csv``; also draw each metric.
    workers : int
        ``> 0``: a local Dask cluster of that many processes; 0: in process.
    scheduler : str or None
        The address of a running Dask scheduler (instead of ``workers``).
    progress : callable or None
        ``progress(done, total)`` after each chunk.
    stop_after_chunks : int or None
        Stop early (to test resuming).
    base_json : str or None
        A full configuration (JSON) to start from instead of ``spec.base``.
    wait_workers_s : float
        How long a scheduler may have no worker before the sweep is refused (s).
    """
    out = Path(out)
    spec_json = spec.model_dump_json()
    if scheduler:
        scheduler_address(scheduler)
    pre = _precheck(spec, base_json)
    folder = SweepFolder(out, spec.name)
    folder.open(resume, spec_json)
    try:
        return _run_sweep(spec, folder, spec_json, pre, workers, scheduler, csv, progress,
                          stop_after_chunks, base_json, figures, wait_workers_s)
    finally:
        folder.close()


def _precheck(spec: SweepSpec, base_json: str | None
              ) -> tuple[list[list[dict[str, Any]]], list[Prepared]]:
    """``(chunks, the first chunk prepared)`` after every check that needs no folder:
    a valid sample exists, enough samples are logged, a chunk's log fits in memory."""
    rows = samples(spec)
    chunks = _chunks(rows, spec.chunk_size)
    # the first chunk's configurations (for the log size) and, if none of them is valid,
    # the first valid sample anywhere: samples are validated chunk by chunk, never all at once
    first_prepared = _prepare(spec, chunks[0], base_json)
    first = [c for _, c, _ in first_prepared if c is not None]
    if not first:
        found = _first_valid(spec, rows[len(chunks[0]):], base_json)
        if found is None:
            raise ConfigError(f"sweep {spec.name}: no sample has a valid configuration; the "
                              f"first: {first_prepared[0][2]}")
        first = [found] * len(chunks[0])
    from aphi.sim.simulator import check_run_size

    scen = [SCENARIOS[spec.scenario](c, spec.duration_s) for c in first]
    for s in scen:
        s.log_every = spec.log_every
    n_logged = round(scen[0].duration_s * first[0].rates.control_hz) // spec.log_every
    if n_logged < MIN_LOGGED:
        raise ConfigError(
            f"sweep {spec.name}: log_every = {spec.log_every} keeps {n_logged} samples of a "
            f"{scen[0].duration_s:g} s run at {first[0].rates.control_hz:g} Hz; the metrics "
            f"need at least {MIN_LOGGED}: lower log_every or lengthen duration_s")
    try:
        check_run_size(first, scen)
    except ValueError as exc:
        raise ConfigError(f"sweep {spec.name}, one chunk of {len(first)} samples: {exc}"
                          ) from None
    return chunks, first_prepared


def _run_sweep(spec: SweepSpec, folder: SweepFolder, spec_json: str,
               pre: tuple[list[list[dict[str, Any]]], list[Prepared]],
               workers: int,
               scheduler: str | None, csv: bool, progress: Progress | None,
               stop_after_chunks: int | None, base_json: str | None, figures: bool,
               wait_workers_s: float) -> SweepResult:
    out = folder.out
    chunks, first_prepared = pre
    notices: list[str] = []
    todo = []
    for i in range(len(chunks)):
        rel = f"chunks/chunk_{i:05d}.parquet"
        if not folder.has(rel):
            todo.append(i)
            continue
        expected = first_prepared if i == 0 else _prepare(spec, chunks[i], base_json)
        why = _verify_chunk(folder, i, expected)
        if why is not None:
            notices.append(f"{why}; recomputing it")
            folder.remove(rel)
            todo.append(i)
    client, cluster = dask_client(workers, scheduler, wait_workers_s)
    folder.write("spec.json", spec_json.encode("utf-8"))
    if todo:                        # a table that is being redone is not done
        for name in ("summary.json", "samples.parquet", "samples.csv"):
            folder.remove(name)
    done = len(chunks) - len(todo)
    if progress:
        progress(done, len(chunks))
    computed = 0
    try:
        for i, result in _execute(spec_json, base_json, chunks, todo, client):
            folder.write(f"chunks/chunk_{i:05d}.parquet", _table_bytes(result))
            computed += 1
            done += 1
            if progress:
                progress(done, len(chunks))
            if stop_after_chunks is not None and computed >= stop_after_chunks:
                break
    finally:
        if client is not None:
            client.close()
        if cluster is not None:
            cluster.close()
    all_rows: list[dict[str, Any]] = []
    for i in range(len(chunks)):
        f = out / "chunks" / f"chunk_{i:05d}.parquet"
        if f.exists():
            all_rows += _read_table(f)
    all_rows.sort(key=lambda r: r["sample"])
    if done == len(chunks):
        _finish(spec, all_rows, folder, csv, figures)
    return SweepResult(out, all_rows, computed, notices)


def _execute(spec_json: str, base_json: str | None, chunks: list[list[dict[str, Any]]],
             todo: list[int], client: Any) -> Iterator[tuple[int, list[dict[str, Any]]]]:
    if client is None:
        for i in todo:
            yield i, run_chunk(spec_json, chunks[i], base_json)
        return
    from dask.distributed import as_completed

    tag = hashlib.sha256((spec_json + (base_json or "")).encode()).hexdigest()[:12]
    futures = {client.submit(run_chunk, spec_json, chunks[i], base_json,
                             key=f"aphi-chunk-{i}-{tag}", retries=2): i for i in todo}
    for fut in as_completed(futures):
        yield futures[fut], fut.result()


def _finish(spec: SweepSpec, rows: list[dict[str, Any]], folder: SweepFolder, csv: bool,
            figures: bool) -> None:
    """Write the table, the figures and, last, the summary (the mark of a complete sweep)."""
    files = ["samples.parquet"]
    folder.write("samples.parquet", _table_bytes(rows))
    if csv:
        folder.write("samples.csv", _csv_text(rows).encode("utf-8"))
        files.append("samples.csv")
    if figures:
        from aphi.sweep.plots import sweep_figures

        files += sweep_figures(spec, rows, folder.out, before=folder.will_write,
                               after=folder.wrote)
    _write_summary(spec, rows, folder, files)
    folder.complete()


def _csv_text(rows: list[dict[str, Any]]) -> str:
    import csv as _csv
    import io

    keys: list[str] = []
    for r in rows:
        keys += [k for k in r if k not in keys]
    buf = io.StringIO()
    w = _csv.DictWriter(buf, fieldnames=keys)
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


def _write_summary(spec: SweepSpec, rows: list[dict[str, Any]], folder: SweepFolder,
                   files: Iterable[str]) -> None:
    ok = [r for r in rows if r["status"] == "ok"]
    stats = {}
    for m in spec.metrics:
        v = np.array([r[m] for r in ok], dtype=float)
        stats[m] = ({"min": float(v.min()), "mean": float(v.mean()), "max": float(v.max())}
                    if v.size else None)
    digests = {f: folder.manifest["files"][f]["sha256"] for f in files}
    summary = {"name": spec.name, "status": "complete", "samples": len(rows), "ok": len(ok),
               "failed": [{"sample": r["sample"], "status": r["status"], "error": r["error"]}
                          for r in rows if r["status"] != "ok"],
               "metrics": stats, "files": digests,
               "written": time.strftime("%Y-%m-%dT%H:%M:%S"),
               "provenance": provenance(spec)}
    folder.write("summary.json", json.dumps(summary, indent=2).encode("utf-8"))
