"""``fourcnet serve`` and ``fourcnet robot``: the bridge's two commands.

    fourcnet serve --robots 2 --terrain.size 8 8 --rate 10 --mcap run.mcap
    fourcnet robot --id 0          # in another shell, once per robot

``serve`` takes every trial flag (``fourcnet run``'s, with ``--config`` and ``--world``) plus
the pacing and watchdog flags of `ServeConfig` and the network flags of `NetConfig`;
``robot`` takes the world from the bridge and only its own predictor, planner, planning
period and planner parameter flags (``--planning.navigation.max-speed``). Both
listen/connect on 127.0.0.1 unless told otherwise.
"""

from __future__ import annotations

import json
import logging
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated, Any, Literal

import tyro

from planner.config import PlannerConfig
from testbed.app.bridge.config import ServeConfig, StackConfig
from testbed.app.bridge.transport import NetConfig
from testbed.app.trial import TrialConfig
from testbed.core.cli import flag_overrides, parse

_FLAT = tyro.conf.arg(name="")


@dataclass(frozen=True)
class ServeArgs:
    """Serve a world over Zenoh with ROS 2 messages (a hardware-in-the-loop stand-in); start
    `fourcnet robot --id K` once per robot."""

    config: Path | None = None
    """TOML file of TrialConfig fields; flags override it, and it overrides the --world
    preset."""
    mcap: Path | None = None
    """Record every message to this MCAP file."""
    summary: Path | None = None
    """Also write the summary JSON to this file."""
    verbose: Annotated[bool, tyro.conf.arg(aliases=("-v",))] = False
    """Log every connect and rejection."""
    net: Annotated[NetConfig, _FLAT] = NetConfig()
    """Where the bridge listens (Zenoh peer mode)."""
    serve: Annotated[ServeConfig, _FLAT] = ServeConfig()
    """Pacing and guards."""
    trial: Annotated[TrialConfig, _FLAT] = TrialConfig()
    """The trial served."""


@dataclass(frozen=True)
class RobotArgs:
    """Run one robot's 4CNet-E stack against `fourcnet serve`: the world and trial come from
    the bridge; the flags below override the robot's own part of it."""

    id: int
    """Robot index K: the stack drives /robotK."""
    twist: bool = False
    """Send cmd_vel as geometry_msgs/Twist instead of TwistStamped."""
    config_timeout: float = 60.0
    """Wall seconds to wait for the bridge's trial config."""
    plan_mode: Literal["auto", "sync", "async"] = "auto"
    """Plan in the control loop (sync) or beside it (async); auto: sync in lockstep."""
    predictor: str | None = None
    """Override the served trial's predictor (a name as in `fourcnet run --predictor`)."""
    planner: str | None = None
    """Override the served trial's planner (as `fourcnet run --planner`; external: goal_pose)."""
    plan_period: float | None = None
    """Override the served trial's planning period (s)."""
    map_rate: float = 1.0
    """Maps per simulated second on /robotK/map, ... (each only while subscribed); 0: none."""
    summary: Path | None = None
    """Also write the summary JSON to this file."""
    verbose: Annotated[bool, tyro.conf.arg(aliases=("-v",))] = False
    """Log every connect and rejection."""
    net: Annotated[NetConfig, _FLAT] = NetConfig(
        listen=("tcp/127.0.0.1:0",), connect=("tcp/127.0.0.1:7447",)
    )
    """Where the stack listens and the bridge it connects to."""
    planner_fields: Annotated[PlannerConfig, tyro.conf.arg(name="planning")] = PlannerConfig()
    """Planner parameters given here override the served trial's (``--planning.*``, as in
    `fourcnet run`; the defaults shown are PlannerConfig's, not the trial's)."""


def _write_summary(path: Path | None, summary: dict[str, Any]) -> None:
    if path is not None:
        from testbed.core.runio import write_json_atomic

        write_json_atomic(path, summary)


