"""End to end: ``fourcnet serve`` with two robots and two ``fourcnet robot`` processes on
loopback (Zenoh peers, no router), against the in-process trial of the same config and seed.

Lockstep must reproduce the in-process trial exactly: the stacks rebuild each scan's
geometry from odom + tf bit for bit and plan inside the control loop, so every command is
the same. Free-running at 5x real time (stacks planning inside the control loop too) is a
different sample of the same trial whenever a stack answers a scan late: the command then
applied is the previous one, and contacts, the stuck timer and frontier choices amplify
the difference. On a loaded 2-core machine, over these 40 s trials (each bridged run's
start-up, ~10 s, is most of the rest) and longer ones, free-running runs covered between
about two thirds and all of the in-process coverage (a robot can lose time on a goal it then
abandons).
Hence the free-running bound is relative: at least half the in-process coverage, a sanity
check that free-running stacks explore like the in-process team (they moved, explored,
exchanged and kept their budgets, checked exactly); exactness is the lockstep test's job.
"""

from __future__ import annotations

import json
import socket
import subprocess
import sys
from pathlib import Path
from typing import Any

import pytest

from testbed.app.trial import Trial
from testbed.app.worlds import trial_config

MAX_TIME = 40.0  # s of sim time: TICKS control ticks of 0.1 s
TICKS = 400
COMMS_RANGE = 12.0
TRIAL = {
    "terrain": {"size": [8, 8], "obstacles": {"fraction": 0.06}},
    "robots": 2,
    "predictor": "npe",
    "max_time": MAX_TIME,
    "budget_energy": 25.0,
    # Beyond the world's diagonal (11.3 m): every round reaches the teammate wherever the
    # free-running robots drive, so "exchanged trajectories" is checked exactly, not by luck
    # (at 3 m, one free-running robot in CI never came in range: 0 exchanges).
    "sim": {"comms": {"range": COMMS_RANGE}},
    # The paper's utility plans in ~5 ms; the default visibility one takes ~0.1 s a cycle.
    "planner": "paper",
    "planning": {"navigation": {"max_speed": 0.3}},
    "record": False,
}
FLAGS = [
    "--terrain-size",
    "8,8",
    "--terrain-obstacles-fraction",
    "0.06",
    "--robots",
    "2",
    "--predictor",
    "npe",
    "--max-time",
    str(MAX_TIME),
    "--budget-energy",
    "25",
    "--sim-comms-range",
    str(COMMS_RANGE),
    "--planning.navigation.max-speed",
    "0.3",
    "--planner",
    "paper",
    "--record",
    "false",
]
FREE_RUNNING_SHARE = 0.5  # of the in-process team coverage, see the module docstring


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def in_process(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Any]:
    cfg = trial_config(TRIAL)
    return Trial(cfg, out_root=tmp_path_factory.mktemp("inproc")).run()


def _bridged(
    tmp: Path, serve_flags: list[str], robot_flags: list[str] = ()
) -> tuple[dict[str, Any], list[dict[str, Any]]]:
    """Run serve + two robot processes; return the server's and the stacks' summaries."""
    port = _port()
    cli = [sys.executable, "-m", "testbed.app.cli"]
    server = subprocess.Popen(
        [
            *cli,
            "serve",
            *FLAGS,
            *serve_flags,
            "--listen",
            f"tcp/127.0.0.1:{port}",
            "--summary",
            str(tmp / "server.json"),
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    robots = [
        subprocess.Popen(
            [
                *cli,
                "robot",
                "--id",
                str(k),
                "--connect",
                f"tcp/127.0.0.1:{port}",
                "--summary",
                str(tmp / f"robot{k}.json"),
                *robot_flags,
            ],
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            text=True,
        )
        for k in range(2)
    ]
    procs = [server, *robots]
    try:
        logs = [p.communicate(timeout=180)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, text in zip(procs, logs, strict=True):
        assert p.returncode == 0, text
    stacks = [json.loads((tmp / f"robot{k}.json").read_text()) for k in range(2)]
    return json.loads((tmp / "server.json").read_text()), stacks


def _check_common(summary: dict[str, Any], stacks: list[dict[str, Any]]) -> None:
    assert summary["ticks"] == TICKS and summary["rejected"] == {}
    for r, s in zip(summary["robots"], stacks, strict=True):
        assert r["distance"] > 2.0, r  # moved
        assert r["coverage"] > 20.0, r  # explored
        assert r["energy_used"] <= r["energy_budget"] + 0.1, r  # stayed within budget
        assert r["exchanges"] > 0 and r["points_forwarded"] > 0, r  # exchanged trajectories
        assert s["trajectory_messages"] == r["exchanges"]
        assert s["points_received"] == r["points_forwarded"]
        assert r["controller_connects"] == 1 and r["commands"] > TICKS // 2
        # The stack's own map, built from the received scans and odometry, is the map the
        # testbed's mapper built in the server from the same scans.
        assert s["scans"] == TICKS + 1 and s["scans_without_pose"] == 0
        assert s["coverage"] == pytest.approx(r["coverage"], abs=1e-9)
        # A robot that rolled over stops mapping in both (its LiDAR no longer scans the plane).
        if r["tipped_at"] is None:
            assert s["tipped_at"] is None
        else:
            assert s["tipped_at"] == pytest.approx(r["tipped_at"], abs=1e-6)


def test_lockstep_reproduces_the_in_process_trial(in_process: dict, tmp_path: Path) -> None:
    summary, stacks = _bridged(tmp_path, ["--lockstep", "true"])
    _check_common(summary, stacks)
    assert summary["lockstep_timeouts"] == 0
    assert summary["team_coverage"] == in_process["team_coverage"]
    for r, ref in zip(summary["robots"], in_process["robots"], strict=True):
        assert r["energy_used"] == ref["energy_used"] and r["distance"] == ref["distance"]
        assert r["exchanges"] == ref["exchanges"]
        assert r["points_forwarded"] == ref["points_received"]
        assert r["command_lag_ticks"]["max"] == 0 and r["watchdog_stops"] == 0


def test_free_running_stacks_stay_close_to_the_in_process_trial(
    in_process: dict, tmp_path: Path
) -> None:
    summary, stacks = _bridged(tmp_path, ["--rate", "5"], ["--plan-mode", "sync"])
    _check_common(summary, stacks)
    assert summary["real_time_factor"] > 4.0
    floor = FREE_RUNNING_SHARE * in_process["team_coverage"]
    assert summary["team_coverage"] >= floor, (summary["team_coverage"], in_process)
