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
    " gifs=" + imgs.filter(i => i.src.endsWith(".gif") && i.naturalWidth > 0).length;
  document.body.appendChild(out);
});
</script>
"""


@pytest.mark.skipif(CHROMIUM is None, reason="Debian's chromium is not installed")
def test_report_images_and_animation_load_in_chromium(tmp_path: Path):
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
    m = re.search(r"images=(\d+) broken=(\[.*?\]) gifs=(\d+)", out.stdout)
    assert m, out.stdout[-2000:] + out.stderr[-2000:]
    assert int(m.group(1)) >= 3
    assert m.group(2) == "[]"
    assert int(m.group(3)) == 1                    # the animated side view
