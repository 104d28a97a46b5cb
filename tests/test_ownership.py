"""aphi never touches what it did not write (issue 19): every row runs a command against a
folder prepared the way a user or another process would leave it, and checks the exit code,
the words of the message, and a snapshot of the whole working folder before and after: a
refused command changes nothing, anywhere (hidden files included); a command that succeeds
changes only its own output, which then verifies against its manifest."""

from __future__ import annotations

import errno
import json
import os
import shutil
import socket
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from pathlib import Path

import pytest
from typer.testing import CliRunner

from aphi.cli import app
from aphi.cli import common as cli_module
from aphi.report.outputs import MANIFEST, FolderLock, verify_manifest

runner = CliRunner()
SHORT = ["--set", "experiments.hover_push.duration_s=2", "--set",
         "experiments.hover_push.damping_scan=[1.0]"]
SWEEP = """name = "tiny"
scenario = "hover"
duration_s = 0.2
chunk_size = 1
log_every = 10
metrics = ["rms_position_error_m"]
[[param]]
key = "idapbc.k_bar_T"
values = [0.0, 1.0]
"""


@pytest.fixture(autouse=True)
def wide_console(monkeypatch):
    monkeypatch.setattr(cli_module.console, "width", 400)
    monkeypatch.setattr(cli_module.out_console, "width", 400)


def snapshot(root: Path) -> dict[str, bytes | str]:
    """Every entry under ``root`` (hidden ones included, links as their target)."""
    out: dict[str, bytes | str] = {}
    for dirpath, dirnames, filenames in os.walk(root):
        for name in dirnames + filenames:
            p = Path(dirpath) / name
            rel = p.relative_to(root).as_posix()
            if p.is_symlink():
                out[rel] = f"-> {os.readlink(p)}"
            elif p.is_dir():
                out[rel] = "<dir>"
            else:
                out[rel] = p.read_bytes()
    return out


@pytest.fixture(scope="module")
def earlier_run(tmp_path_factory) -> Path:
    """A complete run of hover-push (copied into each case)."""
    out = tmp_path_factory.mktemp("earlier") / "hp"
    res = runner.invoke(app, ["run", "hover-push", "--out", str(out), *SHORT])
    assert res.exit_code == 0, res.output
    return out


@pytest.fixture(scope="module")
def earlier_sweep(tmp_path_factory) -> Path:
    tmp = tmp_path_factory.mktemp("sweep")
    (tmp / "s.toml").write_text(SWEEP)
    res = runner.invoke(app, ["sweep", str(tmp / "s.toml"), "--out", str(tmp / "sw")])
    assert res.exit_code == 0, res.output
    return tmp / "sw"


def _copy_run(src: Path, dst: Path) -> Path:
    shutil.copytree(src, dst)
    return dst


# --- folder set-ups: each returns the argv (with {tmp}) --------------------------------

def _dotfiles(tmp: Path, run: Path, sweep: Path) -> None:
    (tmp / "proj" / ".git").mkdir(parents=True)
    (tmp / "proj" / ".git" / "HEAD").write_text("ref: refs/heads/main\n")
    (tmp / "proj" / ".env").write_text("SECRET=1\n")


