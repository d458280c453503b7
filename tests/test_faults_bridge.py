"""Faults at the bridge: out-of-range commands, robots that stop for good, and signals.

The server runs in this process over real Zenoh on loopback (as in
tests/testbed/test_bridge_server.py) and is driven with out-of-range values; the signal
tests send real signals to real ``fourcnet serve`` / ``fourcnet robot`` processes.
"""

from __future__ import annotations

import logging
import math
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import pytest

from testbed.app.bridge import messages
from testbed.app.bridge.cli import print_serve_summary
from testbed.app.bridge.config import ServeConfig
from testbed.app.bridge.server import MAX_SPEED, MAX_YAW_RATE, BridgeServer, clip_command
from testbed.app.bridge.transport import NetConfig
from testbed.app.worlds import trial_config
from tests.testbed.test_bridge_server import Client, Served, free_port


def small_trial(max_time: float, budget: float = 50.0) -> Any:
    return trial_config(
        {
            "terrain": {"size": [6, 6], "obstacles": {"fraction": 0.03}},
            "robots": 1,
            "predictor": "npe",
            "max_time": max_time,
            "budget_energy": budget,
            "record": False,
        }
    )


class Commander(Client):
    """A scripted stack answering every scan with the same (v, omega), in range or not."""

    def __init__(self, port: int, v: float, w: float) -> None:
        super().__init__(port, v=v)
        self.w = w

    def _on_scan(self, msg: Any, info: Any) -> None:
        self.scans += 1
        while self.before_first:
            self.before_first.pop(0)()
        t = messages.seconds(msg.header.stamp)
        self.cmd.publish(messages.twist_stamped(t, "robot0/base_link", self.v, self.w))


class ServedTrial(Served):
    """`Served` with a given trial (budget) instead of the default one."""

    def __init__(self, cfg: Any, **serve: Any) -> None:
        import threading

        self.port = free_port()
        net = NetConfig(listen=(f"tcp/127.0.0.1:{self.port}",))
        self.server = BridgeServer(cfg, ServeConfig(wait_for_robots=20.0, **serve), net, None)
        self.result = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()


def test_the_limits_are_the_jackals() -> None:
    from testbed.world import jackal

    assert MAX_SPEED == jackal.MAX_SPEED == 2.0
    assert MAX_YAW_RATE == 4.0
    assert clip_command(500.0, 0.2) == (2.0, 0.2, True)
    assert clip_command(-1e308, -1e9) == (-2.0, -4.0, True)
    assert clip_command(1.0, -0.5) == (1.0, -0.5, False)
    assert clip_command(2.0, 4.0) == (2.0, 4.0, False)  # the limits themselves pass


@pytest.mark.parametrize(("v", "w"), [(500.0, 0.2), (1e308, -1e9)])
def test_a_huge_finite_cmd_vel_is_clipped_and_the_robot_keeps_going(
    v: float, w: float, caplog: pytest.LogCaptureFixture
) -> None:
    caplog.set_level(logging.WARNING, logger="fourcnet.bridge")
    served = ServedTrial(small_trial(2.0), rate=2.0)
    client = Commander(served.port, v, w)
    z = client.ctx.session
    from testbed.app.bridge import keys

    twist = keys.topic_key(0, "/robot0/cmd_vel", messages.TWIST, messages.type_hash(messages.TWIST))
    client.before_first.append(lambda: z.put(twist, messages.encode(messages.twist(math.inf, 0.0))))
    try:
        summary = served.join()
    finally:
        client.close()
    r = summary["robots"][0]
    assert summary["ticks"] == 20 and summary["ended"] == "max_time"
    assert r["retired"] is None  # before: retired on the first tick, run over at 0.1 s
    assert r["commands"] >= 10
    assert r["clipped"] == r["commands"]
    assert summary["clipped"] == {"/robot0/cmd_vel": r["commands"]}
    assert summary["rejected"] == {"/robot0/cmd_vel": {"invalid": 1}}  # non-finite: rejected
    # Energy is charged on what the wheels did: at most 2 m/s for 2 s.
    assert 0.1 < r["distance"] <= MAX_SPEED * summary["sim_time"] * 1.05
    assert r["energy_used"] <= r["energy_budget"]
    assert "beyond the Jackal's limits" in caplog.text


