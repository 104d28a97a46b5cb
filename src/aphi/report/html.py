"""``index.html`` for ``aphi reproduce``: per experiment, its figures, metrics and the paper's
claims beside what was measured. Plain HTML, no external assets."""

from __future__ import annotations

import html
import json
from pathlib import Path
from typing import Any

from aphi.report.outputs import atomic_write_text

__all__ = ["claim_status", "write_index"]

_STYLE = """
body{font-family:system-ui,sans-serif;max-width:1100px;margin:2em auto;padding:0 1em;color:#222}
h1{font-size:1.6em} h2{border-bottom:1px solid #ccc;padding-bottom:.2em;margin-top:2em}
table{border-collapse:collapse;margin:1em 0;font-size:.9em}
td,th{border:1px solid #ccc;padding:.3em .6em;text-align:left;vertical-align:top}
th{background:#f4f4f4} .ok{color:#1a7f37;font-weight:600} .no{color:#b42318;font-weight:600}
.nt{color:#8a6d00;font-weight:600}
img{max-width:100%;border:1px solid #eee;margin:.5em 0} code{background:#f4f4f4;padding:0 .2em}
.tw{max-width:100%;overflow-x:auto} figure{margin:1em 0} figcaption{font-size:.9em;color:#555}
.counts span{margin-right:1.2em}
"""

CAPTIONS = {
    "pitch_response": "Pitch after the push on the tool tip for the small and the big desired "
                      "inertia N (the paper's Fig. 7).",
    "position_energy": "Position error, and the energy balance of Proposition 2 (stored "
                       "energy against the port's work and the dissipation).",
    "motor_lag_scan": "The commanded inertia's error and the energy residual against the "
                      "motor time constant, per actuator compensation.",
    "hover_push": "Side view of the two flights (vehicle arm, tool and push), animated.",
    "ceiling": "The slide on the uneven ceiling: contact force, tool-tip height, attitude "
               "and position for the small and the big N (the paper's Fig. 8).",
    "ceiling_side_view": "Side view: the tool tip's path against the ceiling's profile.",
    "wrench_estimation": "The external wrench at the CoM: the F/T sensor's stages and the "
                         "observers against the true wrench (the paper's Fig. 5).",
    "faults": "Each F/T fault with the fallback to the wrench observer.",
    "variable_impedance": "N switched on contact, with and without the energy tank.",
    "a_di_force": "(a) The damping injection's force under state noise, against k_bar_T.",
    "a_position_error": "(a) The vertical position error under state noise.",
    "b_co_force": "(b) The wrench feed-through's force under wrench noise, against m_d.",
    "b_position_error": "(b) The position error under wrench noise.",
    "c_es_torque": "(c) The energy-shaping torque under state noise, with the bound of "
                   "Sec. 2.4.",
    "d_torque_noise": "(d) Torque-measurement noise through IDA-PBC and the "
                      "pre-compensation (8).",
}
"""Captions of the experiments' figures, by file stem (a suffix such as ``_mujoco`` or
``_white`` is named after the caption); a figure without one is captioned by its name."""


def _caption(filename: str) -> str:
    stem = Path(filename).stem
    if stem.endswith("_3d"):
        return ("3D animation (MuJoCo's renderer) of the cases side by side, with the force "
                "on the tool tip as an arrow (5 cm per N): " + _caption(stem[:-3]))
    for key in sorted(CAPTIONS, key=len, reverse=True):
        if stem == key or stem.startswith(key + "_"):
            rest = stem[len(key):].strip("_").replace("_", " ")
            return CAPTIONS[key] + (f" ({rest})" if rest else "")
    return stem.replace("_", " ")


def _table(head: str, rows: list[str]) -> str:
    """A table in a box that scrolls sideways when it is wider than the page; nothing for no
    rows (a table with only its header says nothing)."""
    if not rows:
        return ""
    return '<div class="tw"><table>' + head + "".join(rows) + "</table></div>"


_CLASS = {"holds": "ok", "does not hold": "no", "not tested": "nt"}


def claim_status(claim: dict[str, Any]) -> str:
    """``holds`` / ``does not hold`` / ``not tested`` of a claim read from ``metrics.json``."""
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


def _flat(v: Any) -> bool:
    """A dict of values only (no dict inside): one column of a case table."""
    return isinstance(v, dict) and not any(isinstance(x, dict) for x in v.values())


def _records(v: Any) -> bool:
    """A list of dicts: the rows of a table."""
    return isinstance(v, list) and bool(v) and all(isinstance(r, dict) for r in v)


