"""Issue 13 for trials and the viewer: nothing lost, nothing silent, no tracebacks.

Each user mistake exits 2 with one line naming the field or file; a failed run exits 1; a run
folder is written in a staging folder, locked, and never replaces a complete run unless
--overwrite (and then only once the new run is complete). See docs/reliability.md.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from testbed.app import viewer
from testbed.app.cli import main
from testbed.app.trial import Trial
from testbed.core.runio import (
    STAGING_PREFIX,
    OutputError,
    StagedRun,
    default_file_mode,
    is_complete,
)
from testbed.world.physics import (
    ARENA_MB_BASE,
    ARENA_MB_PER_ROBOT,
    PhysicsDivergence,
    World,
    WorldConfig,
)
from testbed.world.starts import start_poses
from testbed.world.terrain import TerrainConfig, generate_terrain

REPO = Path(__file__).resolve().parents[1]
TINY = ["--terrain-size", "8,8", "--robots", "2", "--predictor", "npe", "--no-progress"]
TINY += ["--terrain-obstacles-fraction", "0.04"]  # what fits an 8 x 8 m world
TINY_ID = "npe__sparse-8x8__r2__opposite__medium__s0"
SHORT = ["--max-time", "2"]  # 2 s of sim (0.5 s wall; 5 s took 1.5 s): a complete run suffices
# A default-size trial: long enough (tens of seconds) to be caught while it runs.
LONG = ["--predictor", "npe", "--record", "false", "--no-progress", "--max-time", "600"]
LONG_ID = "npe__sparse-15x15__r3__opposite__medium__s0"


def _err_line(capsys) -> str:
    """Return stderr of the last command after checking it is one line without a traceback."""
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


def _files(folder: Path) -> dict[str, bytes]:
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def _leftovers(study: Path) -> list[str]:
    """Return names in the study folder that are neither run folders nor absent."""
    return sorted(p.name for p in study.iterdir() if p.name.startswith("."))


def _start(args: list[str], out: Path) -> subprocess.Popen:
    cmd = [sys.executable, "-m", "testbed.app.cli", "run", *args, "--out", str(out)]
    return subprocess.Popen(cmd, cwd=REPO, stdout=subprocess.PIPE, stderr=subprocess.PIPE)


def _wait_for_staging(study: Path, proc: subprocess.Popen, rows: int = 0) -> Path:
    """Return the staging folder of a running trial once its metrics.jsonl has ``rows``."""
    deadline = time.monotonic() + 60
    while time.monotonic() < deadline:
        assert proc.poll() is None, proc.communicate()
        for stage in study.glob(f"{STAGING_PREFIX}*"):
            metrics = stage / "metrics.jsonl"
            try:
                n = metrics.read_text().count("\n") if metrics.is_file() else -1
            except OSError:
                n = -1
            if n >= rows:
                return stage
        time.sleep(0.01)
    raise AssertionError("the trial never started writing")


def test_rerun_over_a_complete_run_is_refused_and_overwrite_replaces_it_whole(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", *TINY, *SHORT, "--out", str(out)]) == 0
    run = out / "default" / TINY_ID
    first = _files(run)
    assert {"config.json", "metrics.jsonl", "recording.rrd", "summary.json"} == set(first)
    # Atomic writes keep the default mode (mkstemp alone would give 0600).
    for name in ("config.json", "summary.json", "metrics.jsonl"):
        assert (run / name).stat().st_mode & 0o777 == default_file_mode()
    capsys.readouterr()
    # Same trial id, different settings the id leaves out: refused, nothing touched.
    assert main(["run", *TINY, "--max-time", "3", "--out", str(out)]) == 2
    err = _err_line(capsys)
    assert str(run) in err and "already complete" in err and "--overwrite" in err
    assert main(["run", *TINY, "--max-time", "nan", "--out", str(out)]) == 2
    assert "TrialConfig.max_time" in _err_line(capsys)
    assert _files(run) == first
    # --overwrite without recording: the old recording does not survive beside the new summary.
    assert main(["run", *TINY, *SHORT, "--record", "false", "--overwrite",
                 "--out", str(out)]) == 0  # fmt: skip
    assert set(_files(run)) == {"config.json", "metrics.jsonl", "summary.json"}
    assert is_complete(run) and _leftovers(run.parent) == []  # no staging, no lock


def test_failed_overwrite_exits_1_and_keeps_the_complete_run(tmp_path, capsys, monkeypatch):
    out = tmp_path / "out"
    assert main(["run", *TINY, *SHORT, "--record", "false", "--out", str(out)]) == 0
    run = out / "default" / TINY_ID
    first = _files(run)
    real = Trial._run_into

    def diverge(self, folder, progress):
        real(self, folder, progress)  # everything written, then the physics "diverges"
        raise PhysicsDivergence("MuJoCo warning at t=3.000 s: mjWARN_BADQACC x1")

    monkeypatch.setattr(Trial, "_run_into", diverge)
    capsys.readouterr()
    args = ["run", *TINY, *SHORT, "--record", "false", "--overwrite"]
    assert main([*args, "--out", str(out)]) == 1
    err = _err_line(capsys)
    assert err.startswith("fourcnet: run failed:") and "mjWARN_BADQACC" in err
    assert _files(run) == first and _leftovers(run.parent) == []
    # With no earlier run, the failed run's partial files stay for diagnosis, not complete.
    other = tmp_path / "fresh"
    assert main([*args, "--out", str(other)]) == 1
    partial = other / "default" / TINY_ID
    assert (partial / "metrics.jsonl").is_file() and not is_complete(partial)


def test_a_second_writer_is_refused_and_a_killed_rerun_loses_nothing(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", *LONG[:-1], "1", "--out", str(out)]) == 0  # a short complete run
    study = out / "default"
    run = study / LONG_ID
    first = _files(run)
    proc = _start([*LONG, "--overwrite"], out)
    try:
        stage = _wait_for_staging(study, proc, rows=1)
        # An identical trial into the same --out while the rerun writes: refused, not raced.
        capsys.readouterr()
        assert main(["run", *LONG, "--overwrite", "--out", str(out)]) == 2
        err = _err_line(capsys)
        assert "being written by" in err and f"pid {proc.pid}" in err
        with pytest.raises(OutputError, match="being written"):
            with StagedRun(run, overwrite=True):
                pass
        proc.send_signal(signal.SIGKILL)  # killed mid-trial: no cleanup of any kind
        proc.wait(timeout=30)
    finally:
        proc.kill()
    assert _files(run) == first and is_complete(run)
    assert stage.is_dir() and not is_complete(stage)  # a hidden, incomplete leftover
    assert [p.name for p in study.iterdir() if not p.name.startswith(".")] == [LONG_ID]
    # The kernel dropped the dead writer's lock: the next writer cleans up and refuses politely.
    assert main(["run", *LONG, "--out", str(out)]) == 2
    assert "already complete" in _err_line(capsys)
    with StagedRun(run, overwrite=True):
        assert not stage.exists()
    assert _leftovers(study) == []


def test_interrupted_run_leaves_nothing_and_exits_130(tmp_path, capsys, monkeypatch):
    real = Trial._run_into

    def interrupted(self, folder, progress):
        real(self, folder, progress)
        raise KeyboardInterrupt

    monkeypatch.setattr(Trial, "_run_into", interrupted)
    out = tmp_path / "out"
    assert main(["run", *TINY, *SHORT, "--record", "false", "--out", str(out)]) == 130
    assert _err_line(capsys).startswith("fourcnet: interrupted:")
    assert list((out / "default").iterdir()) == []  # no run folder, staging folder or lock


def test_bad_flags_exit_2_with_one_line_and_the_closest_flag(capsys):
    for argv, needle in (
        (["run", "--robts", "3"], "did you mean --robots?"),
        (["run", "--robots"], "--robots: expected one argument"),
        (["data", "generate"], "--out"),
        (["frobnicate"], "invalid choice"),
    ):
        with pytest.raises(SystemExit) as exit_:
            main(argv)
        assert exit_.value.code == 2
        err = _err_line(capsys)
        assert needle in err and "--help" in err


@pytest.mark.parametrize(
    ("flags", "field"),
    [
        (["--budget-energy", "nan"], "budget_energy"),
        (["--sim-comms-csp", "nan"], "csp"),
        (["--terrain-size", "nan,15"], "size"),
        (["--terrain-size", "inf,15"], "size"),
        (["--max-time=-inf"], "max_time"),
        (["--robots", "33"], "robots"),
        (["--seed", "1e400"], "seed"),
        (["--plan-period", "abc"], "plan_period"),
    ],
)
def test_impossible_values_exit_2_naming_the_field(tmp_path, capsys, flags, field):
    assert main(["run", *flags, "--out", str(tmp_path)]) == 2
    err = _err_line(capsys)
    assert err.startswith("fourcnet: config error:") and field in err
    assert not any(tmp_path.iterdir())  # nothing written


def test_bad_config_files_and_output_folders_exit_2_naming_the_path(tmp_path, capsys):
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"\xff\xfe\x00robots")
    broken = tmp_path / "broken.toml"
    broken.write_text("robots = [\n")
    for path in (binary, broken, tmp_path / "missing.toml"):
        assert main(["run", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
        assert str(path) in _err_line(capsys)
    blocker = tmp_path / "a-file"
    blocker.write_text("not a folder")
    assert main(["run", *TINY, "--record", "false", "--out", str(blocker / "runs")]) == 2
    err = _err_line(capsys)
    assert str(blocker / "runs") in err and "writable" in err


def test_view_mistakes_exit_2_and_a_failing_viewer_is_not_success(tmp_path, capsys, monkeypatch):
    assert main(["view", str(tmp_path / "no-such-run")]) == 2
    assert str(tmp_path / "no-such-run") in _err_line(capsys)
    assert main(["view", str(tmp_path)]) == 2  # a folder without a recording
    assert "recording.rrd" in _err_line(capsys)
    rrd = tmp_path / "recording.rrd"
    rrd.write_bytes(viewer.RRD_MAGIC + bytes(8) + viewer.RRD_FOOTER + bytes(4))  # whole, empty
    for var in viewer.DISPLAY_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    assert main(["view", str(tmp_path)]) == 2
    assert "--web" in _err_line(capsys)
    # With a display, a viewer that prints an error but exits 0 (as rerun does) fails.
    monkeypatch.setenv("DISPLAY", ":99")
    fake = [
        sys.executable,
        "-c",
        "import sys; print('Error: winit EventLoopError', file=sys.stderr)",
    ]
    monkeypatch.setattr(viewer, "viewer_command", lambda *a, **k: fake)
    assert main(["view", str(tmp_path)]) == 1
    err = capsys.readouterr().err
    assert "rerun viewer failed" in err and "Traceback" not in err
    assert main(["view", str(tmp_path), "--port", "70000"]) == 2
    assert "--port" in _err_line(capsys)


def test_many_robots_fit_in_mujoco_memory():
    # 24 robots on the default world overflowed MuJoCo's default arena (FatalError, then
    # mjWARN_CNSTRFULL at 32): the arena now grows with the team.
    terrain = generate_terrain(TerrainConfig(size=(15.0, 15.0)), 0)
    starts = start_poses(terrain.grid, 24, "opposite", np.random.default_rng(0))
    world = World(terrain, starts, WorldConfig(settle_time=0.02))
    world.step(5)
    assert world.model.narena >= (ARENA_MB_BASE + 24 * ARENA_MB_PER_ROBOT) * 10**6
    assert np.isfinite(world.data.qpos).all()
