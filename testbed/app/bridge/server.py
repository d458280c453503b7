"""``fourcnet serve``: a trial's world whose robots are driven over Zenoh with ROS 2 messages.

Every control tick (10 Hz simulated) the server publishes ``/clock`` and, per robot under
``/robotK``: ``odom``, ``tf`` (odom -> base_link, base_link -> lidar), ``battery``, ``gps``
and ``scan`` (last, so a stack can treat it as "tick complete"). It applies the latest
``cmd_vel`` (Twist or TwistStamped) of each robot, stopping any robot whose commands have
been silent for `ServeConfig.watchdog` simulated seconds; it records the ``position`` each
stack publishes into a forwarding `testbed.world.comms.Comms` (the same model, seeded like the
trial's) and sends each robot, as ``received_trajectories``, exactly the points that model
lets through. Free-running at ``rate`` x real time, or in lockstep with the stacks.
"""

from __future__ import annotations

import logging
import threading
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import mujoco
import numpy as np

from planner.config import JACKAL_MAX_SPEED, JACKAL_MAX_YAW_RATE
from testbed.app.bridge import interrupts, keys, messages
from testbed.app.bridge.config import ServeConfig
from testbed.app.bridge.mcap_log import McapLog
from testbed.app.bridge.transport import Context, NetConfig, Node, Received
from testbed.core.config import to_dict
from testbed.world.comms import Comms
from testbed.world.sim import TeamSim
from testbed.world.starts import start_poses
from testbed.world.terrain import generate_terrain

log = logging.getLogger("fourcnet.bridge")

CONFIG_TOPIC = "/fourcnet/trial_config"
SERVER_NODE = "fourcnet_sim"
# Scans are reliable (not SensorDataQoS's best effort): Zenoh keeps FIFO order only within
# one reliability channel, and a stack must see a tick's trajectories before its scan. A
# best-effort subscriber still matches a reliable publisher.
QOS_SCAN = keys.QoS(depth=5)
QOS_CLOCK = keys.QoS(reliability="best_effort", depth=1)  # rclcpp ClockQoS
QOS_TF = keys.QoS(depth=100)  # tf2_ros's dynamic broadcaster
QOS_DEFAULT = keys.QoS(depth=10)
# The Jackal's base controller limits (jackal_control's diff-drive velocity limits): a
# command beyond them is clipped, never passed on to the wheels or the energy check.
MAX_SPEED = JACKAL_MAX_SPEED
MAX_YAW_RATE = JACKAL_MAX_YAW_RATE
RECORDED_STACK_TOPICS = {
    "map": messages.OCCUPANCY,
    "predicted_map": messages.OCCUPANCY,
    "confidence": messages.OCCUPANCY,
    "grid_map": messages.GRID_MAP,
    "goal_pose": messages.POSE,
    "goal_status": messages.STRING,
}
"""Topics between a robot's stack and others that ``--mcap`` subscribes to and records."""
QOS_RECORD = keys.QoS(depth=1)
RECORD_MAX_BYTES = 64 << 20  # a 15 x 15 m GridMap of four layers is 0.8 MB


def _record_only(msg: Any, info: Received) -> None:
    """Accept a message to be recorded (`Subscription` writes it to the MCAP file)."""


def clip_command(v: float, w: float) -> tuple[float, float, bool]:
    """Return (v, omega) clipped to the Jackal's limits and whether either was clipped."""
    cv = min(max(v, -MAX_SPEED), MAX_SPEED)
    cw = min(max(w, -MAX_YAW_RATE), MAX_YAW_RATE)
    return cv, cw, (cv != v or cw != w)


def build_world(cfg: Any) -> tuple[Any, list[tuple[float, float, float]], float]:
    """Return (terrain, start poses, per-robot budget) of a TrialConfig, drawn exactly as
    `testbed.app.trial.Trial` draws them (same seeds), so a bridged trial is the same world."""
    from testbed.app.trial import budget_for

    ss = np.random.SeedSequence([cfg.seed, 0x7121A1])
    start_rng = np.random.default_rng(ss.spawn(1)[0])
    terrain = generate_terrain(cfg.terrain, cfg.seed)
    starts = start_poses(terrain.grid, cfg.robots, cfg.layout, start_rng)
    return terrain, starts, budget_for(cfg)


