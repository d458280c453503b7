"""Output and signal faults: full and read-only disks, SIGTERM and SIGINT, study identity,
terrain-file trial ids, no empty --out on a failed start, and `view` checking its input.

Full and read-only disks are small tmpfs mounts (skipped where mounting is refused); signals
go to real `fourcnet` subprocesses, each with a timeout so a hang fails the test.
"""

from __future__ import annotations

import fcntl
import json
import os
import signal
import subprocess
import sys
import time
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from testbed.app import viewer
from testbed.app.cli import main
from testbed.app.study import read_summary
from testbed.app.worlds import trial_config

ROOT = Path(__file__).resolve().parents[1]
FOURCNET = [sys.executable, "-m", "testbed.app.cli"]
TINY_RUN = ["--terrain.size", "6", "6", "--robots", "1", "--max-time", "3", "--no-progress"]
# A default-size trial (tens of seconds): long enough to be caught while it runs.
LONG_RUN = ["--predictor", "npe", "--record", "false", "--no-progress", "--max-time", "600"]


def _study(tmp_path: Path, name: str = "tiny", grid: str = "seed = [0, 1]", *,
           record: bool = False, file: str | None = None, max_time: str = "max_time = 3.0",
           size: float = 6.0, budget: str = "low") -> Path:
    path = tmp_path / (file or f"{name}.toml")
    path.write_text(
        f'[study]\nname = "{name}"\n\n[base]\nrecord = {str(record).lower()}\n{max_time}\n'
        f'log_period = 0.2\nbudget = "{budget}"\nrobots = 2\npredictor = "npe"\n'
        f"terrain.size = [{size}, {size}]\nterrain.obstacles.fraction = 0.05\n\n[grid]\n{grid}\n"
    )
    return path


def _fourcnet(*args: str, timeout: float = 120,
              full: Path | None = None) -> tuple[int, str, float]:
    """Return (exit code, stderr, wall seconds) of a `fourcnet` subprocess; with ``full``, the
    seconds are those from when the file system of ``full`` first had no free block."""
    t0 = time.monotonic()
    env = {**os.environ, "PYTHONFAULTHANDLER": "1"}  # a hang dumps every thread's stack
    proc = subprocess.Popen([*FOURCNET, *args], cwd=ROOT, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True, env=env)
    try:
        if full is not None:
            while proc.poll() is None and os.statvfs(full).f_bavail > 0:
                if time.monotonic() - t0 > timeout:
                    raise subprocess.TimeoutExpired(proc.args, timeout)
                time.sleep(0.05)
            t0 = time.monotonic()
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.send_signal(signal.SIGABRT)
        _, err = proc.communicate(timeout=30)
        pytest.fail(f"hung for {timeout} s; its threads:\n{err[-6000:]}")
    return proc.returncode, err, time.monotonic() - t0


def _one_line(err: str) -> str:
    """Return stderr's only line, checking there is exactly one and no traceback."""
    line = _last_line(err)
    assert len([ln for ln in err.splitlines() if ln.strip()]) == 1, err
    return line


def _last_line(err: str) -> str:
    """Return the last line of stderr after checking there is no traceback."""
    assert "Traceback" not in err, err
    lines = [ln for ln in err.strip().splitlines() if ln.strip()]
    assert lines, "nothing on stderr"
    return lines[-1]


@contextmanager
def _tmpfs(where: Path, size: str = "200k", read_only: bool = False):
    """Mount a tmpfs of ``size`` at ``where`` (remounted read-only if asked); skip if refused."""
    where.mkdir(parents=True, exist_ok=True)
    mount = subprocess.run(["mount", "-t", "tmpfs", "-o", f"size={size}", "tmpfs", str(where)],
                           capture_output=True, text=True)
    if mount.returncode != 0:
        pytest.skip(f"mount refused: {mount.stderr.strip() or mount.returncode}")
    try:
        if read_only:
            yield lambda: _remount_ro(where)
        else:
            yield None
    finally:
        subprocess.run(["umount", "-l", str(where)], capture_output=True)