def _dotfiles_in_run(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")
    (tmp / "proj" / ".env").write_text("SECRET=1\n")


def _notes(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")
    (tmp / "proj" / "notes.txt").write_text("my notes\n")


def _analysis(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")
    (tmp / "proj" / "analysis").mkdir()
    (tmp / "proj" / "analysis" / "fit.py").write_text("print(1)\n")


def _edited(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")
    m = tmp / "proj" / "metrics.json"
    m.write_text(m.read_text().replace('"experiment"', '"my_note": 1, "experiment"', 1))


def _legacy(tmp: Path, run: Path, sweep: Path) -> None:
    (tmp / "proj").mkdir()
    (tmp / "proj" / "metrics.json").write_text(json.dumps({"experiment": "hover-push"}))
    (tmp / "proj" / "thesis.tex").write_text("precious\n")


def _link_in_run(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")
    (tmp / "elsewhere.txt").write_text("keep\n")
    os.symlink(tmp / "elsewhere.txt", tmp / "proj" / "data.txt")


def _nested_export(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")
    (tmp / "proj" / "hover-push-rosbag2").mkdir()
    (tmp / "proj" / "hover-push-rosbag2" / "bag.mcap").write_bytes(b"\x89MCAP")


def _other_experiment(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")


def _dangling(tmp: Path, run: Path, sweep: Path) -> None:
    os.symlink(tmp / "nowhere", tmp / "proj")


def _link_to_dir(tmp: Path, run: Path, sweep: Path) -> None:
    (tmp / "real").mkdir()
    os.symlink(tmp / "real", tmp / "proj")


def _inside_output(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")


def _kept(tmp: Path, run: Path, sweep: Path) -> None:
    """A complete result whose final rename failed (it has its manifest), of a process that
    is gone, and a plain stale folder of a process that is gone."""
    _copy_run(run, tmp / ".proj.incomplete-999999999-aaaaaaaa")


def _sweep_dotfile(tmp: Path, run: Path, sweep: Path) -> None:
    shutil.copytree(sweep, tmp / "proj")
    (tmp / "proj" / ".env").write_text("SECRET=1\n")


def _sweep_user_file(tmp: Path, run: Path, sweep: Path) -> None:
    shutil.copytree(sweep, tmp / "proj")
    (tmp / "proj" / "chunks" / "my_chunk.parquet").write_bytes(b"mine")


def _sweep_into_run(tmp: Path, run: Path, sweep: Path) -> None:
    _copy_run(run, tmp / "proj")


def _sweep_edited_table(tmp: Path, run: Path, sweep: Path) -> None:
    shutil.copytree(sweep, tmp / "proj")
    (tmp / "proj" / "samples.parquet").write_bytes(b"edited by hand")


def _sweep_copy(tmp: Path, run: Path, sweep: Path) -> None:
    shutil.copytree(sweep, tmp / "proj")


def _nothing(tmp: Path, run: Path, sweep: Path) -> None:
    return None


RUN = ["run", "hover-push", "--out", "{tmp}/proj", *SHORT]
Setup = Callable[[Path, Path, Path], None]
CASES: list[tuple[str, Setup, list[str], int, list[str]]] = [
    ("run into .git and .env", _dotfiles, RUN, 2, [".env", ".git/", "not an aphi output"]),
    ("reproduce into .git and .env", _dotfiles, ["reproduce", "--out", "{tmp}/proj"], 2,
     [".env", ".git/"]),
    ("export into .git and .env", _dotfiles, ["export", "{run}", "--out", "{tmp}/proj"], 2,
     [".env", ".git/"]),
    ("sweep into .git and .env", _dotfiles, ["sweep", "{spec}", "--out", "{tmp}/proj"], 2,
     [".env", ".git"]),
    ("a dot file in an earlier run", _dotfiles_in_run, RUN, 2,
     ["entries that aphi did not write", ".env"]),
    ("notes in an earlier run", _notes, RUN, 2, ["entries that aphi did not write",
                                                  "notes.txt"]),
    ("a folder of the user's in an earlier run", _analysis, RUN, 2,
     ["analysis/", "analysis/fit.py"]),
    ("a file of the run edited by the user", _edited, RUN, 2,
     ["metrics.json (changed since aphi wrote it)"]),
    ("a folder without a manifest", _legacy, RUN, 2, ["no manifest.json", "thesis.tex"]),
    ("a link in an earlier run", _link_in_run, RUN, 2, ["data.txt (a link)"]),
    ("a nested export in an earlier run", _nested_export, RUN, 2, ["hover-push-rosbag2/"]),
    ("another experiment's run", _other_experiment,
     ["run", "ceiling", "--out", "{tmp}/proj"], 2, ["holds the run output of 'hover-push'"]),
    ("out is the current folder", _nothing, ["run", "hover-push", "--out", "."], 2,
     ["is the current folder or contains it"]),
    ("out contains the current folder", _nothing, ["run", "hover-push", "--out", ".."], 2,
     ["is the current folder or contains it"]),
    ("reproduce into the current folder", _nothing, ["reproduce", "--out", "."], 2,
     ["current folder"]),
    ("out is the root", _nothing, ["run", "hover-push", "--out", "/"], 2,
     ["root of the file system"]),
    ("out is a dangling link", _dangling, RUN, 2, ["symbolic link", "does not exist"]),
    ("out is a link to a folder", _link_to_dir, RUN, 2, ["symbolic link"]),
    ("out inside an earlier run", _inside_output,
     ["run", "hover-push", "--out", "{tmp}/proj/inner"], 2, ["is inside", "the run output"]),
    ("export inside an earlier run", _inside_output,
     ["export", "{run}", "--out", "{tmp}/proj/bags"], 2, ["is inside"]),
    ("sweep inside an earlier run", _inside_output,
     ["sweep", "{spec}", "--out", "{tmp}/proj/sw"], 2, ["is inside"]),
    ("sweep folder with a dot file", _sweep_dotfile,
     ["sweep", "{spec}", "--out", "{tmp}/proj", "--resume"], 2, [".env"]),
    ("sweep folder with a user's file", _sweep_user_file,
     ["sweep", "{spec}", "--out", "{tmp}/proj", "--resume"], 2, ["chunks/my_chunk.parquet"]),
    ("sweep into a run's folder", _sweep_into_run, ["sweep", "{spec}", "--out", "{tmp}/proj"],
     2, ["holds the run output", "not a sweep"]),
    ("sweep table edited by hand", _sweep_edited_table,
     ["sweep", "{spec}", "--out", "{tmp}/proj", "--resume"], 2,
     ["samples.parquet (changed since aphi wrote it)"]),
    ("a sweep folder without --resume", _sweep_copy,
     ["sweep", "{spec}", "--out", "{tmp}/proj"], 2, ["pass --resume"]),
]


@pytest.mark.parametrize("case,setup,args,code,words", CASES, ids=[c[0] for c in CASES])
def test_foreign_entries_refuse_the_folder_and_nothing_changes(
        tmp_path, monkeypatch, earlier_run, earlier_sweep, case, setup, args, code, words):
    work = tmp_path / "work"
    work.mkdir()
    setup(work, earlier_run, earlier_sweep)
    (work / "s.toml").write_text(SWEEP)
    monkeypatch.chdir(work)
    argv = [a.replace("{tmp}", str(work)).replace("{run}", str(earlier_run))
            .replace("{spec}", str(work / "s.toml")) for a in args]
    before, run_before = snapshot(work), snapshot(earlier_run)
    res = runner.invoke(app, argv)
    text = " ".join(res.output.split())
    assert res.exit_code == code, (case, res.output)
    assert "Traceback" not in res.output and (res.exception is None
                                              or isinstance(res.exception, SystemExit))
    for w in words:
        assert w in text, (case, w, res.output)
    assert snapshot(work) == before, case
    assert snapshot(earlier_run) == run_before


def test_a_kept_result_is_never_deleted_and_a_stale_one_is(tmp_path, earlier_run):
    """A complete result that could not be moved into place (manifest, no INCOMPLETE marker)
    is kept by later runs; an incomplete folder of a dead process with aphi's marker is
    removed; one of a live process is left alone."""
    kept = _copy_run(earlier_run, tmp_path / ".proj.incomplete-999999999-aaaaaaaa")
    stale = tmp_path / ".proj.incomplete-999999998-bbbbbbbb"
    stale.mkdir()
    (stale / "INCOMPLETE").write_text("an aphi run ...")
    (stale / "log_small.parquet").write_bytes(b"half")
    alive = tmp_path / f".proj.incomplete-{os.getppid()}-cccccccc"
    alive.mkdir()
    (alive / "INCOMPLETE").write_text("an aphi run ...")
    kept_before = snapshot(kept)
    res = runner.invoke(app, ["run", "hover-push", "--out", str(tmp_path / "proj"), *SHORT])
    assert res.exit_code == 0, res.output
    assert snapshot(kept) == kept_before
    assert not stale.exists() and alive.exists()
    assert verify_manifest(tmp_path / "proj") == []


def test_a_rerun_replaces_only_what_its_manifest_lists(tmp_path, earlier_run):
    """The earlier run is replaced as a whole; after the command the folder verifies."""
    out = _copy_run(earlier_run, tmp_path / "proj")
    (tmp_path / "beside.txt").write_text("mine\n")
    res = runner.invoke(app, ["run", "hover-push", "--out", str(out), *SHORT, "--set",
                              "seed=5"])
    assert res.exit_code == 0, res.output
    assert verify_manifest(out) == []
    assert json.loads((out / "config.json").read_text())["seed"] == 5
    assert (tmp_path / "beside.txt").read_text() == "mine\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["beside.txt", "proj"]


def test_a_file_put_in_the_folder_during_the_run_is_kept(tmp_path, earlier_run, monkeypatch):
    """Something foreign that appears while the run works: the new result is not moved in,
    it is kept beside, and the user's file and the earlier run are untouched."""
    from aphi.experiments import REGISTRY

    out = _copy_run(earlier_run, tmp_path / "proj")
    before = snapshot(out)
    exp = REGISTRY["hover-push"]

    def run_and_meddle(cfg, out_dir, progress):
        res = exp.run(cfg, out_dir, progress)
        (out / "notes.txt").write_text("written while aphi worked\n")
        return res

    monkeypatch.setitem(REGISTRY, "hover-push", exp.__class__(
        exp.name, exp.title, exp.paper_section, run_and_meddle, exp.key_metrics,
        exp.settings, exp.preflight))
    res = runner.invoke(app, ["run", "hover-push", "--out", str(out), *SHORT])
    assert res.exit_code == 1, res.output
    text = " ".join(res.output.split())
    assert "notes.txt" in text and "kept in" in text
    after = snapshot(out)
    assert after.pop("notes.txt") == b"written while aphi worked\n"
    assert after == before
    kept = [p for p in tmp_path.iterdir() if p.name.startswith(".proj.incomplete-")]
    assert len(kept) == 1 and verify_manifest(kept[0]) == []


def _hold_lock(target: Path) -> subprocess.Popen:
    code = ("import sys, time; from pathlib import Path; "
            "from aphi.report.outputs import FolderLock; "
            f"FolderLock(Path({str(target)!r})).acquire(); print('held', flush=True); "
            "time.sleep(120)")
    proc = subprocess.Popen([sys.executable, "-c", code], stdout=subprocess.PIPE, text=True)
    assert proc.stdout is not None and proc.stdout.readline().strip() == "held"
    return proc


@pytest.mark.parametrize("command", ["run", "sweep", "reproduce", "export"])
def test_a_second_process_is_refused_with_the_holders_pid(tmp_path, earlier_run, command):
    (tmp_path / "s.toml").write_text(SWEEP)
    out = tmp_path / "proj"
    argv = {"run": ["run", "hover-push", "--out", str(out), *SHORT],
            "sweep": ["sweep", str(tmp_path / "s.toml"), "--out", str(out)],
            "reproduce": ["reproduce", "--out", str(out)],
            "export": ["export", str(earlier_run), "--out", str(out)]}[command]
    proc = _hold_lock(out)
    try:
        before = snapshot(tmp_path)
        res = runner.invoke(app, argv)
        assert res.exit_code == 2, res.output
        text = " ".join(res.output.split())
        assert f"in use by another aphi process (PID {proc.pid}" in text
        assert snapshot(tmp_path) == before
    finally:
        proc.kill()
        proc.wait(timeout=30)


def test_two_sweeps_into_one_folder_one_is_refused(tmp_path):
    """Started at the same time from two processes: one runs, the other is refused at once
    (the folder ends up holding one spec's samples under that spec's summary)."""
    a, b = tmp_path / "a.toml", tmp_path / "b.toml"
    a.write_text(SWEEP.replace("duration_s = 0.2", "duration_s = 3.0"))
    b.write_text(SWEEP.replace("[0.0, 1.0]", "[5.0, 6.0]"))
    out = tmp_path / "sw"
    cmd = [sys.executable, "-m", "aphi.cli", "sweep"]
    first = subprocess.Popen([*cmd, str(a), "--out", str(out)], stdout=subprocess.PIPE,
                             stderr=subprocess.STDOUT, text=True)
    deadline = time.time() + 120
    while time.time() < deadline and not (tmp_path / ".sw.aphi-lock").exists():
        time.sleep(0.05)
    second = subprocess.run([*cmd, str(b), "--out", str(out)], capture_output=True, text=True,
                            timeout=300)
    first_out, _ = first.communicate(timeout=600)
    assert first.returncode == 0, first_out
    assert second.returncode == 2, second.stdout + second.stderr
    assert "in use by another aphi process" in " ".join((second.stdout + second.stderr).split())
    summary = json.loads((out / "summary.json").read_text())
    import pyarrow.parquet as pq

    rows = pq.read_table(out / "samples.parquet").to_pylist()
    assert summary["samples"] == 2 and {r["idapbc.k_bar_T"] for r in rows} == {0.0, 1.0}
    assert json.loads((out / "spec.json").read_text())["duration_s"] == 3.0


def test_the_lock_is_released_and_its_file_removed(tmp_path):
    lock = FolderLock(tmp_path / "x")
    with lock:
        assert lock.path.exists() and lock.path.read_text().strip() == str(os.getpid())
    assert not lock.path.exists()
    with FolderLock(tmp_path / "x"):       # taken again at once
        pass


def test_export_of_a_run_inside_a_report_goes_beside_the_report(tmp_path, earlier_run):
    """A reproduce folder holds runs; exporting one by default writes beside the report,
    never inside it (it would be a foreign entry the next reproduce refuses)."""
    from aphi.report.outputs import sha256_file

    report = tmp_path / "runs"
    _copy_run(earlier_run, report / "hover-push")
    files = {p.relative_to(report).as_posix(): {"bytes": p.stat().st_size,
                                                "sha256": sha256_file(p)}
             for p in report.rglob("*") if p.is_file()}
    (report / MANIFEST).write_text(json.dumps({"kind": "reproduce", "name": "reproduce",
                                               "status": "complete", "files": files}))
    before = snapshot(report)
    res = runner.invoke(app, ["export", str(report / "hover-push")])
    assert res.exit_code == 0, res.output
    assert snapshot(report) == before
    dest = tmp_path / "runs-hover-push-rosbag2"
    assert dest.is_dir() and verify_manifest(dest) == []


# --- the system's refusals ------------------------------------------------------------

def _tmpfs(path: Path, size: str) -> bool:
    path.mkdir()
    if os.geteuid() != 0 or shutil.which("mount") is None:
        return False
    return subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(path)],
                          capture_output=True).returncode == 0


@pytest.fixture
def small_disk(tmp_path):
    disk = tmp_path / "disk"
    if not _tmpfs(disk, "256k"):
        pytest.skip("cannot mount a small tmpfs here (not root, or no mount)")
    try:
        yield disk
    finally:
        subprocess.run(["umount", str(disk)], check=False)


@pytest.mark.parametrize("command", ["run", "sweep", "export", "rosbag"])
def test_a_full_disk_is_one_line_and_leaves_nothing_half_written(small_disk, earlier_run,
                                                                  tmp_path, command):
    (small_disk / "mine.txt").write_text("keep\n")
    if command == "sweep":         # a sweep writes little: leave it 24 KiB
        (small_disk / "mine.bin").write_bytes(
            b"\0" * (shutil.disk_usage(small_disk).free - 24 * 1024))
    (tmp_path / "s.toml").write_text(SWEEP)
    out = small_disk / "proj"
    argv = {"run": ["run", "hover-push", "--out", str(out), *SHORT],
            "rosbag": ["run", "hover-push", "--out", str(out), *SHORT, "--rosbag"],
            "sweep": ["sweep", str(tmp_path / "s.toml"), "--out", str(out), "--csv"],
            "export": ["export", str(earlier_run), "--out", str(out)]}[command]
    res = runner.invoke(app, argv)
    text = " ".join(res.output.split())
    if command == "sweep" and res.exit_code == 0:
        pytest.fail(f"the sweep fitted in 256 KiB: {res.output}")
    assert res.exit_code == 1, res.output
    assert "No space left on device" in text and "MiB free" in text
    assert "Traceback" not in res.output
    assert (small_disk / "mine.txt").read_text() == "keep\n"
    left = sorted(p.name for p in small_disk.iterdir())
    if command == "sweep":        # a sweep keeps its finished chunks, all listed and intact
        assert left == ["mine.bin", "mine.txt", "proj"]
        man = json.loads((out / MANIFEST).read_text())
        for rel, info in man["files"].items():
            if (out / rel).exists() and info is not None:
                assert (out / rel).stat().st_size == info["bytes"]
        assert not [p for p in out.rglob(".*") if p.is_file()]
    else:
        assert left == ["mine.txt"], left


@pytest.mark.parametrize("command", ["run", "reproduce"])
def test_enospc_from_any_write_is_reported_with_the_path(tmp_path, monkeypatch, command):
    """Without a small disk: the first write of a log raises ENOSPC."""
    import aphi._atomic as atomic

    real = atomic.atomic_write_bytes

    def full(path, data):
        if path.suffix == ".parquet":
            raise OSError(errno.ENOSPC, "No space left on device", str(path))
        return real(path, data)

    monkeypatch.setattr(atomic, "atomic_write_bytes", full)
    argv = (["run", "hover-push", "--out", str(tmp_path / "hp"), *SHORT] if command == "run"
            else ["reproduce", "--jobs", "1", "--out", str(tmp_path / "r"), *SHORT])
    res = runner.invoke(app, argv)                       # --jobs 1: the patch acts in-process
    text = " ".join(res.output.split())
    assert res.exit_code == 1, res.output
    assert "No space left on device" in text and ".parquet" in text and "free" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == []


# --- distributed runs never hang -------------------------------------------------------

def _silent_server() -> tuple[socket.socket, int]:
    """A peer on loopback that accepts connections and never answers."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)
    conns: list[socket.socket] = []

    def serve() -> None:
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            conns.append(c)

    threading.Thread(target=serve, daemon=True).start()
    return srv, srv.getsockname()[1]


def _http_server() -> tuple[socket.socket, int]:
    """A peer on loopback that answers every connection with an HTTP response."""
    srv = socket.socket()
    srv.bind(("127.0.0.1", 0))
    srv.listen(8)

    def serve() -> None:
        while True:
            try:
                c, _ = srv.accept()
            except OSError:
                return
            c.sendall(b"HTTP/1.1 200 OK\r\nContent-Length: 5\r\n\r\nhello" * 4)
            time.sleep(0.2)
            c.close()

    threading.Thread(target=serve, daemon=True).start()
    return srv, srv.getsockname()[1]


@pytest.mark.parametrize("address,words", [
    ("tls://127.0.0.1:8786", ["scheme tls:// is not supported"]),
    ("ucx://127.0.0.1:8786", ["scheme ucx:// is not supported"]),
    ("inproc://127.0.0.1/1", ["scheme inproc:// is not supported"]),
    ("tcp://127.0.0.1", ["has no port"]),
    ("tcp://:8786", ["has no host"]),
    ("tcp://127.0.0.1:0", ["port in 1-65535"]),
    ("tcp://127.0.0.1:99999", ["Port out of range"]),
    ("tcp://127.0.0.1:8786/path", ["exactly tcp://HOST:PORT"]),
    ("127.0.0.1:8786", ["must be an address such as tcp://HOST:8786"]),
])
def test_bad_scheduler_addresses_are_refused_before_the_folder(tmp_path, address, words):
    (tmp_path / "s.toml").write_text(SWEEP)
    res = runner.invoke(app, ["sweep", str(tmp_path / "s.toml"), "--out",
                              str(tmp_path / "sw"), "--scheduler", address])
    text = " ".join(res.output.split())
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in text, (address, res.output)
    assert not (tmp_path / "sw").exists()


def _sweep_process(tmp: Path, address: str, *extra: str, env: dict[str, str] | None = None
                   ) -> tuple[subprocess.CompletedProcess[str], float]:
    """``aphi sweep`` against ``address`` in its own process (a client stuck on a peer must
    not be left in the test process); its wall time."""
    (tmp / "s.toml").write_text(SWEEP)
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "aphi.cli", "sweep", str(tmp / "s.toml"),
                          "--out", str(tmp / "sw"), "--scheduler", address, *extra],
                         capture_output=True, text=True, timeout=120,
                         env={**os.environ, **(env or {})})
    return res, time.monotonic() - t0


@pytest.mark.slow
@pytest.mark.parametrize("peer", ["silent", "http"])
def test_a_peer_that_is_not_a_scheduler_is_an_error_within_the_bound(tmp_path, peer):
    srv, port = (_silent_server if peer == "silent" else _http_server)()
    try:
        res, wall = _sweep_process(tmp_path, f"tcp://127.0.0.1:{port}")
    finally:
        srv.close()
    text = " ".join((res.stdout + res.stderr).split())
    assert res.returncode == 2, text
    assert wall < 60                       # 15 s for the handshake, plus the start-up
    assert "cannot connect to the Dask scheduler" in text
    assert "EiB" not in text and "Traceback" not in text
    assert not list((tmp_path / "sw" / "chunks").glob("*.parquet"))


@pytest.mark.slow
def test_a_scheduler_without_workers_is_reported_within_the_bound(tmp_path):
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    sched = subprocess.Popen([sys.executable, "-m", "distributed.cli.dask_scheduler",
                              "--host", "127.0.0.1", "--port", str(port), "--no-dashboard"],
                             stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.time() + 60
        while time.time() < deadline:
            with socket.socket() as c:
                if c.connect_ex(("127.0.0.1", port)) == 0:
                    break
            time.sleep(0.2)
        res, wall = _sweep_process(tmp_path, f"tcp://127.0.0.1:{port}", "--wait-workers", "2")
    finally:
        sched.terminate()
        sched.wait(timeout=30)
    text = " ".join((res.stdout + res.stderr).split())
    assert res.returncode == 2, text
    assert wall < 60
    assert "has no worker (waited 2 s" in text and "dask worker" in text
    assert not list((tmp_path / "sw" / "chunks").glob("*.parquet"))


# --- configuration lookup ---------------------------------------------------------------

def test_a_preset_name_never_reads_the_current_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "paper").mkdir()
    res = runner.invoke(app, ["config", "show", "paper"])
    assert res.exit_code == 0 and "\nm = 1.49\n" in res.output
    shutil.rmtree(tmp_path / "paper")
    (tmp_path / "paper").write_text('[vehicle]\nm = 9.0\n')
    res = runner.invoke(app, ["config", "show", "paper"])
    assert res.exit_code == 0 and "\nm = 1.49\n" in res.output       # the preset, not the file
    (tmp_path / "mine.toml").write_text('base = "paper"\n')
    res = runner.invoke(app, ["config", "show", "mine.toml"])
    assert res.exit_code == 0 and "\nm = 1.49\n" in res.output       # base = "paper": the preset
    res = runner.invoke(app, ["config", "show", "./paper"])
    assert res.exit_code == 0 and "\nm = 9.0\n" in res.output         # a path: the file
    res = runner.invoke(app, ["config", "show", "papr"])
    assert res.exit_code == 2 and "unknown preset 'papr'" in res.output


def test_distinct_seeds_give_distinct_streams():
    import numpy as np

    from aphi.sensing.noise import seed_streams

    seeds = [0, 1, 2, 2**32, 2**63, 2**64 - 1, *range(3, 2000)]
    states = {tuple(seed_streams(s).tolist()) for s in seeds}
    assert len(states) == len(seeds)
    first = np.stack([seed_streams(s) for s in range(2000)])[:, 0]
    assert len(set(first.tolist())) == 2000              # per stream too, not only per tuple
    with pytest.raises(ValueError, match="seed"):
        seed_streams(2**64)
    with pytest.raises(ValueError, match="seed"):
        seed_streams(-1)


@pytest.mark.parametrize("text,words", [
    ("seed=18446744073709551616", ["seed", "less than or equal to 18446744073709551615"]),
    ("tracker.K_p_pos=" + "[" * 3000 + "]" * 3000, ["nested deeper than 16 levels"]),
    ("experiments.hover_push.damping_scan=[]", ["damping_scan", "at least 1 item"]),
    ("experiments.hover_push.motor_lag_scan_s=[]", ["motor_lag_scan_s", "at least 1 item"]),
    ("experiments.hover_push.tau_mismatch_scan=[]", ["tau_mismatch_scan", "at least 1 item"]),
    ("experiments.ceiling.scan_speed_mps=[]", ["scan_speed_mps", "at least 1 item"]),
    ("experiments.hover_push.inertia_scan=[]", ["inertia_scan", "at least 1 item"]),
    ("experiments.hover_push.authority_rotor_range_radps=[500,100]",
     ["authority_rotor_range_radps", "must be below the maximum"]),
    ("experiments.hover_push.N_tolerance=0", ["N_tolerance", "greater than 0"]),
    ("experiments.hover_push.mismatch_claim_error=1", ["mismatch_claim_error", "less than 1"]),
    ("experiments.hover_push.asymmetric_up_s=0", ["asymmetric_up_s", "greater than 0"]),
    ("sensing.mocap.latency_s=5", ["sensing.mocap.latency_s", "less than or equal to 1"]),
    ("vehicle.rotors.telemetry.delay_s=5", ["telemetry.delay_s", "less than or equal to 1"]),
])
def test_bad_settings_are_refused_before_any_work(tmp_path, text, words):
    before = snapshot(tmp_path)
    res = runner.invoke(app, ["run", "hover-push", "--out", str(tmp_path / "hp"),
                              "--set", text])
    out = " ".join(res.output.split())
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in out, (text, res.output)
    assert snapshot(tmp_path) == before


def test_a_deeply_nested_file_is_refused(tmp_path):
    (tmp_path / "deep.toml").write_text("base = \"paper\"\nx = " + "[" * 3000 + "]" * 3000)
    res = runner.invoke(app, ["config", "show", str(tmp_path / "deep.toml")])
    assert res.exit_code == 2 and "nested deeper" in res.output


# --- faults and claims the run cannot test ------------------------------------------------

@pytest.mark.parametrize("sets,words", [
    (["experiments.faults.hover_fault_start_s=100"], ["hover_fault_start_s = 100",
                                                       "at or after the end of the run"]),
    (["experiments.faults.fault_duration_s=1e-9"], ["shorter than one F/T sample"]),
    (["experiments.faults.wrench_source=observer"], ["F/T sensor does not run"]),
    (["experiments.faults.mocap_dropout_s=1e-4"], ["shorter than one motion-capture period"]),
])
def test_faults_that_cannot_act_are_refused(tmp_path, sets, words):
    argv = ["run", "faults", "--out", str(tmp_path / "f")]
    for s in sets:
        argv += ["--set", s]
    res = runner.invoke(app, argv)
    text = " ".join(res.output.split())
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in text, res.output
    assert not (tmp_path / "f").exists()


@pytest.mark.parametrize("sets,words", [
    (['sensing.ft_faults=[{kind="nan", start_s=1, duration_s=0.5}]'],
     ["sensing.ft_faults", "F/T sensor does not run"]),
    (['sensing.ft_faults=[{kind="nan", start_s=50, duration_s=0.5}]',
      "sensing.wrench_source=ft_sensor"], ["sensing.ft_faults.0.start_s (50 s)"]),
    (['sensing.ft_faults=[{kind="nan", start_s=1, duration_s=1e-9}]',
      "sensing.wrench_source=ft_sensor"], ["sensing.ft_faults.0.duration_s"]),
    (["vehicle.rotors.enabled=true",
      "vehicle.rotors.faults=[{rotor=0, start_s=50, duration_s=1}]"],
     ["vehicle.rotors.faults.0.start_s"]),
    (["sensing.mocap.dropout_windows_s=[[1, 1.5]]"], ["motion capture is used only"]),
])
def test_configured_faults_that_the_run_cannot_apply_are_refused(tmp_path, sets, words):
    argv = ["run", "hover-push", "--out", str(tmp_path / "hp"), *SHORT]
    for s in sets:
        argv += ["--set", s]
    res = runner.invoke(app, argv)
    text = " ".join(res.output.split())
    assert res.exit_code == 2, res.output
    for w in words:
        assert w in text, res.output
    assert not (tmp_path / "hp").exists()


def test_sweep_logging_beyond_the_run_is_refused(tmp_path):
    (tmp_path / "s.toml").write_text(SWEEP.replace("log_every = 10", "log_every = 1000"))
    res = runner.invoke(app, ["sweep", str(tmp_path / "s.toml"), "--out", str(tmp_path / "sw")])
    assert res.exit_code == 2, res.output
    assert "keeps 0 samples" in " ".join(res.output.split())
    assert not list((tmp_path / "sw").glob("chunks/*.parquet"))


def test_a_push_through_the_com_is_not_tested_not_failed(tmp_path):
    res = runner.invoke(app, ["run", "hover-push", "--out", str(tmp_path / "hp"), *SHORT,
                              "--set", "experiments.hover_push.push=[{profile='half_sine', "
                              "start_s=1.0, duration_s=0.3, force_world_N=[0, 0, 3], "
                              "point='com'}]"])
    assert res.exit_code == 0, res.output
    claims = json.loads((tmp_path / "hp" / "metrics.json").read_text())["claims"]
    by = {c["statement"]: c for c in claims}
    settle = by["Bigger desired inertia N settles more slowly after a push"]
    ident = by["IDA-PBC assigns the commanded apparent rotational inertia"]
    for c in (settle, ident):
        assert c["status"] == "not tested" and "excites pitch by at most" in c["measured"]


def test_claim_rules_for_comparisons_that_cannot_show_the_effect():
    from aphi.experiments.ceiling.report import _compensation_claim, _contact_claim

    def case(loss, std=0.1, status="ok"):
        return {"contact_loss_fraction": loss, "n_contact_losses": 0, "normal_force_std_N": std,
                "slide_completed": True, "status": status, "stopped_at_s": 3.0,
                "first_touch_s": 2.5}

    c = _contact_claim("st", "p", case(0.0, 0.2), case(0.0, 0.1), "here")
    assert c.holds is None and "neither case shows" in c.measured
    c = _contact_claim("st", "p", case(0.3, 0.2), case(0.0, 0.1), "here")
    assert c.holds is True
    c = _compensation_claim("m", {"small": case(None, status="diverged"), "big": case(0.0)})
    assert c.holds is None and "small-N case diverged" in c.measured
    c = _compensation_claim("m", {"small": case(0.5), "big": case(None, status="diverged")})
    assert c.holds is None and "big-N case diverged" in c.measured


def test_claim_rules_for_the_press_the_line_and_the_engines():
    from aphi.experiments.ceiling.report import (
        LATERAL_BOUND_M,
        PRESS_DRIFT_BOUND_M,
        _engines_claim,
        _geometry_claim,
    )

    def case(drift, across, loss=0.0, status="ok"):
        return {"press_tip_drift_m": drift, "slide_lateral_excursion_m": across,
                "slide_yaw_max_rad": 0.01, "contact_loss_fraction": loss, "status": status}

    still = case(0.5 * PRESS_DRIFT_BOUND_M, 0.5 * LATERAL_BOUND_M)
    c = _geometry_claim("t", "p", {"builtin": {"small": still, "big": still}})
    assert c.holds is True
    c = _geometry_claim("t", "p", {"builtin": {"small": still, "big": case(
        0.5 * PRESS_DRIFT_BOUND_M, 1.5 * LATERAL_BOUND_M)}})
    assert c.holds is False and "builtin big" in c.measured
    c = _geometry_claim("t", "p", {"builtin": {"small": still,
                                               "big": case(None, None, status="diverged")}})
    assert c.holds is None and "not tested" in c.measured
    c = _engines_claim("t", {"small": case(0, 0, 0.0), "big": case(0, 0, 0.0)},
                       {"small": case(0, 0, 0.2), "big": case(0, 0, 0.0)})
    assert c.holds is False
    c = _engines_claim("t", {"small": case(0, 0, 0.0), "big": case(0, 0, 0.0)},
                       {"small": case(0, 0, None, "diverged"), "big": case(0, 0, 0.0)})
    assert c.holds is None and "diverged" in c.measured


def test_a_press_that_breaks_its_bound_is_not_hidden_by_a_diverged_case():
    from aphi.experiments.ceiling.report import PRESS_DRIFT_BOUND_M, _geometry_claim

    far = {"press_tip_drift_m": 10 * PRESS_DRIFT_BOUND_M, "slide_lateral_excursion_m": 0.0,
           "slide_yaw_max_rad": 0.0, "status": "ok"}
    gone = {"status": "diverged"}
    c = _geometry_claim("t", "p", {"builtin": {"small": far, "big": far},
                                   "mujoco": {"small": gone, "big": far}})
    assert c.holds is False and "mujoco small: not measured" in c.measured
