"""Bridge speed: publish -> receive latency, message rates, and the fastest real time two
external 4CNet-E stacks keep up with.

    python -m benchmarks.bridge_speed [--seconds 20] [--rates 2,4,6,8,12]
        [--out benchmarks/out/bridge_speed.json]

1. Latency and rates, 6 robots: ``fourcnet serve`` (default 15 x 15 m world) at 1x real time
   and one echo process that answers every robot's scan with a TwistStamped at once. Scan
   latency is measured in the echo process, command latency in the server, both from the
   attachment's source timestamp (same host clock) to the subscription callback.
2. Real-time multiples, 2 robots: ``fourcnet serve`` free-running at each rate with two
   ``fourcnet robot`` processes (8 x 8 m, the e2e test's world). A rate is *sustained* when
   the server keeps >= 95 % of it and >= 95 % of the applied commands answer the current
   or the previous scan. Watchdog stops are reported beside it: on a shared machine one
   scheduling hiccup of 0.5 / rate wall seconds fires one. Lockstep (exact, as fast as
   the stacks answer) is measured too.
"""

from __future__ import annotations

import argparse
import json
import os
import socket
import subprocess
import sys
import tempfile
import threading
from pathlib import Path
from typing import Any

import numpy as np

from testbed.core.runio import write_json_atomic

CLI = [sys.executable, "-m", "testbed.app.cli"]
SMALL = [
    "--terrain-size", "8,8", "--terrain-obstacles-fraction", "0.06", "--robots", "2",
    "--predictor", "npe", "--budget-energy", "25", "--sim-comms-range", "3",
    "--planning.navigation.max-speed", "0.3", "--planner", "paper", "--record", "false",
]  # fmt: skip


def _port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _run(cmds: list[list[str]], timeout: float) -> None:
    """Run processes side by side; raise with the log of the first that failed."""
    procs = [
        subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        for c in cmds
    ]
    try:
        logs = [p.communicate(timeout=timeout)[0] for p in procs]
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
                p.wait()
    for p, log in zip(procs, logs, strict=True):
        if p.returncode != 0:
            raise RuntimeError(f"{' '.join(p.args)} failed:\n{log[-3000:]}")


def echo(port: int, robots: int, out: Path) -> None:
    """Answer every robot's scan with a TwistStamped until the bridge goes away."""
    from testbed.app.bridge import messages
    from testbed.app.bridge.server import SERVER_NODE
    from testbed.app.bridge.transport import Context, NetConfig, Node

    ctx = Context(NetConfig(listen=("tcp/127.0.0.1:0",), connect=(f"tcp/127.0.0.1:{port}",)))
    gone = threading.Event()
    lat: list[int] = []
    sizes: list[int] = []
    lock = threading.Lock()

    def graph(alive: bool, tok: Any) -> None:
        if tok.kind == "NN" and tok.node == SERVER_NODE and tok.namespace == "/" and not alive:
            gone.set()

    ctx.watch(graph)
    for i in range(robots):
        node = Node(ctx, f"/robot{i}", "echo")
        pub = node.publisher("cmd_vel", messages.TWIST_STAMPED)

        def on_scan(msg: Any, info: Any, pub: Any = pub, i: int = i) -> None:
            t = messages.seconds(msg.header.stamp)
            pub.publish(messages.twist_stamped(t, f"robot{i}/base_link", 0.3, 0.4))
            with lock:
                if info.latency_ns is not None:
                    lat.append(info.latency_ns)
                sizes.append(info.size)

        node.subscription("scan", {messages.SCAN: on_scan})
    while not gone.wait(0.2):
        pass
    ctx.close()
    write_json_atomic(out, {"scan_latency_ns": lat, "scan_bytes": sizes})


def latency(seconds: float) -> dict[str, Any]:
    """Return scan / command latency (ms) and message rates with 6 robots at 1x."""
    from testbed.app.bridge.server import percentiles

    with tempfile.TemporaryDirectory() as tmp:
        port = _port()
        serve = [
            *CLI, "serve", "--robots", "6", "--predictor", "npe", "--budget", "high",
            "--record", "false", "--rate", "1", "--max-time", str(seconds),
            "--listen", f"tcp/127.0.0.1:{port}", "--summary", f"{tmp}/server.json",
        ]  # fmt: skip
        helper = [
            sys.executable, "-m", "benchmarks.bridge_speed", "echo", "--port", str(port),
            "--robots", "6", "--out", f"{tmp}/echo.json",
        ]  # fmt: skip
        _run([serve, helper], timeout=seconds * 3 + 120)
        s = json.loads(Path(f"{tmp}/server.json").read_text())
        e = json.loads(Path(f"{tmp}/echo.json").read_text())
    wall = s["wall_time"]
    pub = s["published"]
    n_msgs = sum(v["messages"] for v in pub.values())
    n_bytes = sum(v["bytes"] for v in pub.values())
    return {
        "robots": 6,
        "sim_time": s["sim_time"],
        "wall_time": wall,
        "real_time_factor": s["real_time_factor"],
        "scan_latency_ms": percentiles(e["scan_latency_ns"], 1e-6),
        "cmd_latency_ms": {
            "p50": float(np.median([r["cmd_latency_ms"]["p50"] for r in s["robots"]])),
            "p99": float(max(r["cmd_latency_ms"]["p99"] for r in s["robots"])),
        },
        "scan_bytes": int(np.median(e["scan_bytes"])) if e["scan_bytes"] else None,
        "published_msgs_per_s": n_msgs / wall,
        "published_MB_per_s": n_bytes / wall / 1e6,
        "commands_per_s": sum(r["commands"] for r in s["robots"]) / wall,
        "rejected": s["rejected"],
    }


