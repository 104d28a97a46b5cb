"""``index.html`` for ``aphi reproduce``: per experiment, its figures, metrics and the paper's
claims beside what was measured. Plain HTML, no external assets."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from aphi.report.outputs import atomic_write_text

__all__ = ["write_index"]

_STYLE = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.3em .6em;text-align:left;vertical-align:top}
th{background:#f4f4f4} .ok{color:#1a7f37;font-weight:600} .no{color:#b42318;font-weight:600}
.nt{color:#8a6d00;font-weight:600}
img{max-width:100%;border:1px solid #eee;margin:.5em 0} code{background:#f4f4f4;padding:0 .2em}
"""


_CLASS = {"holds": "ok", "does not hold": "no", "not tested": "nt"}


def _status(claim: dict[str, Any]) -> str:
    if "status" in claim:
        return str(claim["status"])
    return {True: "holds", False: "does not hold", None: "not tested"}[claim.get("holds")]


def _not_measured(metrics: dict[str, Any]) -> str:
    """The reasons of the metrics that are null."""
    items = []
    for case, m in metrics.items():
        if isinstance(m, dict) and isinstance(m.get("not_measured"), dict):
            for k, why in m["not_measured"].items():
                items.append(f"<li><code>{html.escape(case)}.{html.escape(k)}</code>: not "
                             f"measured: {html.escape(str(why))}</li>")
    if isinstance(metrics.get("not_measured"), dict):
        for k, why in metrics["not_measured"].items():
            items.append(f"<li><code>{html.escape(k)}</code>: not measured: "
                         f"{html.escape(str(why))}</li>")
    return f"<ul>{''.join(items)}</ul>" if items else ""


def _fmt(v: Any) -> str:
    if v is None:
        return "—"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, list):
        if v and all(isinstance(r, list) for r in v) and len(v) == 3:
            diag = [v[i][i] for i in range(3)]
            off = any(v[i][j] for i in range(3) for j in range(3) if i != j)
            if not off:
                return "diag(" + ", ".join(f"{d:g}" for d in diag) + ")"
        return html.escape(json.dumps(v))
    return html.escape(str(v))


def _nested(v: Any) -> bool:
    """A dict of per-case dicts (e.g. ``compensation``: method -> case -> metrics)."""
    return isinstance(v, dict) and bool(v) and all(
        isinstance(x, dict) and any(isinstance(y, dict) for y in x.values())
        for x in v.values())


def _metrics_table(metrics: dict[str, Any]) -> str:
    cases = {k: v for k, v in metrics.items()
             if isinstance(v, dict) and k != "not_measured" and not _nested(v)}
    scalars = {k: v for k, v in metrics.items() if not isinstance(v, dict | list)}
    parts = []
    if cases:
        keys: list[str] = []
        for v in cases.values():
            keys += [k for k, x in v.items() if not isinstance(x, dict) and k not in keys]
        head = "".join(f"<th>{html.escape(c)}</th>" for c in cases)
        rows = "".join(
            f"<tr><td><code>{html.escape(k)}</code></td>"
            + "".join(f"<td>{_fmt(cases[c].get(k))}</td>" for c in cases) + "</tr>"
            for k in keys)
        parts.append(f"<table><tr><th>metric</th>{head}</tr>{rows}</table>")
    if scalars:
        rows = "".join(f"<tr><td><code>{html.escape(k)}</code></td><td>{_fmt(v)}</td></tr>"
                       for k, v in scalars.items())
        parts.append(f"<table>{rows}</table>")
    for k, v in metrics.items():
        if _nested(v):
            parts.append(f"<h3>{html.escape(k)}</h3>" + _metrics_table(v))
        if isinstance(v, list) and v and isinstance(v[0], dict):
            cols = list(v[0])
            head = "".join(f"<th>{html.escape(c)}</th>" for c in cols)
            rows = "".join("<tr>" + "".join(f"<td>{_fmt(r.get(c))}</td>" for c in cols)
                           + "</tr>" for r in v)
            parts.append(f"<h3>{html.escape(k)}</h3><table><tr>{head}</tr>{rows}</table>")
    return "\n".join(parts)