def _logging(verbose: bool) -> None:
    logging.basicConfig(
        level=logging.INFO if verbose else logging.WARNING,
        format="%(asctime)s %(name)s %(levelname)s: %(message)s",
        stream=sys.stderr,
        force=True,  # an import may have configured the root logger already
    )


def print_serve_summary(summary: dict[str, Any]) -> None:
    """Print the served run's outcome: coverage, one line per robot, why it ended early."""
    print(
        f"team coverage {summary['team_coverage']:.1f}% in {summary['sim_time']:.1f} s simulated "
        f"({summary['real_time_factor']:.1f}x real time)"
    )
    for r in summary["robots"]:
        retired = r.get("retired")
        print(
            f"  {r['name']}: coverage {r['coverage']:.1f}%, energy {r['energy_used']:.1f}/"
            f"{r['energy_budget']:.1f}, commands {r['commands']}, watchdog stops "
            f"{r['watchdog_stops']}, exchanges {r['exchanges']}"
            + (f", clipped {r['clipped']}" if r.get("clipped") else "")
            + (f"; retired at {retired['at']:.1f} s: {retired['reason']}" if retired else "")
        )
    if summary.get("ended") == "all robots retired":
        why = ", ".join(
            f"{r['name']} {r['retired']['reason']} at {r['retired']['at']:.1f} s"
            for r in summary["robots"]
            if r.get("retired")
        )
        print(
            f"run ended early at {summary['sim_time']:.1f} of {summary['max_time']:.1f} s "
            f"simulated: every robot retired ({why})"
        )
    if summary["rejected"]:
        print(f"rejected messages: {json.dumps(summary['rejected'])}")
    if summary.get("clipped"):
        print(f"clipped commands (beyond the Jackal's limits): {json.dumps(summary['clipped'])}")


def main_serve(argv: list[str], prog: str = "fourcnet serve") -> int:
    """Run ``fourcnet serve``; return the exit code."""
    from testbed.app.bridge.server import BridgeServer
    from testbed.app.run_cli import parse_trial_args

    args, cfg = parse_trial_args(ServeArgs, argv, prog, ServeArgs.__doc__)
    _logging(args.verbose)
    serve, net = args.serve, args.net
    server = BridgeServer(cfg, serve, net, args.mcap)
    mode = "lockstep" if serve.lockstep else f"{serve.rate:g}x real time"
    print(
        f"serving {cfg.trial_id} ({cfg.robots} robots, {mode}) on {', '.join(net.listen)}, "
        f"domain {net.domain}; start `fourcnet robot --id K` for K in 0..{cfg.robots - 1}",
        flush=True,
    )
    summary = server.run()
    _write_summary(args.summary, summary)
    print_serve_summary(summary)
    return 0


def main_robot(argv: list[str], prog: str = "fourcnet robot") -> int:
    """Run ``fourcnet robot``; return the exit code."""
    from testbed.app.bridge.robot import RobotStack

    args = parse(RobotArgs, argv, prog, RobotArgs.__doc__)
    _logging(args.verbose)
    overrides: dict[str, Any] = {}
    if args.predictor is not None:
        overrides["predictor"] = args.predictor
    if args.plan_period is not None:
        overrides["plan_period"] = args.plan_period
    if args.planner is not None:
        overrides["planner"] = args.planner
    planning = flag_overrides(args, argv, "planner_fields")
    if planning:
        overrides["planning"] = planning
    stack = StackConfig(
        robot_id=args.id,
        stamped=not args.twist,
        config_timeout=args.config_timeout,
        plan_mode=args.plan_mode,
        map_rate=args.map_rate,
    )
    summary = RobotStack(stack, args.net, overrides).run()
    _write_summary(args.summary, summary)
    goals = summary.get("goals")
    print(
        f"robot{args.id}: map coverage {summary['coverage']:.1f}%, scans {summary['scans']}, "
        f"plans {summary['plans']}, trajectory messages {summary['trajectory_messages']}"
        + (
            f", goals {goals['goals_received']} ({goals['goals_reached']} reached, "
            f"{goals['goals_unreachable']} unreachable)"
            if goals
            else ""
        )
    )
    return 0