def _remount_ro(where: Path) -> None:
    ro = subprocess.run(["mount", "-o", "remount,ro", str(where)], capture_output=True, text=True)
    if ro.returncode != 0:
        pytest.skip(f"remount read-only refused: {ro.stderr.strip()}")


def _half_written(study: Path) -> list[str]:
    """Return what a failed writer left under a final name or in staging: trial folders
    without a summary, staging/running folders and temporary files."""
    bad = []
    for p in study.rglob("*"):
        name = p.name
        if name.startswith((".tmp-", ".running")) or name.endswith(".tmp"):
            bad.append(str(p.relative_to(study)))
        elif p.is_dir() and p.parent == study and read_summary(p) is None:
            if not (p / "error.txt").is_file():
                bad.append(str(p.relative_to(study)))
    return bad


# -- 1. full disk ----------------------------------------------------------------------------


@pytest.mark.parametrize("workers", [1, 2])
def test_a_study_on_a_full_disk_ends_with_one_line_and_leaves_nothing_half_written(
    tmp_path, workers
):
    path = _study(tmp_path, grid="seed = [0, 1, 2]", record=True)
    mnt = tmp_path / "full"
    with _tmpfs(mnt):
        code, err, wall = _fourcnet("study", str(path), "--out", str(mnt),
                                    "--workers", str(workers), "--no-progress", timeout=90,
                                    full=mnt)
        line = _one_line(err)
        assert code == 1, err
        assert line.startswith("fourcnet: run failed:") and "no space left" in line, line
        assert str(mnt) in line
        assert wall < 10, f"ended {wall:.1f} s after the disk filled"
        assert _half_written(mnt / "tiny") == []


def test_run_on_a_full_disk_exits_1_with_one_line_and_no_truncated_run_folder(tmp_path):
    mnt = tmp_path / "full"
    with _tmpfs(mnt):
        code, err, wall = _fourcnet("run", *TINY_RUN, "--record", "true", "--out", str(mnt),
                                    full=mnt)
        line = _one_line(err)
        assert wall < 10, f"ended {wall:.1f} s after the disk filled"
        assert code == 1, err
        assert line.startswith("fourcnet: run failed:") and "no space left" in line, line
        study = mnt / "default"
        assert [p.name for p in study.iterdir()] == []  # no run folder, staging or lock


def test_write_errors_become_one_line_errors():
    import errno

    from testbed.core.config import RunFailed, UserError
    from testbed.core.runio import OutputError, OutputFull, write_error

    full = write_error(OSError(errno.ENOSPC, "No space left on device", "/x/summary.json"))
    assert isinstance(full, OutputFull) and isinstance(full, RunFailed)
    assert "/x/summary.json" in str(full) and "no space left" in str(full)
    quota = write_error(OSError(errno.EDQUOT, "Disk quota exceeded"), "/x")
    assert isinstance(quota, OutputFull) and "quota" in str(quota)
    for code in (errno.EROFS, errno.EACCES):
        err = write_error(OSError(code, os.strerror(code)), "/ro/out")
        assert isinstance(err, OutputError) and isinstance(err, UserError) and "/ro/out" in str(err)
    assert write_error(OSError(errno.ENOENT, "gone")) is None
    assert write_error(ValueError("x")) is None


def test_weights_and_datasets_on_a_full_disk_raise_output_full(tmp_path):
    from testbed.core.runio import OutputFull, write_json_atomic

    mnt = tmp_path / "full"
    with _tmpfs(mnt, size="64k"):
        with pytest.raises(OutputFull, match="no space left"):
            write_json_atomic(mnt / "big.json", {"x": "y" * 200_000})
        assert [p.name for p in mnt.iterdir()] == []  # the temporary file is gone
        import torch

        from predictor.weights import save_weights

        with pytest.raises(OutputFull, match="no space left"):
            save_weights(torch.nn.Linear(300, 300), mnt / "net.safetensors", {}, {"name": "t"})
        assert not (mnt / "net.safetensors").exists()


# -- 2. read-only output ---------------------------------------------------------------------


