"""A run's log: named signals sampled at the control rate, saved as Parquet."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from aphi.sim.log_row import LOG_FIELDS, log_slices

__all__ = ["SimLog"]

_SLICES = log_slices()


class SimLog:
    """Signals of one run; ``log["eta"]`` is ``(n, 3)``, ``log["H_d"]`` is ``(n,)``.

    Names, widths and units: :data:`aphi.sim.log_row.LOG_FIELDS`.

    Parameters
    ----------
    data : ndarray
        The logged rows ``(n, LOG_WIDTH)``.
    status : str
        ``"ok"``, or why the run stopped.
    warnings : list of str or None
        Messages of the run (MuJoCo's warnings, for example).
    """

    def __init__(self, data: np.ndarray, status: str = "ok",
                 warnings: list[str] | None = None) -> None:
        self.data = data
        self.status = status
        self.warnings: list[str] = list(warnings or [])
        """What the physics engine reported during the run (MuJoCo's warnings)."""

    def __repr__(self) -> str:
        n = len(self)
        span = f"t = {self.t[0]:.4g} .. {self.t[-1]:.4g} s" if n else "empty"
        return (f"SimLog({n} rows, {span}, status={self.status!r}, {len(LOG_FIELDS)} signals: "
                f"{', '.join(self.names[:8])}, ...; units and frames: "
                "aphi.sim.log_schema.SIGNALS)")

    def copy(self) -> SimLog:
        """This log with its own copy of the data (a batch's logs are views of one array, which
        a kept view would keep alive whole)."""
        return SimLog(self.data.copy(), status=self.status, warnings=self.warnings)

    @property
    def names(self) -> list[str]:
        return [name for name, _ in LOG_FIELDS]

    def __getitem__(self, name: str) -> np.ndarray:
        if name not in _SLICES:
            raise KeyError(f"unknown signal {name!r}; signals: {self.names}")
        sl = _SLICES[name]
        col = self.data[:, sl]
        return col[:, 0] if sl.stop - sl.start == 1 else col

    @property
    def t(self) -> np.ndarray:
        return self["t"]

    def __len__(self) -> int:
        return int(self.data.shape[0])

    def columns(self) -> dict[str, np.ndarray]:
        cols: dict[str, np.ndarray] = {}
        for name, width in LOG_FIELDS:
            v = self[name]
            if width == 1:
                cols[name] = v
            else:
                for j in range(width):
                    cols[f"{name}_{j}"] = v[:, j]
        return cols

    def to_arrow(self, metadata: dict[str, str] | None = None) -> Any:
        """The log as a ``pyarrow.Table``: one float64 column per component, each with its
        field metadata (``unit``, ``frame``, ``description``, ``signal``, ``component``;
        :mod:`aphi.sim.log_schema`), and ``status`` (plus ``metadata``) on the schema.

        Parameters
        ----------
        metadata : dict of str to str, or None
            More key-value pairs for the schema's metadata.
        """
        import pyarrow as pa

        from aphi.sim.log_schema import column_fields

        fields, arrays = [], []
        for name, width in LOG_FIELDS:
            v = self.data[:, _SLICES[name]]
            for j, (col, meta) in enumerate(column_fields(name, width)):
                fields.append(pa.field(col, pa.float64(), metadata=meta))
                arrays.append(pa.array(np.ascontiguousarray(v[:, j]), type=pa.float64()))
        return pa.Table.from_arrays(arrays, schema=pa.schema(
            fields, metadata={"status": self.status, **(metadata or {})}))

    def to_pandas(self) -> Any:
        """The log as a ``pandas.DataFrame`` (columns as in the Parquet file; each column's
        unit, frame and description in ``df.attrs["columns"]``). Needs pandas."""
        try:
            import pandas  # noqa: F401
        except ImportError:
            raise ImportError("SimLog.to_pandas needs pandas: pip install pandas") from None
        from aphi.sim.log_schema import column_fields

        df = self.to_arrow().to_pandas()
        df.attrs["columns"] = {col: meta for name, width in LOG_FIELDS
                               for col, meta in column_fields(name, width)}
        df.attrs["status"] = self.status
        return df

    def to_parquet(self, path: str | Path, metadata: dict[str, str] | None = None) -> Path:
        """Write the log (:meth:`to_arrow`) atomically, with the provenance
        (:func:`aphi.provenance.provenance`) and ``metadata`` on the schema.

        Parameters
        ----------
        path : str or Path
            Where to write (replaced atomically).
        metadata : dict of str to str, or None
            More key-value pairs for the schema's metadata.
        """
        import io

        import pyarrow.parquet as pq

        from aphi._atomic import atomic_write_bytes
        from aphi.provenance import provenance

        table = self.to_arrow({"provenance": json.dumps(provenance()), **(metadata or {})})
        path = Path(path)
        buf = io.BytesIO()
        pq.write_table(table, buf)
        atomic_write_bytes(path, buf.getvalue())      # complete or absent, never half
        return path

    @classmethod
    def from_parquet(cls, path: str | Path) -> SimLog:
        import pyarrow.parquet as pq

        table = pq.read_table(path)
        cols = table.to_pydict()
        n = table.num_rows
        parts, missing = [], []
        for name, width in LOG_FIELDS:
            names = [name] if width == 1 else [f"{name}_{j}" for j in range(width)]
            if not all(c in cols for c in names):
                # a log of an earlier version, without this signal: NaN (not logged)
                missing.append(name)
                parts.append(np.full((n, width), np.nan))
                continue
            parts.append(np.stack([np.asarray(cols[c], dtype=float) for c in names], 1))
        meta = table.schema.metadata or {}
        out = cls(np.hstack(parts) if n else np.zeros((0, sum(w for _, w in LOG_FIELDS))),
                  status=meta.get(b"status", b"ok").decode())
        if missing:
            out.warnings.append("signals not in this log (written by an earlier version), "
                                f"read as NaN: {', '.join(missing)}")
        return out
