"""Outputs are complete or absent: a run replaces an earlier one only when it is complete,
an interrupted or killed run leaves the folder as it was, folders of other runs and foreign
files are refused before any work, and the manifest proves what a folder holds."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from aphi import load_config
from aphi.experiments.registry import prepare_experiment, run_experiment
from aphi.report.outputs import MANIFEST, OutputError, OutputFolder, verify_manifest
from conftest import immutable_folder

SHORT = ["experiments.hover_push.duration_s=2.0", "experiments.hover_push.damping_scan=[1.0]"]


def _snapshot(folder):
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in folder.rglob("*")
            if p.is_file()}


def _cfg(*extra):
    return load_config("paper", [*SHORT, *extra])


def test_a_run_writes_a_manifest_that_proves_its_files(tmp_path):
    out = tmp_path / "hp"
    run_experiment("hover-push", _cfg(), out)
    man = json.loads((out / MANIFEST).read_text())
    assert man["status"] == "complete" and man["name"] == "hover-push"
    assert {"metrics.json", "config.json", "log_small.parquet", "log_big.parquet",
            "pitch_response.png"} <= set(man["files"])
    assert verify_manifest(out) == []
    (out / "log_big.parquet").write_bytes(b"")                # a damaged file is detected
    (out / "stray.txt").write_text("x")
    problems = verify_manifest(out)
    assert any("log_big.parquet: changed" in p for p in problems)
    assert any("stray.txt: not part of the run" in p for p in problems)
    assert not list(tmp_path.glob(".hp.*"))                    # no temporary folder left


def test_an_interrupted_rerun_leaves_the_earlier_run_as_it_was(tmp_path):
    out = tmp_path / "hp"
    run_experiment("hover-push", _cfg(), out)
    before = _snapshot(out)

    def interrupt(stage, fraction):
        if stage == "big":                    # the small case's log is already written
            raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):
        run_experiment("hover-push", _cfg("seed=3"), out, interrupt)
    assert _snapshot(out) == before
    assert not list(tmp_path.glob(".hp.*"))
    # a completed rerun replaces it as a whole
    run_experiment("hover-push", _cfg("seed=3"), out)
    assert _snapshot(out) != before and verify_manifest(out) == []
    assert json.loads((out / "config.json").read_text())["seed"] == 3


def test_other_runs_and_foreign_folders_are_refused_before_any_work(tmp_path):
    out = tmp_path / "hp"
    run_experiment("hover-push", _cfg(), out)
    with pytest.raises(OutputError, match="hover-push"):
        prepare_experiment("ceiling", load_config("paper"), out)
    mine = tmp_path / "my-notes"
    mine.mkdir()
    (mine / "thesis.tex").write_text("precious")
    with pytest.raises(OutputError, match="not empty"):
        prepare_experiment("hover-push", _cfg(), mine)
    assert (mine / "thesis.tex").read_text() == "precious"
    f = tmp_path / "a-file"
    f.write_text("")
    with pytest.raises(OutputError, match="is a file"):
        prepare_experiment("hover-push", _cfg(), f)
    empty = tmp_path / "empty"
    empty.mkdir()
    prepare_experiment("hover-push", _cfg(), empty).discard()
    assert list(tmp_path.glob(".empty.*")) == []


def test_an_immutable_folder_is_refused_before_any_work(tmp_path):
    with immutable_folder(tmp_path / "locked") as locked:
        with pytest.raises(OutputError, match="cannot"):
            prepare_experiment("hover-push", _cfg(), locked / "run")
        with pytest.raises(OutputError, match="cannot be replaced"):
            OutputFolder(locked, "run", "hover-push").check()


@pytest.mark.slow
def test_a_killed_run_leaves_the_folder_as_it_was_and_says_incomplete(tmp_path):
    out = tmp_path / "hp"
    run_experiment("hover-push", _cfg(), out)
    before = _snapshot(out)
    cmd = [sys.executable, "-m", "aphi.cli", "run", "hover-push", "--out", str(out),
           "--set", "experiments.hover_push.duration_s=60.0"]
    proc = subprocess.Popen(cmd, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    try:
        deadline = time.time() + 120
        while time.time() < deadline and not list(tmp_path.glob(".hp.incomplete-*")):
            time.sleep(0.2)
        time.sleep(1.0)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
    assert _snapshot(out) == before
    stale = list(tmp_path.glob(".hp.incomplete-*"))
    assert len(stale) == 1 and (stale[0] / "INCOMPLETE").exists()
    assert not (stale[0] / MANIFEST).exists()
    run_experiment("hover-push", _cfg(), out)                  # the next run cleans it up
    assert not list(tmp_path.glob(".hp.incomplete-*"))
