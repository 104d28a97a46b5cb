"""The HTML report opened in headless Chromium, as a person would: every image and the
animation load (Debian's ``chromium``; skipped where it is not installed)."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aphi.cli import app
from aphi.report.html import write_index

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")

PROBE = """
<script>
window.addEventListener("load", () => {
  const imgs = Array.from(document.images);
  const broken = imgs.filter(i => !(i.complete && i.naturalWidth > 0)).map(i => i.src);
  const out = document.createElement("pre");
  out.id = "probe";
  out.textContent = "images=" + imgs.length + " broken=" + JSON.stringify(broken) +
    " gifs=" + imgs.filter(i => i.src.endsWith(".gif") && i.naturalWidth > 0).length +
    " webps=" + imgs.filter(i => i.src.endsWith(".webp") && i.naturalWidth > 0).length;
  document.body.appendChild(out);
});
</script>
"""


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")
def test_report_images_and_animation_load_in_chromium(tmp_path: Path, monkeypatch):
    monkeypatch.setenv("APHI_ANIMATION_3D", "1")
    runs = tmp_path / "runs"
    res = CliRunner().invoke(app, ["run", "hover-push", "--out", str(runs / "hover-push"),
                                   "--set", "experiments.hover_push.duration_s=2.5"])
    assert res.exit_code == 0, res.output
    index = write_index(runs, {"hover-push": runs / "hover-push"})
    probe = index.with_name("probe.html")
    probe.write_text(index.read_text().replace("</body>", PROBE + "</body>"))
    out = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
         "--allow-file-access-from-files", "--virtual-time-budget=10000", "--dump-dom",
         probe.as_uri()], capture_output=True, text=True, timeout=120)
    m = re.search(r"images=(\d+) broken=(\[.*?\]) gifs=(\d+) webps=(\d+)", out.stdout)
    assert m, out.stdout[-2000:] + out.stderr[-2000:]
    assert int(m.group(1)) >= 3
    assert m.group(2) == "[]"
    assert int(m.group(3)) == 1                    # the animated side view
    meta = __import__("json").loads((runs / "hover-push" / "metrics.json").read_text())
    if "hover_push_3d.webp" not in meta["figures"]:           # no offscreen OpenGL here
        assert any("3D animation not rendered" in n for n in meta["notes"])
        pytest.skip("no offscreen OpenGL backend: " + next(
            n for n in meta["notes"] if "3D animation not rendered" in n))
    assert int(m.group(4)) == 1                    # the 3D animation decodes in the browser
    from PIL import Image, ImageChops

    with Image.open(runs / "hover-push" / "hover_push_3d.webp") as im:
        assert im.n_frames > 10 and im.is_animated
        im.seek(0)
        first = im.convert("RGB")
        im.seek(im.n_frames // 2)
        assert ImageChops.difference(first, im.convert("RGB")).getbbox() is not None  # moves


def _build_docs(site: Path) -> None:
    pytest.importorskip("mkdocs")
    root = Path(__file__).resolve().parents[1]
    res = subprocess.run(["mkdocs", "build", "--strict", "--site-dir", str(site)], cwd=root,
                         capture_output=True, text=True, timeout=300,
                         env={**__import__("os").environ, "NO_MKDOCS_2_WARNING": "1"})
    assert res.returncode == 0, res.stderr[-3000:]


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")
def test_docs_typeset_their_math_offline(tmp_path: Path):
    """The derivations page as a browser shows it: every formula typeset by the KaTeX served
    with the site (no network), none left as an error; the API reference shows no raw Sphinx
    roles and keeps each doctest line."""
    site = tmp_path / "site"
    _build_docs(site)
    out = subprocess.run(
        [str(CHROMIUM), "--headless", "--no-sandbox", "--disable-gpu",
         "--allow-file-access-from-files", "--virtual-time-budget=10000", "--dump-dom",
         (site / "derivations" / "index.html").as_uri()],
        capture_output=True, text=True, timeout=120)
    dom = out.stdout
    formulas = (site / "derivations" / "index.html").read_text().count('class="arithmatex"')
    assert formulas > 50
    assert dom.count('class="katex"') >= formulas        # each formula typeset
    assert "katex-error" not in dom
    api = (site / "api" / "index.html").read_text()
    assert not re.search(r":(func|class|mod|data|meth):`", api)
    assert api.count('<span class="gp">&gt;&gt;&gt; </span>') >= 4