def test_a_retired_robot_is_logged_and_in_the_summary(
    caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    caplog.set_level(logging.WARNING, logger="fourcnet.bridge")
    served = ServedTrial(small_trial(4.0, budget=0.3), rate=4.0)
    client = Commander(served.port, 1.0, 0.0)
    try:
        summary = served.join()
    finally:
        client.close()
    r = summary["robots"][0]
    assert r["retired"] is not None and r["retired"]["reason"] == "energy budget spent"
    assert 0.0 < r["retired"]["at"] < 4.0
    assert summary["ended"] == "all robots retired" and summary["ticks"] < 40
    assert "robot0: retired at" in caplog.text and "energy budget spent" in caplog.text
    print_serve_summary(summary)
    out = capsys.readouterr().out
    assert "retired at" in out and "run ended early at" in out
    assert "every robot retired (robot0 energy budget spent at" in out


def test_a_robot_that_tips_over_ends_the_run_and_says_so(
    caplog: pytest.LogCaptureFixture, capsys: pytest.CaptureFixture[str]
) -> None:
    caplog.set_level(logging.WARNING, logger="fourcnet.bridge")
    net = NetConfig(listen=(f"tcp/127.0.0.1:{free_port()}",))
    server = BridgeServer(small_trial(3.0), ServeConfig(wait_for_robots=0.0, rate=20.0), net)
    server.sim.world.tilt = lambda i: 3.0  # rolled over at the first tick
    summary = server.run()
    r = summary["robots"][0]
    assert r["tipped_at"] is not None
    assert r["retired"] == {"at": pytest.approx(r["tipped_at"]), "reason": "tipped over"}
    assert summary["ended"] == "all robots retired" and summary["ticks"] == 1
    assert "robot0: retired at t = 0.1 s: tipped over" in caplog.text
    print_serve_summary(summary)
    out = capsys.readouterr().out
    assert "run ended early at 0.1 of 3.0 s simulated: every robot retired" in out
    assert "robot0 tipped over at 0.1 s" in out


# ---------------------------------------------------------------------- signals and MCAP
CLI = [sys.executable, "-m", "testbed.app.cli"]
SERVE = [
    "serve",
    "--terrain-size",
    "6,6",
    "--robots",
    "1",
    "--predictor",
    "npe",
    "--max-time",
    "600",
    "--record",
    "false",
    "--wait-for-robots",
    "0",
    "--rate",
    "5",
]


def _ignore_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # as a script's background job has it


def _serve(tmp: Path, mcap: Path, background: bool = False) -> subprocess.Popen[str]:
    """Start `fourcnet serve --mcap` free-running with no stack; return it once serving.
    ``background``: with SIGINT ignored, as `cmd &` in a non-interactive shell starts it."""
    proc = subprocess.Popen(
        [*CLI, *SERVE, "--listen", f"tcp/127.0.0.1:{free_port()}", "--mcap", str(mcap)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        cwd=tmp,
        preexec_fn=_ignore_sigint if background else None,
    )
    assert proc.stdout is not None
    line = proc.stdout.readline()  # printed once the world is built and the session open
    assert line.startswith("serving "), line + proc.communicate(timeout=30)[1]
    return proc


def _ended(proc: subprocess.Popen[str], timeout: float = 30.0) -> tuple[int, str]:
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.communicate()
        pytest.fail(f"the process did not end within {timeout:.0f} s of the signal")
    return proc.returncode, err


def _clock_times(messages_: list[tuple[str, Any]]) -> list[float]:
    return [m.clock.sec + m.clock.nanosec * 1e-9 for topic, m in messages_ if topic == "/clock"]


@pytest.mark.parametrize(
    ("sig", "code", "background"),
    [(signal.SIGTERM, 143, False), (signal.SIGINT, 130, False), (signal.SIGTERM, 143, True)],
)
def test_serve_finishes_its_mcap_on_sigterm_and_sigint(
    tmp_path: Path, sig: signal.Signals, code: int, background: bool
) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap = tmp_path / "run.mcap"
    proc = _serve(tmp_path, mcap, background)
    time.sleep(3.0)  # 15 s simulated at 5x: several flushes and chunks
    proc.send_signal(sig)
    rc, err = _ended(proc)
    assert rc == code, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and lines[0].startswith("fourcnet: interrupted"), err
    with open(mcap, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        summary = reader.get_summary()  # the footer and summary were written
        assert summary is not None and summary.statistics is not None
        decoded = [(c.topic, m) for _, c, _, m in reader.iter_decoded_messages()]
    times = _clock_times(decoded)
    assert len(times) >= 20 and times == sorted(times)
    assert summary.statistics.message_count == len(decoded)
    assert {t for t, _ in decoded} >= {"/clock", "/robot0/scan", "/robot0/odom"}


def test_serve_killed_outright_leaves_the_flushed_chunks_readable(tmp_path: Path) -> None:
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader
    from mcap_ros2.decoder import DecoderFactory

    mcap = tmp_path / "run.mcap"
    proc = _serve(tmp_path, mcap)
    time.sleep(3.5)
    proc.kill()  # SIGKILL: no handler, no footer
    proc.communicate(timeout=30)
    assert mcap.stat().st_size > 1000
    decoded: list[tuple[str, Any]] = []
    with open(mcap, "rb") as f:
        reader = NonSeekingReader(f, decoder_factories=[DecoderFactory()])
        try:
            for _, c, _, m in reader.iter_decoded_messages(log_time_order=False):
                decoded.append((c.topic, m))
        except (McapError, EOFError, struct.error):
            pass  # the record cut by the kill: everything before it was read
    times = _clock_times(decoded)
    # At least the chunks flushed before the last second (5 ticks of 0.1 s per wall second).
    assert len(times) >= 10 and times == sorted(times)
    assert sum(t == "/robot0/scan" for t, _ in decoded) >= 10


def test_robot_ends_on_sigterm_with_one_line() -> None:
    served = ServedTrial(small_trial(60.0), rate=1.0)
    port = served.port
    proc = subprocess.Popen(
        [*CLI, "robot", "--id", "0", "--connect", f"tcp/127.0.0.1:{port}"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        deadline = time.monotonic() + 60
        while not served.server.links[0].commands and time.monotonic() < deadline:
            assert proc.poll() is None, proc.communicate()
            time.sleep(0.1)
        if not served.server.links[0].commands:
            proc.kill()
            pytest.fail(f"the stack never drove its robot: {proc.communicate()}")
        proc.send_signal(signal.SIGTERM)
        rc, err = _ended(proc)
    finally:
        served.server.stop()
    assert rc == 143, err
    lines = [x for x in err.splitlines() if x.strip()]
    assert len(lines) == 1 and "SIGTERM" in lines[0], err
    summary = served.join()
    assert summary["ended"] == "stopped"


class Stopped(Exception):
    pass


def _raise_stopped(signum: int, frame: Any) -> None:
    raise Stopped(signum)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_waits_for_the_record_being_written(sig: signal.Signals) -> None:
    import os

    from testbed.app.bridge import interrupts

    previous = signal.signal(signal.SIGTERM, _raise_stopped)  # as `fourcnet` installs one
    expected = Stopped if sig == signal.SIGTERM else KeyboardInterrupt
    done = []
    try:
        with pytest.raises(expected), interrupts.deferrable():
            with interrupts.critical():
                os.kill(os.getpid(), sig)
                time.sleep(0.05)  # the handler has run by now; the record is still written
                done.append("record")
            done.append("after")  # not reached: the signal is handled as the section ends
        assert done == ["record"]
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler  # restored
        assert signal.getsignal(signal.SIGTERM) is _raise_stopped
    finally:
        signal.signal(signal.SIGTERM, previous)


def test_serve_on_a_full_disk_ends_with_one_line_and_keeps_the_partial_mcap(
    tmp_path: Path,
) -> None:
    from mcap.exceptions import McapError
    from mcap.reader import NonSeekingReader

    from tests.test_faults_io import _tmpfs

    disk = tmp_path / "disk"
    with _tmpfs(disk, "100k"):
        mcap = disk / "run.mcap"
        proc = subprocess.run(
            [sys.executable, "-m", "testbed.cli", "serve", "--robots", "1", "--terrain-size",
             "8,8", "--rate", "5", "--max-time", "20", "--wait-for-robots", "0",
             "--mcap", str(mcap)],
            capture_output=True, text=True, timeout=120,
        )
        assert proc.returncode == 1, proc.stderr
        lines = [line for line in proc.stderr.splitlines() if line.strip()]
        assert "Traceback" not in proc.stderr and len(lines) == 1, proc.stderr
        assert str(mcap) in lines[0] and "no space left" in lines[0]
        partial = disk / "run.mcap.partial"
        assert not mcap.exists() and partial.is_file() and f"kept in {partial}" in lines[0]
        records = 0
        with open(partial, "rb") as f:
            try:
                for _ in NonSeekingReader(f).iter_messages(log_time_order=False):
                    records += 1
            except (McapError, EOFError, struct.error):
                pass  # the chunk the disk could not take
        assert records > 0