def _metrics_table(metrics: dict[str, Any], depth: int = 3) -> str:
    """Every entry of ``metrics`` in tables: its values in a two-column table, its flat
    dicts as the columns of one case table, its lists of dicts as tables of their own, and
    any deeper dict under a heading of its own, recursively. Nothing is left out, and no
    table is written without rows."""
    metrics = {k: v for k, v in metrics.items() if k != "not_measured"}
    cases = {k: v for k, v in metrics.items() if _flat(v) and v}
    scalars = {k: v for k, v in metrics.items()
               if not isinstance(v, dict) and not _records(v)}
    parts = []
    if cases:
        keys: list[str] = []
        for v in cases.values():
            keys += [k for k in v if k not in keys and k != "not_measured"]
        head = "<tr><th>metric</th>" + "".join(f"<th>{html.escape(c)}</th>"
                                               for c in cases) + "</tr>"
        parts.append(_table(head, [
            f"<tr><td><code>{html.escape(k)}</code></td>"
            + "".join(f"<td>{_fmt(cases[c].get(k))}</td>" for c in cases) + "</tr>"
            for k in keys]))
    if scalars:
        parts.append(_table("", [f"<tr><td><code>{html.escape(k)}</code></td>"
                                 f"<td>{_fmt(v)}</td></tr>" for k, v in scalars.items()]))
    h = f"h{min(depth, 6)}"
    for k, v in metrics.items():
        if isinstance(v, dict) and v and not _flat(v):
            inner = _metrics_table(v, depth + 1)
            if inner:
                parts.append(f"<{h}>{html.escape(k)}</{h}>" + inner)
        elif _records(v):
            cols: list[str] = []
            for r in v:
                cols += [c for c in r if c not in cols]
            head = "<tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in cols) + "</tr>"
            parts.append(f"<{h}>{html.escape(k)}</{h}>" + _table(head, [
                "<tr>" + "".join(f"<td>{_fmt(r.get(c))}</td>" for c in cols) + "</tr>"
                for r in v]))
    return "\n".join(p for p in parts if p)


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
            "actuator compensation.</p><div class='tw'><table><tr><th>experiment</th><th>case</th>"
            "<th>metric</th><th>ideal</th><th>realistic</th>"
            + "".join(f"<th>{html.escape(k)}</th>" for k in extra)
            + f"</tr>{rows}</table></div>")


def _summary(claims: list[tuple[str, str, dict[str, Any]]]) -> str:
    """The claims of every experiment first: the counts, then one row per claim with its
    status, its number and a link to its section."""
    counts = {k: sum(claim_status(c) == k for _, _, c in claims) for k in _CLASS}
    head = ('<h2 id="claims">Claims</h2><p class="counts">'
            + "".join(f'<span class="{_CLASS[k]}">{n} {k}</span>' for k, n in counts.items())
            + "</p>")
    order = {"does not hold": 0, "not tested": 1, "holds": 2}
    rows = [f"<tr><td class={_CLASS[claim_status(c)]}>{claim_status(c)}</td>"
            f'<td><a href="#{html.escape(name)}">{html.escape(title)}</a></td>'
            f"<td>{html.escape(c['statement'])}</td><td>{html.escape(c['measured'])}</td></tr>"
            for name, title, c in sorted(claims, key=lambda x: order[claim_status(x[2])])]
    return head + _table("<tr><th></th><th>experiment</th><th>claim</th><th>measured</th></tr>",
                         rows)


def write_index(out_dir: Path, experiment_dirs: dict[str, Path],
                comparison: dict[str, list[dict[str, Any]]] | None = None) -> Path:
    """Write ``out_dir/index.html`` from each experiment folder's ``metrics.json``.

    Parameters
    ----------
    out_dir : Path
        Where the index goes.
    experiment_dirs : dict of str to Path
        Each experiment's folder by name.
    comparison : dict or None
        The ideal-versus-realistic rows per experiment, when given.
    """
    sections = []
    toc = []
    summary: list[tuple[str, str, dict[str, Any]]] = []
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
            f"<td class={_CLASS[claim_status(c)]}>{claim_status(c)}</td></tr>"
            for c in data["claims"])
        for c in data["claims"]:
            summary.append((name, title, c))
        figs = "".join(f'<figure><img src="{rel}/{html.escape(f)}" alt="{html.escape(f)}">'
                       f"<figcaption>{html.escape(_caption(f))} <code>{html.escape(f)}"
                       "</code></figcaption></figure>" for f in data["figures"])
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in data.get("notes", []))
        sections.append(
            f'<h2 id="{name}">{html.escape(data["title"])} '
            f'<small>({html.escape(data["paper_section"])})</small></h2>'
            f"<p><code>aphi run {data['experiment']} --out DIR"
            f"{'' if stack == 'ideal' else ' --stack realistic'}</code> — folder "
            f"<code>{rel}/</code>, "
            f"run in {data['run']['wall_time_s']:.1f} s. {html.escape(data['summary'])}</p>"
            + _table("<tr><th>claim</th><th>paper</th><th>measured</th><th></th></tr>",
                     [claims] if claims else [])
            + figs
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
        f"this run measured.</p>{_summary(summary)}<h2>Contents</h2>"
        f"<ul>{''.join(toc)}{stacks_link}</ul>{''.join(sections)}"
        f"{_comparison(comparison or {})}</body></html>")
    path = out_dir / "index.html"
    atomic_write_text(path, page)
    return path
