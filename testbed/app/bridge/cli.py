"""``fourcnet serve`` and ``fourcnet robot``: the bridge's two commands.

    fourcnet serve --robots 2 --terrain-size 8,8 --rate 10 --mcap run.mcap
    fourcnet robot --id 0          # in another shell, once per robot

``serve`` takes every trial flag (``fourcnet run``'s) plus the pacing, watchdog and network
flags below; ``robot`` takes the world from the bridge and only its own predictor, planning
period and planner flags. Both listen/connect on 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import argparse
import json
import logging
import sys
from pathlib import Path
from typing import Any

from testbed.core.config import add_flags, collect_flags, from_dict


def _split(v: str | None) -> tuple[str, ...]:
    return tuple(e for e in (v or "").replace(",", " ").split() if e)


def _net(ns: argparse.Namespace, listen_default: str, connect_default: str) -> Any:
    from testbed.app.bridge.transport import NetConfig

    listen = _split(ns.listen) if ns.listen is not None else _split(listen_default)
    connect = _split(ns.connect) if ns.connect is not None else _split(connect_default)
    return NetConfig(listen=listen, connect=connect, domain=ns.domain, allow_remote=ns.allow_remote)


def _add_net_flags(p: argparse.ArgumentParser, listen: str, connect: str) -> None:
    p.add_argument("--listen", default=None, help=f"Zenoh endpoints to listen on ({listen!r})")
    p.add_argument("--connect", default=None, help=f"Zenoh endpoints to connect to ({connect!r})")
    p.add_argument("--domain", type=int, default=0, help="ROS_DOMAIN_ID of the key expressions")
    p.add_argument(
        "--allow-remote", action="store_true", help="allow listening on non-loopback addresses"
    )
    p.add_argument("--summary", default=None, help="also write the summary JSON to this file")
    p.add_argument("-v", "--verbose", action="store_true", help="log every connect and rejection")


def _write_summary(path: str | None, summary: dict[str, Any]) -> None:
    if path:
        from testbed.core.runio import write_json_atomic

        write_json_atomic(Path(path), summary)


def _logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s: %(message)s",
        stream=sys.stderr,
        force=True,  # an import may have configured the root logger already
    )


def _cmd_serve(ns: argparse.Namespace) -> int:
    from testbed.app.bridge.config import ServeConfig
    from testbed.app.bridge.server import BridgeServer
    from testbed.app.cli import _trial_config

    _logging(ns.verbose)
    cfg = _trial_config(ns)
    serve = from_dict(ServeConfig, collect_flags(ns, ServeConfig))
    net = _net(ns, "tcp/127.0.0.1:7447", "")
    server = BridgeServer(cfg, serve, net, Path(ns.mcap) if ns.mcap else None)
    mode = "lockstep" if serve.lockstep else f"{serve.rate:g}x real time"
    print(
        f"serving {cfg.trial_id} ({cfg.robots} robots, {mode}) on {', '.join(net.listen)}, "
        f"domain {net.domain}; start `fourcnet robot --id K` for K in 0..{cfg.robots - 1}",
        flush=True,
    )
    summary = server.run()
    _write_summary(ns.summary, summary)
    print(
        f"team coverage {summary['team_coverage']:.1f}% in {summary['sim_time']:.1f} s simulated "
        f"({summary['real_time_factor']:.1f}x real time)"
    )
    for r in summary["robots"]:
        print(
            f"  {r['name']}: coverage {r['coverage']:.1f}%, energy {r['energy_used']:.1f}/"
            f"{r['energy_budget']:.1f}, commands {r['commands']}, watchdog stops "
            f"{r['watchdog_stops']}, exchanges {r['exchanges']}"
        )
    if summary["rejected"]:
        print(f"rejected messages: {json.dumps(summary['rejected'])}")
    return 0


def _cmd_robot(ns: argparse.Namespace) -> int:
    from planner.config import PlannerConfig
    from testbed.app.bridge.config import StackConfig
    from testbed.app.bridge.robot import RobotStack

    _logging(ns.verbose)
    overrides: dict[str, Any] = {}
    if ns.predictor is not None:
        overrides["predictor"] = ns.predictor
    if ns.plan_period is not None:
        overrides["plan_period"] = ns.plan_period
    planner = collect_flags(ns, PlannerConfig, prefix="planner.")
    if planner:
        overrides["planner"] = planner
    stack = StackConfig(
        robot_id=ns.id,
        stamped=not ns.twist,
        config_timeout=ns.config_timeout,
        planning=ns.planning,
    )
    net = _net(ns, "tcp/127.0.0.1:0", "tcp/127.0.0.1:7447")
    summary = RobotStack(stack, net, overrides).run()
    _write_summary(ns.summary, summary)
    print(
        f"robot{ns.id}: map coverage {summary['coverage']:.1f}%, scans {summary['scans']}, "
        f"plans {summary['plans']}, trajectory messages {summary['trajectory_messages']}"
    )
    return 0


def add_bridge_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``serve`` and ``robot`` to the ``fourcnet`` command."""
    from planner.config import PlannerConfig
    from testbed.app.bridge.config import ServeConfig
    from testbed.app.trial import TrialConfig

    serve = sub.add_parser(
        "serve",
        help="serve a world over Zenoh with ROS 2 messages (hardware-in-the-loop stand-in)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    serve.add_argument("--config", default=None, help="TOML file of TrialConfig fields")
    serve.add_argument("--mcap", default=None, help="record every message to this MCAP file")
    _add_net_flags(serve, "tcp/127.0.0.1:7447", "")
    add_flags(serve, ServeConfig)
    add_flags(serve, TrialConfig)
    serve.set_defaults(func=_cmd_serve)
    robot = sub.add_parser(
        "robot",
        help="run one robot's 4CNet-E stack against `fourcnet serve`",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    robot.add_argument("--id", type=int, required=True, help="robot index K (/robotK)")
    robot.add_argument("--twist", action="store_true", help="send Twist instead of TwistStamped")
    robot.add_argument("--config-timeout", type=float, default=60.0, help="wall s to wait")
    robot.add_argument(
        "--planning",
        default="auto",
        choices=("auto", "sync", "async"),
        help="plan in the control loop (sync) or beside it (async); auto: sync in lockstep",
    )
    robot.add_argument("--predictor", default=None, help="override the trial's predictor")
    robot.add_argument("--plan-period", default=None, help="override the planning period (s)")
    _add_net_flags(robot, "tcp/127.0.0.1:0", "tcp/127.0.0.1:7447")
    add_flags(robot, PlannerConfig, prefix="planner.")
    robot.set_defaults(func=_cmd_robot)