def comms_rngs(seed: int, n: int) -> list[np.random.Generator]:
    """Return the radio-dropout streams TeamSim derives from ``seed`` for ``n`` robots."""
    children = np.random.SeedSequence([seed, 0x5E45]).spawn(n)
    return [np.random.default_rng(c.spawn(2)[1]) for c in children]


def percentiles(values: list[float], scale: float = 1.0) -> dict[str, float | int | None]:
    """Return count, p50, p99 and max of ``values`` times ``scale`` (None when empty)."""
    if not values:
        return {"count": 0, "p50": None, "p99": None, "max": None}
    a = np.asarray(values, dtype=np.float64) * scale
    return {
        "count": len(a),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


@dataclass
class RobotLink:
    """What the server knows of one robot's external stack."""

    name: str
    command: tuple[float, float] = (0.0, 0.0)
    command_sim: float | None = None
    """Simulation time (s) the latest cmd_vel arrived at."""
    command_stamp: float | None = None
    """Header stamp (s) of the latest TwistStamped: the scan it answered."""
    answered: int = -1
    """Latest tick whose scan a cmd_vel has answered (lockstep)."""
    positions: list[tuple[float, np.ndarray]] = field(default_factory=list)
    last_position: float = -1.0
    controllers: set[str] = field(default_factory=set)
    """Liveliness keys of the cmd_vel publishers of this robot (its stacks)."""
    reporters: set[str] = field(default_factory=set)
    """Liveliness keys of the position publishers of this robot."""
    connects: int = 0
    disconnects: int = 0
    watchdog_stops: int = 0
    stop_gaps: list[float] = field(default_factory=list)
    """Simulated seconds since the last cmd_vel at each watchdog stop."""
    stopped: bool = True
    commands: int = 0
    lag_ticks: list[int] = field(default_factory=list)
    cmd_latency_ns: list[int] = field(default_factory=list)
    exchanges: int = 0
    points_forwarded: int = 0
    clipped: int = 0
    """cmd_vel messages with a velocity beyond the Jackal's limits (applied clipped)."""
    retired_at: float | None = None
    """Sim seconds after the start at which the robot stopped for good (None: never)."""
    retired_reason: str | None = None


class BridgeServer:
    """One world served over Zenoh; `run` drives it to the end and returns the summary."""

    def __init__(
        self, cfg: Any, serve: ServeConfig, net: NetConfig, mcap: Path | None = None
    ) -> None:
        self.cfg, self.serve = cfg, serve
        self.terrain, self.starts, self.budget = build_world(cfg)
        self.sim = TeamSim(self.terrain, self.starts, cfg.sim, [self.budget] * cfg.robots, cfg.seed)
        n = self.sim.n
        self.dt = 1.0 / cfg.sim.control_rate
        self.datum = messages.Datum(
            serve.datum_latitude, serve.datum_longitude, serve.datum_altitude
        )
        self.forward = Comms(cfg.sim.comms, self.terrain.grid, n, comms_rngs(cfg.seed, n))
        self.recorder = McapLog(mcap) if mcap is not None else None
        self.ctx = Context(net, self.recorder, lambda: int(round(self.sim.time * 1e9)))
        self.links = [RobotLink(f"robot{i}") for i in range(n)]
        self._cond = threading.Condition()
        self.tick = 0
        self._sim_time = self.sim.time  # read by Zenoh threads; a float swap is atomic
        root = Node(self.ctx, "/", SERVER_NODE)
        self.pub_clock = root.publisher("/clock", messages.CLOCK, QOS_CLOCK)
        self.pub_config = root.publisher(CONFIG_TOPIC, messages.STRING, QOS_DEFAULT)
        self.pubs: list[dict[str, Any]] = []
        self.subs = []
        w = self.sim.world
        self._bodies = [int(w.physics.bind(r.base).element_id) for r in w.robots]
        self._lidar_tf = []
        for i, r in enumerate(w.robots):
            node = Node(self.ctx, f"/{r.name}", SERVER_NODE)
            block = serve.lockstep  # lockstep waits for the stacks anyway: never drop
            self.pubs.append(
                {
                    name: node.publisher(topic, rtype, qos, block)
                    for name, topic, rtype, qos in (
                        ("scan", "scan", messages.SCAN, QOS_SCAN),
                        ("odom", "odom", messages.ODOM, QOS_DEFAULT),
                        ("gps", "gps", messages.GPS, QOS_DEFAULT),
                        ("battery", "battery", messages.BATTERY, QOS_DEFAULT),
                        ("tf", "tf", messages.TF, QOS_TF),
                        ("traj", "received_trajectories", messages.PATH, QOS_DEFAULT),
                    )
                }
            )
            on_cmd = lambda m, info, i=i: self._on_cmd(i, m, info)  # noqa: E731
            on_pos = lambda m, info, i=i: self._on_position(i, m, info)  # noqa: E731
            mb = serve.max_message_bytes
            self.subs.append(
                node.subscription(
                    "cmd_vel",
                    {messages.TWIST: on_cmd, messages.TWIST_STAMPED: on_cmd},
                    QOS_DEFAULT,
                    mb,
                )
            )
            self.subs.append(
                node.subscription("position", {messages.POINT: on_pos}, QOS_DEFAULT, mb)
            )
            if self.recorder is not None:
                # What the robot's stack publishes for others (maps, goal status) and what
                # others send it (goals) is recorded too: the handler has nothing to do.
                for topic, rtype in RECORDED_STACK_TOPICS.items():
                    self.subs.append(
                        node.subscription(
                            topic, {rtype: _record_only}, QOS_RECORD, RECORD_MAX_BYTES
                        )
                    )
            site = w.physics.bind(r.lidar_site)
            self._lidar_tf.append((np.array(site.pos, float), np.array(site.quat, float)))
        self.ctx.watch(self._on_graph)
        self.wall_time = 0.0
        self.overruns = 0
        self.lockstep_timeouts = 0
        self._start_time = self.sim.time
        self._stop = threading.Event()

    # ------------------------------------------------------------------ callbacks (Zenoh)
    def _on_cmd(self, i: int, msg: Any, info: Received) -> None:
        v, w = messages.command(msg)  # raises MessageError on non-finite values: counted
        link = self.links[i]
        v_cmd, w_cmd = v, w
        v, w, clipped = clip_command(v, w)
        with self._cond:
            if clipped:
                link.clipped += 1
                if link.clipped <= 3 or link.clipped % 100 == 0:
                    log.warning(
                        "%s: cmd_vel (%.6g m/s, %.6g rad/s) beyond the Jackal's limits "
                        "(%g m/s, %g rad/s), applied as (%g, %g) (%d clipped so far)",
                        link.name,
                        v_cmd,
                        w_cmd,
                        MAX_SPEED,
                        MAX_YAW_RATE,
                        v,
                        w,
                        link.clipped,
                    )
            link.command = (v, w)
            link.command_sim = self._sim_time
            link.commands += 1
            if msg.__msgtype__ == messages.TWIST_STAMPED:
                link.command_stamp = messages.seconds(msg.header.stamp)
                if link.command_stamp >= self._sim_time - 1e-6:
                    link.answered = self.tick
            else:
                link.command_stamp = None
                link.answered = self.tick
            if info.latency_ns is not None:
                link.cmd_latency_ns.append(info.latency_ns)
            self._cond.notify_all()

    def _on_position(self, i: int, msg: Any, info: Received) -> None:
        p = msg.point
        xy = np.array([p.x, p.y], dtype=np.float64)
        if not np.isfinite(xy).all():
            raise messages.MessageError(f"position with non-finite coordinates {xy}")
        stamp = messages.seconds(msg.header.stamp)
        if stamp > self._sim_time + 1.0:  # would sit in the queue forever
            raise messages.MessageError(f"position stamped {stamp:.3f} s, in the future")
        with self._cond:
            self.links[i].positions.append((stamp, xy))
            self.links[i].last_position = max(self.links[i].last_position, stamp)
            self._cond.notify_all()

    def _on_graph(self, alive: bool, tok: keys.Token) -> None:
        if tok.kind != "MP" or tok.topic is None:
            return
        key = tok.keyexpr()
        for link in self.links:
            with self._cond:
                if tok.topic == f"/{link.name}/position":
                    (link.reporters.add if alive else link.reporters.discard)(key)
                if tok.topic != f"/{link.name}/cmd_vel":
                    continue
                if alive and key not in link.controllers:
                    link.controllers.add(key)
                    link.connects += 1
                    log.info("%s: controller %s/%s connected", link.name, tok.namespace, tok.node)
                elif not alive and key in link.controllers:
                    link.controllers.discard(key)
                    link.disconnects += 1
                    log.warning("%s: controller %s disconnected", link.name, tok.node)
                self._cond.notify_all()

    # ------------------------------------------------------------------ publishing
    def publish_config(self) -> None:
        """Publish the resolved trial config (JSON) the stacks build their world model from."""
        import json

        text = json.dumps(
            {
                "config": to_dict(self.cfg),
                "start_time": self._start_time,
                "dt": self.dt,
                "lockstep": self.serve.lockstep,
            }
        )
        self.pub_config.publish(messages.string(text))

    def publish_tick(self) -> None:
        """Publish this tick: poses (clock, odom, tf, battery, gps), then the comms round's
        trajectories, then the scans. In lockstep the round waits for the positions the
        stacks publish on receiving odom, so it sees them as the in-process trial does."""
        self.publish_poses()
        if self.serve.lockstep:
            t = self.sim.time
            self._wait_for(
                lambda link: not link.reporters or link.last_position >= t - 1e-6, "position"
            )
        self._record_positions()
        if self.tick > 0:  # a trial's first round is at its first tick, as TeamSim's
            self._exchange()
        for i, frame in enumerate(self.sim.scans):
            self.pubs[i]["scan"].publish(messages.laser_scan(frame.scan, frame.hit_kind))

    def publish_poses(self) -> None:
        """Publish /clock and every robot's odom, tf, battery and gps at this tick."""
        sim, w = self.sim, self.sim.world
        t = sim.time
        self.pub_clock.publish(messages.clock(t))
        vel = np.zeros(6)
        for i, r in enumerate(w.robots):
            p = self.pubs[i]
            b = self._bodies[i]
            pos, quat = w.data.xpos[b].copy(), w.data.xquat[b].copy()
            mujoco.mj_objectVelocity(w.model, w.data, mujoco.mjtObj.mjOBJ_BODY, b, vel, 1)
            ns = r.name
            p["odom"].publish(
                messages.odometry(t, f"{ns}/odom", f"{ns}/base_link", pos, quat, vel[3:], vel[:3])
            )
            lidar_xyz, lidar_q = self._lidar_tf[i]
            p["tf"].publish(
                messages.tf_message(
                    [
                        messages.transform(t, f"{ns}/odom", f"{ns}/base_link", pos, quat),
                        messages.transform(
                            t, f"{ns}/base_link", sim.scans[i].scan.frame_id, lidar_xyz, lidar_q
                        ),
                    ]
                )
            )
            e = sim.energy[i]
            p["battery"].publish(
                messages.battery(t, f"{ns}/base_link", e.left, e.budget, e.exhausted)
            )
            p["gps"].publish(messages.navsatfix(t, f"{ns}/base_link", pos, self.datum, 0.0))

    # ------------------------------------------------------------------ the loop
    def _commands(self) -> np.ndarray:
        """Return the [n, 2] commands to apply now, after the watchdog."""
        t = self.sim.time
        cmds = np.zeros((self.sim.n, 2))
        with self._cond:
            for i, link in enumerate(self.links):
                fresh = link.command_sim is not None and t - link.command_sim <= self.serve.watchdog
                if fresh:
                    cmds[i] = link.command
                    link.stopped = False
                    if link.command_stamp is not None:
                        link.lag_ticks.append(int(round((t - link.command_stamp) / self.dt)))
                elif not link.stopped:
                    link.stopped = True
                    link.watchdog_stops += 1
                    link.stop_gaps.append(t - (link.command_sim or t))
                    log.warning(
                        "%s: no cmd_vel for %.2f s (sim), watchdog stops it at t = %.1f s",
                        link.name,
                        t - (link.command_sim or t),
                        t - self._start_time,
                    )
        return cmds

    def _note_retirements(self) -> None:
        """Log each robot that stopped for good this tick, with the reason, once."""
        sim = self.sim
        for i, link in enumerate(self.links):
            e = sim.energy[i]
            if link.retired_at is not None or not e.exhausted:
                continue
            link.retired_at = sim.time - self._start_time
            if np.isfinite(sim.tipped_at[i]):
                link.retired_reason = "tipped over"
            else:
                link.retired_reason = "energy budget spent"
            log.warning(
                "%s: retired at t = %.1f s: %s (energy %.2f of %.2f used)",
                link.name,
                link.retired_at,
                link.retired_reason,
                e.used,
                e.budget,
            )

    def _record_positions(self) -> None:
        """Feed the forwarding comms model the positions published up to now, in order."""
        t = self.sim.time
        with self._cond:
            for i, link in enumerate(self.links):
                due = [p for p in link.positions if p[0] <= t + 1e-9]
                link.positions = [p for p in link.positions if p[0] > t + 1e-9]
                for _, xy in sorted(due, key=lambda p: p[0]):
                    self.forward.record(i, xy)

    def _exchange(self) -> None:
        """Run the comms round due now and forward each receiver the points it kept."""
        t = self.sim.time
        self.forward.last_round = []
        self.forward.maybe_exchange(t, self.sim.poses(), self.sim.active())
        per_receiver: dict[int, list[np.ndarray]] = {}
        for _, r, kept in self.forward.last_round:
            if len(kept):
                per_receiver.setdefault(r, []).append(kept)
        for r, parts in per_receiver.items():
            pts = np.concatenate(parts)
            self.pubs[r]["traj"].publish(messages.path(t, "map", pts))
            self.links[r].exchanges += 1
            self.links[r].points_forwarded += len(pts)

    def _wait_for(self, ok: Any, what: str) -> None:
        """Block until ``ok(link)`` holds for every robot, or `lockstep_timeout` passes."""
        deadline = time.perf_counter() + self.serve.lockstep_timeout
        with self._cond:
            while not all(ok(link) for link in self.links):
                left = deadline - time.perf_counter()
                if left <= 0:
                    self.lockstep_timeouts += 1
                    log.warning("lockstep tick %d: no %s from a stack in time", self.tick, what)
                    break
                self._cond.wait(left)

    def wait_for_robots(self) -> bool:
        """Publish the config until every robot has a controller or the wait ends; return
        True when all are present."""
        end = time.perf_counter() + self.serve.wait_for_robots
        while not self._stop.is_set():
            self.publish_config()
            if self.recorder is not None:
                self.recorder.flush()
            with self._cond:
                if all(link.controllers for link in self.links):
                    break
                left = end - time.perf_counter()
                if left <= 0:
                    missing = [link.name for link in self.links if not link.controllers]
                    log.warning("starting without controllers for %s", ", ".join(missing))
                    return False
                self._cond.wait(min(0.2, left))
        # The controller's token comes after its subscriptions; give their routes a moment.
        time.sleep(0.2)
        return True

    def stop(self) -> None:
        """Ask `run` (in another thread) to end after the tick in progress, as at max_time."""
        self._stop.set()
        with self._cond:
            self._cond.notify_all()

    def run(self) -> dict[str, Any]:
        """Run the world to TrialConfig.max_time (or until every budget is spent, or `stop`);
        return the summary. Always closes the session and the MCAP file: on SIGTERM and Ctrl-C
        too (the exception propagates once the file is finished)."""
        with interrupts.deferrable():
            return self._run()

    def _run(self) -> dict[str, Any]:
        try:
            if self.serve.wait_for_robots > 0:
                self.wait_for_robots()
            max_ticks = int(round(self.cfg.max_time / self.dt))
            period = self.dt / self.serve.rate
            wall0 = time.perf_counter()
            next_config = wall0 + self.serve.config_period
            self.publish_tick()
            while self.tick < max_ticks and self.sim.active().any() and not self._stop.is_set():
                if self.serve.lockstep:
                    tick = self.tick
                    self._wait_for(
                        lambda link, k=tick: not link.controllers or link.answered >= k, "cmd_vel"
                    )
                else:
                    delay = wall0 + (self.tick + 1) * period - time.perf_counter()
                    if delay > 0:
                        time.sleep(delay)
                    elif delay < -period:
                        self.overruns += 1
                cmds = self._commands()
                self.sim.tick(cmds)
                self.tick += 1
                self._sim_time = self.sim.time
                self._note_retirements()
                self.publish_tick()
                now = time.perf_counter()
                if now >= next_config:
                    self.publish_config()
                    if self.recorder is not None:
                        self.recorder.flush()  # a killed process keeps all but the last second
                    next_config = now + self.serve.config_period
            self.wall_time = time.perf_counter() - wall0
            # Let the stacks take the last tick in (and answer it) before the session goes.
            tick = self.tick
            with self._cond:
                self._cond.wait_for(
                    lambda: all(not k.controllers or k.answered >= tick for k in self.links),
                    timeout=0.5,
                )
            self.ctx.close()  # no message arrives after this, so counts and record agree
            return self.summary()
        finally:
            self.close()

    def close(self) -> None:
        """Stop the simulation threads, the Zenoh session and the recorder (idempotent; SIGTERM
        and Ctrl-C wait for it to finish)."""
        with interrupts.critical():
            try:
                self.sim.close()
                self.ctx.close()
            finally:
                if self.recorder is not None:
                    self.recorder.close()

    def summary(self) -> dict[str, Any]:
        """Return the run's figures: coverage, energy, traffic, rejections, lag, latency."""
        sim = self.sim
        robots = []
        for i, link in enumerate(self.links):
            e = sim.energy[i]
            robots.append(
                {
                    "name": link.name,
                    "coverage": 100 * sim.maps[i].coverage(),
                    "energy_used": e.used,
                    "energy_budget": e.budget,
                    "distance": e.distance,
                    # Sim seconds after the start at which the robot rolled over (None: never).
                    "tipped_at": (
                        float(sim.tipped_at[i] - self._start_time)
                        if np.isfinite(sim.tipped_at[i])
                        else None
                    ),
                    "commands": link.commands,
                    "clipped": link.clipped,
                    # Why and when (sim s after the start) the robot stopped for good.
                    "retired": (
                        {"at": link.retired_at, "reason": link.retired_reason}
                        if link.retired_at is not None
                        else None
                    ),
                    "watchdog_stops": link.watchdog_stops,
                    "watchdog_gaps": link.stop_gaps,
                    "controller_connects": link.connects,
                    "controller_disconnects": link.disconnects,
                    "exchanges": link.exchanges,
                    "points_forwarded": link.points_forwarded,
                    "command_lag_ticks": percentiles([float(x) for x in link.lag_ticks]),
                    "commands_on_time": (
                        float(np.mean(np.asarray(link.lag_ticks) <= 1)) if link.lag_ticks else None
                    ),
                    "cmd_latency_ms": percentiles(link.cmd_latency_ns, 1e-6),
                }
            )
        max_time = float(self.cfg.max_time)
        ticks_planned = int(round(max_time / self.dt))
        published = {}
        for p in [self.pub_clock, *(q for d in self.pubs for q in d.values())]:
            published[p.topic] = {"messages": p.sequence, "bytes": p.bytes_sent}
        return {
            "trial_id": self.cfg.trial_id,
            "seed": self.cfg.seed,
            "mode": "lockstep" if self.serve.lockstep else f"{self.serve.rate:g}x",
            "ticks": self.tick,
            "max_time": max_time,
            # "max_time"; "all robots retired" when every robot stopped for good first;
            # "stopped" when asked to (`stop`).
            "ended": (
                "max_time"
                if self.tick >= ticks_planned
                else "stopped"
                if self._stop.is_set()
                else "all robots retired"
            ),
            "sim_time": sim.time - self._start_time,
            "wall_time": self.wall_time,
            "real_time_factor": (sim.time - self._start_time) / max(self.wall_time, 1e-9),
            "overruns": self.overruns,
            "lockstep_timeouts": self.lockstep_timeouts,
            "team_coverage": 100 * sim.team_coverage(),
            "budget_per_robot": self.budget,
            "robots": robots,
            "rejected": {k: dict(v) for k, v in self.ctx.rejected.counts.items()},
            "clipped": {
                f"/{link.name}/cmd_vel": link.clipped for link in self.links if link.clipped
            },
            "published": published,
        }