def two_stacks(mode: list[str], seconds: float) -> dict[str, Any]:
    """Return how the server and two `fourcnet robot` stacks fared in one run."""
    with tempfile.TemporaryDirectory() as tmp:
        port = _port()
        serve = [
            *CLI, "serve", *SMALL, *mode, "--max-time", str(seconds),
            "--listen", f"tcp/127.0.0.1:{port}", "--summary", f"{tmp}/server.json",
        ]  # fmt: skip
        robots = [
            [*CLI, "robot", "--id", str(k), "--connect", f"tcp/127.0.0.1:{port}",
             "--summary", f"{tmp}/robot{k}.json"]
            for k in range(2)
        ]  # fmt: skip
        _run([serve, *robots], timeout=seconds * 4 + 180)
        s = json.loads(Path(f"{tmp}/server.json").read_text())
        stacks = [json.loads(Path(f"{tmp}/robot{k}.json").read_text()) for k in range(2)]
    lags = [r["command_lag_ticks"] for r in s["robots"]]
    return {
        "mode": s["mode"],
        "achieved_rate": s["real_time_factor"],
        "team_coverage": s["team_coverage"],
        "watchdog_stops": sum(r["watchdog_stops"] for r in s["robots"]),
        "lag_ticks_p50": max(x["p50"] or 0 for x in lags),
        "lag_ticks_p99": max(x["p99"] or 0 for x in lags),
        "on_time_share": min(r["commands_on_time"] for r in s["robots"]),
        "overruns": s["overruns"],
        "scan_latency_ms_p99": max(st["scan_latency_ms"]["p99"] for st in stacks),
        "plan_ms_p50": max(st["plan_ms"]["p50"] or 0 for st in stacks),
    }


def sustained(row: dict[str, Any], rate: float) -> bool:
    """Return True when a free-running run kept up (see the module docstring)."""
    return row["achieved_rate"] >= 0.95 * rate and row["on_time_share"] >= 0.95


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = ap.add_subparsers(dest="cmd")
    e = sub.add_parser("echo", help="(internal) the echo client of the latency run")
    e.add_argument("--port", type=int, required=True)
    e.add_argument("--robots", type=int, default=6)
    e.add_argument("--out", required=True)
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated s per run")
    ap.add_argument("--rates", default="2,4,6,8,12", help="real-time multiples to try")
    ap.add_argument("--out", default="benchmarks/out/bridge_speed.json")
    args = ap.parse_args()
    if args.cmd == "echo":
        echo(args.port, args.robots, Path(args.out))
        return
    load = os.getloadavg()[0]
    print(f"load average {load:.2f} on {os.cpu_count()} cores")
    lat = latency(args.seconds)
    print(
        f"6 robots at 1x: scan latency p50 {lat['scan_latency_ms']['p50']:.2f} ms, p99 "
        f"{lat['scan_latency_ms']['p99']:.2f} ms; cmd_vel latency p50 "
        f"{lat['cmd_latency_ms']['p50']:.2f} ms, p99 {lat['cmd_latency_ms']['p99']:.2f} ms; "
        f"{lat['published_msgs_per_s']:.0f} msg/s ({lat['published_MB_per_s']:.2f} MB/s) out, "
        f"{lat['commands_per_s']:.0f} cmd/s in"
    )
    rows = {}
    best = None
    print(f"{'mode':>9} {'achieved':>9} {'on time':>8} {'lag p99':>8} {'wd stops':>9} {'cov %':>6}")
    for mode in [["--lockstep", "true"]] + [["--rate", r] for r in args.rates.split(",")]:
        row = two_stacks(mode, args.seconds)
        key = row["mode"]
        rate = None if mode[0] == "--lockstep" else float(mode[1])
        row["sustained"] = None if rate is None else sustained(row, rate)
        rows[key] = row
        if row["sustained"]:
            best = max(best or 0.0, rate)
        print(
            f"{key:>9} {row['achieved_rate']:>8.2f}x {row['on_time_share']:>8.1%} "
            f"{row['lag_ticks_p99']:>8.1f} {row['watchdog_stops']:>9d} {row['team_coverage']:>6.1f}"
            + ("" if row["sustained"] is None else ("  sustained" if row["sustained"] else ""))
        )
    print(f"highest sustained real-time multiple, two external stacks: {best}")
    out = Path(args.out)
    write_json_atomic(
        out,
        {
            "load_average": load,
            "seconds": args.seconds,
            "latency_6_robots": lat,
            "two_stacks": rows,
            "highest_sustained_rate": best,
        },
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