@pytest.mark.parametrize("existing", [False, True])
def test_a_study_into_a_read_only_out_exits_2_with_one_line(tmp_path, existing):
    path = _study(tmp_path)
    mnt = tmp_path / "ro"
    with _tmpfs(mnt, read_only=True) as make_ro:
        if existing:
            (mnt / "tiny").mkdir()
        make_ro()
        code, err, _ = _fourcnet("study", str(path), "--out", str(mnt), "--workers", "1",
                                 "--no-progress")
        line = _last_line(err)
        assert code == 2, err
        assert line.startswith("fourcnet: ") and str(mnt) in line, line
        assert "read-only" in line.lower() or "not writable" in line, line


# -- 3. signals ------------------------------------------------------------------------------


def _wait_for(pred, timeout: float, proc: subprocess.Popen) -> None:
    t0 = time.monotonic()
    while not pred():
        if proc.poll() is not None:
            raise AssertionError(f"exited early ({proc.returncode}): {proc.stderr.read()}")
        if time.monotonic() - t0 > timeout:
            raise AssertionError("timed out waiting")
        time.sleep(0.1)


@pytest.mark.parametrize(("sig", "code"), [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_a_signal_to_run_removes_staging_and_the_lock_and_exits_128_plus_it(tmp_path, sig, code):
    out = tmp_path / "out"
    proc = subprocess.Popen([*FOURCNET, "run", *LONG_RUN, "--out", str(out)], cwd=ROOT,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        study = out / "default"
        _wait_for(lambda: study.is_dir() and any(study.glob(".tmp-*")), 120, proc)
        time.sleep(1.0)
        t0 = time.monotonic()
        proc.send_signal(sig)
        proc.wait(timeout=10)
        assert time.monotonic() - t0 < 10
        err = proc.stderr.read()
    finally:
        proc.kill()
    assert proc.returncode == code, err
    assert _last_line(err).startswith("fourcnet: interrupted:")
    assert list(study.iterdir()) == []  # no staging folder, no lock, no run folder


def _lock_free(path: Path) -> bool:
    with open(path) as f:
        try:
            fcntl.flock(f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            return False
    return True


@pytest.mark.parametrize("workers", [1, 2])
def test_sigterm_ends_a_study_within_10_s_keeping_finished_trials(tmp_path, workers):
    # One short trial that finishes, then long ones that are running when SIGTERM comes.
    path = _study(tmp_path, grid="max_time = [2.0, 600.0, 601.0]", max_time="", size=15.0,
                  budget="high")
    out = tmp_path / "out"
    proc = subprocess.Popen(
        [*FOURCNET, "study", str(path), "--out", str(out), "--workers", str(workers),
         "--no-progress"], cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
    )
    folder = out / "tiny"
    try:
        _wait_for(lambda: any(read_summary(p) for p in folder.glob("*__max_time-2")), 120, proc)
        _wait_for(lambda: any((folder / ".running").glob("*")), 60, proc)
        time.sleep(1.0)
        t0 = time.monotonic()
        proc.send_signal(signal.SIGTERM)
        proc.wait(timeout=10)
        assert time.monotonic() - t0 < 10
        err = proc.stderr.read()
    finally:
        proc.kill()
    assert proc.returncode == 143, err
    assert "interrupted by SIGTERM" in _last_line(err)
    done = [p.name for p in folder.iterdir() if read_summary(p) is not None]
    assert len(done) == 1 and done[0].endswith("__max_time-2")
    assert _half_written(folder) == []
    assert _lock_free(folder / ".lock")
    assert (folder / "results.csv").is_file()  # the report of the finished trial


def test_terminated_is_a_keyboard_interrupt_with_exit_143():
    from testbed.core.signals import Terminated, exit_code

    assert isinstance(Terminated(), KeyboardInterrupt)
    assert exit_code(Terminated()) == 143 and exit_code(KeyboardInterrupt()) == 130


# -- 4. study identity -----------------------------------------------------------------------


def test_another_study_file_of_the_same_name_is_refused_unless_overwrite(tmp_path, capsys):
    out = tmp_path / "out"
    first = _study(tmp_path, grid="seed = [0, 1]", file="first.toml")
    assert main(["study", str(first), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    rows = (out / "tiny" / "results.csv").read_text()
    record = json.loads((out / "tiny" / "study.json").read_text())
    assert record["file"] == str(first.resolve()) and len(record["sha256"]) == 64
    capsys.readouterr()
    (tmp_path / "b").mkdir()
    second = _study(tmp_path / "b", grid="seed = [5]", file="second.toml")
    assert main(["study", str(second), "--out", str(out), "--workers", "1", "--no-progress"]) == 2
    err = _last_line(capsys.readouterr().err)
    assert str(first.resolve()) in err and str(second) in err and "--overwrite" in err
    assert (out / "tiny" / "results.csv").read_text() == rows  # nothing replaced
    # The same file resumes; a copy of it elsewhere is the same study.
    assert main(["study", str(first), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    assert "skipped 2 finished" in capsys.readouterr().out
    (tmp_path / "c").mkdir()
    copy = tmp_path / "c" / "first.toml"
    copy.write_text(first.read_text() + "# a comment\n")
    assert main(["study", str(copy), "--out", str(out), "--workers", "1", "--no-progress"]) == 0
    capsys.readouterr()
    assert main(["study", str(second), "--out", str(out), "--workers", "1", "--no-progress",
                 "--overwrite"]) == 0
    assert json.loads((out / "tiny" / "study.json").read_text())["file"] == str(second.resolve())


# -- 5. terrain-file trial ids ---------------------------------------------------------------


def _npz(path: Path, seed: int) -> Path:
    rng = np.random.default_rng(seed)
    h = (0.02 * rng.random((48, 64))).astype(np.float32)
    m = np.zeros((48, 64), bool)
    m[10:14, 8 + seed:40] = True
    np.savez(path, heights=h, obstacles=m, resolution=np.float64(0.1))
    return path


def test_trial_ids_of_terrain_files_name_the_file_and_its_hash(tmp_path):
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    a = _npz(tmp_path / "a" / "yard.npz", 0)
    b = _npz(tmp_path / "b" / "yard.npz", 1)
    ida = trial_config({"terrain": {"file": str(a)}, "predictor": "npe"}).trial_id
    idb = trial_config({"terrain": {"file": str(b)}, "predictor": "npe"}).trial_id
    assert ida != idb and "__f-yard-" in ida and "__f-yard-" in idb
    plain = trial_config({"predictor": "npe"}).trial_id
    assert plain == "npe__sparse-15x15__r3__opposite__medium__s0"  # other ids are unchanged


# -- 6. a failed start leaves no --out -------------------------------------------------------


def test_a_config_error_leaves_no_empty_out_folder(tmp_path, capsys):
    out = tmp_path / "new" / "out"
    assert main(["run", "--terrain.size", "2", "2", "--out", str(out), "--no-progress"]) == 2
    assert "robots" in _last_line(capsys.readouterr().err)
    assert not (tmp_path / "new").exists()


# -- 7. view checks its input ----------------------------------------------------------------


def test_view_reports_empty_and_truncated_recordings_and_labels_partial_runs(
    tmp_path, capsys, monkeypatch
):
    out = tmp_path / "out"
    assert main(["run", *TINY_RUN, "--record", "true", "--out", str(out)]) == 0
    run = next((out / "default").iterdir())
    rrd = run / "recording.rrd"
    viewer.check_recording(rrd)  # a whole recording passes
    data = rrd.read_bytes()
    capsys.readouterr()
    for var in viewer.DISPLAY_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    bad = tmp_path / "bad"
    bad.mkdir()
    for name, content, needle in (
        ("empty.rrd", b"", "empty"),
        ("half.rrd", data[: len(data) // 2], "truncated"),
        ("tail.rrd", data[:-20], "truncated"),
        ("text.rrd", b"hello world, not rerun", "not a rerun recording"),
    ):
        (bad / name).write_bytes(content)
        assert main(["view", str(bad / name)]) == 2
        line = _last_line(capsys.readouterr().err)
        assert str(bad / name) in line and needle in line, line
    # A partial run (no summary.json) is labelled and still opened (here: no display, exit 2).
    (run / "summary.json").unlink()
    assert main(["view", str(run)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = err.strip().splitlines()
    assert "partial run" in lines[0] and str(run) in lines[0]
    assert "--web" in lines[-1]
