"""The HTML report's structure: the claims first, every metric in a table with rows (none
empty, none left out), figures with captions, wide tables in a scrolling box."""

from __future__ import annotations

import json
from html.parser import HTMLParser
from pathlib import Path

from aphi.report.html import write_index


class _Tables(HTMLParser):
    """Tables (their number of data rows), headings, captions and the page's text."""

    def __init__(self) -> None:
        super().__init__()
        self.tables: list[int] = []
        self.headings: list[str] = []
        self.captions: list[str] = []
        self.text: list[str] = []
        self._stack: list[str] = []
        self._in_row_cells = 0

    def handle_starttag(self, tag, attrs):
        self._stack.append(tag)
        if tag == "table":
            self.tables.append(0)
        if tag == "tr":
            self._in_row_cells = 0
        if tag == "td":
            self._in_row_cells += 1

    def handle_endtag(self, tag):
        if tag == "tr" and self._in_row_cells and self.tables:
            self.tables[-1] += 1
        while self._stack and self._stack.pop() != tag:
            pass

    def handle_data(self, data):
        self.text.append(data)
        if self._stack and self._stack[-1] in ("h2", "h3", "h4", "h5"):
            self.headings.append(data.strip())
        if "figcaption" in self._stack:
            self.captions.append(data.strip())


METRICS = {
    "settle_s": 3.01,
    "cases": {"small": {"peak_rad": 0.11, "lost": 0.0}, "big": {"peak_rad": 0.08}},
    # the shape of the F/T-versus-observer numbers (Fig. 5): source -> axis -> metrics
    "per_source": {"ft_sensor": {"fx": {"rmse_N": 0.123}, "fy": {"rmse_N": 0.234}},
                   "observer": {"fx": {"rmse_N": 0.345}, "fy": {"rmse_N": 0.456}}},
    "deeper": {"a": {"b": {"c": {"d_value": 7.5}}}},
    "rows": [{"case": "one", "x": 1.5}, {"case": "two", "x": 2.5, "y": 9.25}],
    "vector": [1.0, 2.0, 3.0],
    "empty": {},
    "not_measured": {"settle_big": "the run diverged"},
}


def _leaves(v, path=""):
    if isinstance(v, dict):
        for k, x in v.items():
            if k != "not_measured":
                yield from _leaves(x, f"{path}.{k}")
    elif isinstance(v, list) and v and all(isinstance(r, dict) for r in v):
        for r in v:
            yield from _leaves(r, path)
    else:
        yield path, v


def _experiment(tmp: Path, name: str, metrics: dict, claims: list[dict]) -> Path:
    d = tmp / name
    d.mkdir()
    (d / "metrics.json").write_text(json.dumps({
        "experiment": name, "title": f"Title of {name}", "paper_section": "Sec. 4",
        "summary": "a summary", "run": {"wall_time_s": 1.0}, "claims": claims,
        "figures": ["pitch_response.png", "wrench_estimation_white.png", "other_plot.png"],
        "metrics": metrics}))
    return d


CLAIM = {"statement": "s", "paper": "p", "measured": "m"}


def test_every_metric_is_in_a_table_with_rows_and_the_claims_come_first(tmp_path):
    dirs = {"one": _experiment(tmp_path, "one", METRICS, [
        {**CLAIM, "statement": "first", "holds": True},
        {**CLAIM, "statement": "second", "holds": False, "measured": "12.5 vs 3"},
        {**CLAIM, "statement": "third", "holds": None}]),
        "two": _experiment(tmp_path, "two", {"x": 1.0}, [{**CLAIM, "holds": True}])}
    page = write_index(tmp_path, dirs).read_text()
    p = _Tables()
    p.feed(page)
    assert p.tables and all(n > 0 for n in p.tables), p.tables      # no table without rows
    text = " ".join(p.text)
    for path, value in _leaves(METRICS):
        key = path.rsplit(".", 1)[-1]
        assert key in text, path                                   # every metric is named
        if isinstance(value, float):
            assert f"{value:.4g}" in text, path                    # and its value shown
    assert p.headings[0] == "Claims"
    assert "2 holds" in text and "1 does not hold" in text and "1 not tested" in text
    first = page.index("<h2 id=\"claims\">")
    assert page.index("12.5 vs 3", first) < page.index('<h2 id="one">')   # failures first
    assert page.count('<div class="tw">') == page.count("<table>")  # every table scrolls
    assert any("Fig. 7" in c for c in p.captions)
    assert any("Fig. 5" in c and "(white)" in c for c in p.captions)
    assert any("other plot" in c for c in p.captions)
    assert "settle_big" in text and "the run diverged" in text


def test_a_3d_animation_without_an_opengl_backend_is_left_out_with_the_reason(tmp_path,
                                                                               monkeypatch):
    import numpy as np

    from aphi import load_config
    from aphi.report import animation3d
    from aphi.sim import Scenario, simulate

    cfg = load_config("paper")
    log = simulate(cfg, Scenario.hover(cfg, 0.3))
    monkeypatch.setenv("APHI_ANIMATION_3D", "1")
    monkeypatch.setattr(animation3d, "BACKENDS", ("no-such-gl",))
    shown, notes = animation3d.render_or_note({"a": log}, tmp_path / "x.webp", cfg)
    assert shown == [] and len(notes) == 1
    assert "no-such-gl" in notes[0] and "libegl1" in notes[0]
    assert list(tmp_path.iterdir()) == []                      # nothing half written
    assert np.isfinite(log["p"]).all()


def test_a_stopped_vehicle_stays_where_it_stopped_in_the_3d_animation(tmp_path, monkeypatch):
    """A log whose vehicle the simulator stopped (NaN rows after the stop) never costs the run
    its result: the animation holds the last pose, or is left out with the reason."""
    import numpy as np

    from aphi import load_config
    from aphi.report import animation3d
    from aphi.sim import Scenario, simulate
    from aphi.sim.log import _SLICES

    held = animation3d._held(np.array([[np.nan] * 3, [1.0, 2, 3], [np.nan, 0, 0], [4.0, 5, 6]]))
    np.testing.assert_array_equal(held, [[0, 0, 0], [1, 2, 3], [1, 2, 3], [4, 5, 6]])
    monkeypatch.setenv("APHI_ANIMATION_3D", "1")
    cfg = load_config("paper")
    log = simulate(cfg, Scenario.hover(cfg, 0.5))
    for name in ("p", "eta"):
        log.data[len(log) // 2:, _SLICES[name]] = np.nan
    shown, notes = animation3d.render_or_note({"a": log}, tmp_path / "x.webp", cfg,
                                              frame_s=0.05)
    assert shown == ["x.webp"] or (shown == [] and notes[0].startswith("3D animation not"))
    if shown:
        assert (tmp_path / "x.webp").stat().st_size > 0