def _comparison(comparison: dict[str, list[dict[str, Any]]]) -> str:
    """The ideal-versus-realistic table of ``aphi reproduce``."""
    if not comparison:
        return ""
    extra: list[str] = []
    for rs in comparison.values():
        for r in rs:
            extra += [k for k in r if k not in ("case", "metric", "ideal", "realistic")
                      and k not in extra]
    rows = "".join(
        f"<tr><td>{html.escape(name)}</td><td>{html.escape(r['case'])}</td>"
        f"<td>{html.escape(r['metric'])}</td><td>{_fmt(r['ideal'])}</td>"
        f"<td>{_fmt(r['realistic'])}</td>"
        + "".join(f"<td>{_fmt(r.get(k, 'n/a'))}</td>" for k in extra) + "</tr>"
        for name, rs in comparison.items() for r in rs)
    return ('<h2 id="stacks">Ideal versus realistic flight stack</h2>'
            "<p>ideal: the plant receives the controller's thrust and torque exactly and the "
            "controller sees the true state (plus the configured noise (34)); realistic: rotor "
            "allocation with speed limits and first-order motors, and the state from the UKF "
            "fusing the 1 kHz IMU with 120 Hz motion capture (latency, noise). Folders "
            "<code>NAME-realistic/</code>; the last columns are the realistic stack with each "
            "actuator compensation.</p><table><tr><th>experiment</th><th>case</th>"
            "<th>metric</th><th>ideal</th><th>realistic</th>"
            + "".join(f"<th>{html.escape(k)}</th>" for k in extra)
            + f"</tr>{rows}</table>")


def write_index(out_dir: Path, experiment_dirs: dict[str, Path],
                comparison: dict[str, list[dict[str, Any]]] | None = None) -> Path:
    """Write ``out_dir/index.html`` from each experiment folder's ``metrics.json`` (and the
    ideal-versus-realistic ``comparison`` rows, when given)."""
    sections = []
    toc = []
    for name, d in experiment_dirs.items():
        data = json.loads((d / "metrics.json").read_text())
        rel = d.relative_to(out_dir)
        stack = data["run"].get("stack", "ideal")
        title = data["title"] + ("" if stack == "ideal" else f" [{stack} stack]")
        data["title"] = title
        toc.append(f'<li><a href="#{name}">{html.escape(title)}</a> '
                   f'({html.escape(data["paper_section"])})</li>')
        claims = "".join(
            f"<tr><td>{html.escape(c['statement'])}</td><td>{html.escape(c['paper'])}</td>"
            f"<td>{html.escape(c['measured'])}</td>"
            f"<td class={_CLASS[_status(c)]}>{_status(c)}</td></tr>" for c in data["claims"])
        figs = "".join(f'<img src="{rel}/{html.escape(f)}" alt="{html.escape(f)}">'
                       for f in data["figures"])
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in data.get("notes", []))
        sections.append(
            f'<h2 id="{name}">{html.escape(data["title"])} '
            f'<small>({html.escape(data["paper_section"])})</small></h2>'
            f"<p><code>aphi run {data['experiment']} --out DIR"
            f"{'' if stack == 'ideal' else ' --stack realistic'}</code> — folder "
            f"<code>{rel}/</code>, "
            f"run in {data['run']['wall_time_s']:.1f} s. {html.escape(data['summary'])}</p>"
            "<table><tr><th>claim</th><th>paper</th><th>measured</th><th></th></tr>"
            f"{claims}</table>{figs}"
            + (f"<ul>{notes}</ul>" if notes else "")
            + _metrics_table(data["metrics"]) + _not_measured(data["metrics"]))
    stacks_link = ("<li><a href=#stacks>Ideal versus realistic flight stack</a></li>"
                   if comparison else "")
    page = (
        "<!doctype html><html><head><meta charset='utf-8'><title>aphi reproduce</title>"
        f"<style>{_STYLE}</style></head><body>"
        "<h1>aphi: Aerial physical interaction via IDA-PBC — reproduction report</h1>"
        "<p>Simulation of Yüksel, Secchi, Bülthoff and Franchi (IJRR 2019) with the "
        "corrections of the derivation notes. Each claim of the paper is shown beside what "
        f"this run measured.</p><ul>{''.join(toc)}{stacks_link}</ul>{''.join(sections)}"
        f"{_comparison(comparison or {})}</body></html>")
    path = out_dir / "index.html"
    atomic_write_text(path, page)
    return path
