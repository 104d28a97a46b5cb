"""Every example in examples/ runs, at short durations, and shows what it says it shows."""

from __future__ import annotations

import itertools
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def _run(name: str, *args: str) -> str:
    res = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert res.returncode == 0, res.stderr[-3000:]
    return res.stdout


def _numbers(text: str) -> list[float]:
    return [float(x) for x in re.findall(r"-?\d+\.\d+", text)]


def test_controller_in_your_own_loop():
    """The push is felt (pitch) and the tracker brings the vehicle back to its set point."""
    out = _run("controller_in_your_loop.py", "--seconds", "4")
    peak, err = _numbers(out)[:2]
    assert peak > 0.05
    assert err < 0.05


def test_wrench_at_a_body_point():
    out = _run("wrench_at_body_point.py", "--seconds", "2")
    lines = out.strip().splitlines()
    assert len(lines) == 2
    for line in lines:
        assert 0.01 < _numbers(line)[1] < 0.5              # the yaw response to the push


def test_ceiling_from_a_table():
    out = _run("ceiling_from_table.py")
    assert "slide completed: True" in out


@pytest.mark.slow
def test_sweep_on_a_local_dask_cluster(tmp_path):
    out = _run("sweep_local_dask.py", "--out", str(tmp_path / "sweep"), "--workers", "2")
    # run twice: the second run finds every chunk done and prints the same rows
    assert _run("sweep_local_dask.py", "--out", str(tmp_path / "sweep"), "--workers",
                "0") == out
    rows = [_numbers(line) for line in out.strip().splitlines()]
    assert len(rows) == 8
    force = {}
    for k, f in ((r[0], r[-1]) for r in rows):
        force.setdefault(k, []).append(f)
    assert max(force[0.0]) == 0.0                      # no damping injection, no force
    means = [sum(force[k]) / 2 for k in sorted(force)]
    assert all(a < b for a, b in itertools.pairwise(means))


@pytest.mark.parametrize("name,args,words", [
    ("controller_in_your_loop.py", ["--seconds", "0"], "--seconds must be in [2, 600]"),
    ("controller_in_your_loop.py", ["--seconds", "-3"], "--seconds must be in"),
    ("controller_in_your_loop.py", ["--seconds", "nan"], "--seconds must be in"),
    ("controller_in_your_loop.py", ["--seconds", "1"], "--seconds must be in"),
    ("wrench_at_body_point.py", ["--seconds", "inf"], "--seconds must be in"),
    ("wrench_at_body_point.py", ["--seconds", "fast"], "--seconds must be a number"),
    ("ceiling_from_table.py", ["--speed", "0"], "--speed (m/s) must be in"),
    ("ceiling_from_table.py", ["--speed", "-0.1"], "--speed (m/s) must be in"),
    ("sweep_local_dask.py", ["--workers", "-1"], "--workers"),
])
def test_examples_refuse_bad_arguments(tmp_path, name, args, words):
    res = subprocess.run([sys.executable, str(ROOT / "examples" / name), *args],
                         capture_output=True, text=True, timeout=120, cwd=tmp_path)
    assert res.returncode == 2, res.stdout + res.stderr
    assert words in res.stderr and "Traceback" not in res.stderr
    assert list(tmp_path.iterdir()) == []
