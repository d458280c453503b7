"""``fourcnet robot --id K``: one robot's 4CNet-E stack as its own process, on the bridge only.

The stack learns the world's extent, its team size and the trial seed from the config the
bridge publishes on ``/fourcnet/trial_config``; everything it knows about where it is and
what it sees comes from ROS 2 messages: ``odom`` (pose), ``tf`` (where the LiDAR sits),
``scan`` (ranges; the intensities carry the return class), ``battery`` (budget left) and
``received_trajectories`` (teammates' points the radio let through). It maps with the
testbed's own mapper on the received ranges (`testbed.world.mapping.RobotMap`), predicts with the
configured predictor, plans and follows with the configured planner (`planner.base.Planner`,
built as the trial builds it: `testbed.app.trial.make_planner`), and sends
``cmd_vel`` (TwistStamped, stamped with the scan it answers) and its ``position``.

While someone subscribes it publishes its maps (`MAP_TOPICS`, latched as map_server's) every
``1 / map_rate`` simulated seconds: the observed map, the latest planning cycle's prediction
and confidence as ``nav_msgs/OccupancyGrid`` and all of them as one ``grid_map_msgs/GridMap``.
With the ``external`` planner (`planner.external.ExternalGoals`) it drives to the goals of
``goal_pose`` (``geometry_msgs/PoseStamped``) and reports each goal's end on ``goal_status``.

The map's height channel is the testbed's stand-in for 3D height mapping, which a 2D scan
cannot carry: the stack regenerates the terrain elevation from the trial config and seed,
exactly the values the in-process mapper reads. Observed cells and obstacles come only from
the received scans.
"""

from __future__ import annotations

import copy
import json
import logging
import queue
import threading
import time
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any

import numpy as np

from testbed.app.bridge import keys, messages
from testbed.app.bridge.config import StackConfig
from testbed.app.bridge.server import CONFIG_TOPIC, QOS_DEFAULT, SERVER_NODE, percentiles
from testbed.app.bridge.transport import Context, NetConfig, Node, Received
from testbed.core.config import ConfigError, from_dict, merge
from testbed.core.maps import OBSTACLE_HEIGHT
from testbed.world.comms import rasterize_points
from testbed.world.lidar import HIT_NONE, HIT_OBSTACLE, LaserScan, ScanFrame
from testbed.world.physics import tilt_of

log = logging.getLogger("fourcnet.bridge")

MAP_TOPICS = {
    "map": messages.OCCUPANCY,
    "predicted_map": messages.OCCUPANCY,
    "confidence": messages.OCCUPANCY,
    "grid_map": messages.GRID_MAP,
}
"""The stack's map outputs under /robotK and their types."""
GRID_MAP_LAYERS = ("elevation", "observed", "predicted", "confidence")
QOS_MAP = keys.QoS(durability="transient_local", depth=1)  # map_server's: reliable, latched
MAP_FRAME = "map"
"""The frame of maps, goals and trajectories: the world frame (the same as robotK/odom)."""


# ----------------------------------------------------------------------------- geometry
def _quat2mat(q: np.ndarray) -> np.ndarray:
    """Return the 3 x 3 rotation of unit quaternion (w, x, y, z) with MuJoCo's own routine,
    so the reconstructed beams equal the simulator's bit for bit (a numpy formula differs in
    the last bit on the diagonal, and chaotic contact dynamics amplify that)."""
    import mujoco

    out = np.zeros(9)
    mujoco.mju_quat2Mat(out, np.asarray(q, dtype=np.float64))
    return out.reshape(3, 3)


def _mulquat(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Return the quaternion product a * b (w, x, y, z), MuJoCo's ``mju_mulQuat``."""
    import mujoco

    out = np.zeros(4)
    mujoco.mju_mulQuat(out, np.asarray(a, dtype=np.float64), np.asarray(b, dtype=np.float64))
    return out


def scan_frame(
    scan: Any, odom: Any, lidar_xyz: np.ndarray, lidar_wxyz: np.ndarray, angles: np.ndarray
) -> ScanFrame:
    """Return the `ScanFrame` of a LaserScan taken at the odom pose, with the LiDAR at
    ``lidar_xyz`` / ``lidar_wxyz`` in base_link and beams at ``angles`` (rad)."""
    p = odom.pose.pose
    base = np.array([p.position.x, p.position.y, p.position.z])
    qb = messages.quat_wxyz(p.orientation)
    mb = _quat2mat(qb)
    v = lidar_xyz
    origin = np.array([mb[k, 0] * v[0] + mb[k, 1] * v[1] + mb[k, 2] * v[2] for k in range(3)])
    origin = origin + base
    identity = np.array_equal(lidar_wxyz, [1.0, 0.0, 0.0, 0.0])
    rot = mb if identity else _quat2mat(_mulquat(qb, lidar_wxyz))
    local = np.column_stack([np.cos(angles), np.sin(angles), np.zeros_like(angles)])
    dirs = local @ rot.T
    ranges = np.asarray(scan.ranges, dtype=np.float32)
    inten = np.asarray(scan.intensities)
    if len(inten) == len(ranges):
        kind = np.rint(inten).astype(np.int8)
    else:  # a scan without return classes: every return is an obstacle, as on hardware
        kind = np.where(np.isfinite(ranges), HIT_OBSTACLE, HIT_NONE).astype(np.int8)
    ls = LaserScan(
        stamp=messages.seconds(scan.header.stamp),
        frame_id=scan.header.frame_id,
        angle_min=scan.angle_min,
        angle_max=scan.angle_max,
        angle_increment=scan.angle_increment,
        time_increment=scan.time_increment,
        scan_time=scan.scan_time,
        range_min=scan.range_min,
        range_max=scan.range_max,
        ranges=ranges,
    )
    return ScanFrame(scan=ls, origin=origin, directions=dirs, hit_kind=kind)


def beam_angles(scan: Any, configured: np.ndarray) -> np.ndarray:
    """Return the beam angles (rad, float64): the configured LiDAR's when the message
    describes it (its float32 fields round them), else angle_min + k * increment."""
    n = len(scan.ranges)
    if (
        len(configured) == n
        and abs(scan.angle_min - configured[0]) < 1e-6
        and (n < 2 or abs(scan.angle_increment - (configured[1] - configured[0])) < 1e-6)
    ):
        return configured
    return scan.angle_min + np.arange(n) * float(scan.angle_increment)


# ----------------------------------------------------------------------------- the stack
class RobotStack:
    """One robot's 4CNet-E over the bridge; `run` returns its summary when the bridge ends."""

    def __init__(
        self, stack: StackConfig, net: NetConfig, overrides: dict[str, Any] | None = None
    ) -> None:
        self.stack = stack
        self.overrides = overrides or {}
        self.ns = f"/robot{stack.robot_id}"
        self._clock_ns = 0
        self.ctx = Context(net, log_time_ns=lambda: self._clock_ns)
        self.node = Node(self.ctx, self.ns, "fourcnet_e")
        self._config: dict[str, Any] | None = None
        self._got_config = threading.Event()
        self._server_seen = threading.Event()
        self._server_gone = threading.Event()
        self._lock = threading.Lock()
        self._pose_arrived = threading.Condition()
        self._odom: dict[int, Any] = {}
        self._battery: dict[int, tuple[float, bool]] = {}
        self._lidar: tuple[np.ndarray, np.ndarray] | None = None
        self._scans: queue.Queue = queue.Queue()
        self.stats: dict[str, Any] = {
            "scans": 0,
            "scans_skipped": 0,
            "scans_without_pose": 0,
            "tipped_at": None,  # sim seconds after the start at which the body rolled over
            "trajectory_messages": 0,
            "points_received": 0,
            "plans": 0,
            "plans_skipped": 0,
        }
        self._plan_time: list[float] = []
        self._planning: Future | None = None
        self._pool = ThreadPoolExecutor(1, thread_name_prefix="planning")
        self._scan_latency: list[int] = []
        self._cmd_compute: list[float] = []
        self._belief: tuple[float, Any] | None = None  # (stamp s, Belief) of the latest plan
        self.map_pubs: dict[str, Any] = {}
        self._map_next: dict[str, float] = {}
        self._map_matched: dict[str, bool] = {}
        self.maps_published = {t: 0 for t in MAP_TOPICS}
        self.last_map: dict[str, Any] | None = None
        self.external = False
        self._incoming_goals: queue.Queue = queue.Queue()
        self._goal: tuple[int, tuple[float, float]] | None = None  # latest accepted (id, xy)
        self._goal_ids = 0
        self._goal_energy: dict[int, float | None] = {}
        self._goals_announced: set[int] = set()
        self._goals_ended: set[int] = set()
        self._plan_now = False
        self.goal_log: list[dict[str, Any]] = []
        """Every goal_status published, in order."""
        self.ctx.watch(self._on_graph)
        self.node.subscription(CONFIG_TOPIC, {messages.STRING: self._on_config}, QOS_DEFAULT)

    # ------------------------------------------------------------------ callbacks (Zenoh)
    def _on_graph(self, alive: bool, tok: keys.Token) -> None:
        if tok.kind == "NN" and tok.node == SERVER_NODE and tok.namespace == "/":
            (self._server_seen if alive else self._server_gone).set()

    def _on_config(self, msg: Any, info: Received) -> None:
        if not self._got_config.is_set():
            self._config = json.loads(msg.data)
            self._got_config.set()

    def _on_clock(self, msg: Any, info: Received) -> None:
        self._clock_ns = messages.stamp_ns(msg.clock)

    def _on_odom(self, msg: Any, info: Received) -> None:
        stamp = messages.stamp_ns(msg.header.stamp)
        with self._pose_arrived:
            self._odom[stamp] = msg
            for old in [s for s in self._odom if s < stamp - 5_000_000_000]:
                del self._odom[old]
            self._pose_arrived.notify_all()
        p = msg.pose.pose.position
        # The robot reports its own position (the paper's GPS coordinates) as it learns it.
        self.pub_position.publish(
            messages.point_stamped(messages.seconds(msg.header.stamp), "map", (p.x, p.y, p.z))
        )

    def _on_tf(self, msg: Any, info: Received) -> None:
        for tr in msg.transforms:
            if tr.header.frame_id == f"{self.ns[1:]}/base_link" and tr.child_frame_id.endswith(
                "/lidar"
            ):
                t, q = tr.transform.translation, tr.transform.rotation
                with self._pose_arrived:
                    self._lidar = (np.array([t.x, t.y, t.z]), messages.quat_wxyz(q))
                    self._pose_arrived.notify_all()

    def _on_battery(self, msg: Any, info: Received) -> None:
        exhausted = msg.power_supply_status == msg.POWER_SUPPLY_STATUS_NOT_CHARGING
        stamp = messages.stamp_ns(msg.header.stamp)
        with self._pose_arrived:
            self._battery[stamp] = (float(msg.charge), exhausted)
            for old in [s for s in self._battery if s < stamp - 5_000_000_000]:
                del self._battery[old]
            self._pose_arrived.notify_all()

    def _on_trajectories(self, msg: Any, info: Received) -> None:
        pts = messages.path_points(msg)
        with self._lock:
            rasterize_points(pts, self.grid, self.trajectories)
            self.stats["trajectory_messages"] += 1
            self.stats["points_received"] += len(pts)

    def _on_scan(self, msg: Any, info: Received) -> None:
        if info.latency_ns is not None:
            self._scan_latency.append(info.latency_ns)
        self._scans.put(msg)

    # ------------------------------------------------------------------ setup
    def _setup(self) -> None:
        """Wait for the bridge's config, then build the world model, predictor and planner."""
        from predictor import registry
        from testbed.app.trial import TrialConfig, make_planner
        from testbed.world.mapping import RobotMap
        from testbed.world.terrain import generate_terrain

        if not self._got_config.wait(self.stack.config_timeout):
            raise ConfigError(
                f"no bridge config on {CONFIG_TOPIC} within {self.stack.config_timeout:g} s "
                f"(connected to {list(self.ctx.net.connect)}); start `fourcnet serve` first or "
                "pass --connect"
            )
        assert self._config is not None
        data = merge(self._config["config"], self.overrides)
        self.cfg = cfg = from_dict(TrialConfig, data)
        if self.stack.robot_id >= cfg.robots:
            raise ConfigError(
                f"--id {self.stack.robot_id}: the bridge serves {cfg.robots} robots (ids 0 to "
                f"{cfg.robots - 1})"
            )
        self.dt = float(self._config["dt"])
        self.t0_ns = int(round(float(self._config["start_time"]) * 1e9))
        self.plan_every = max(1, int(round(cfg.plan_period / self.dt)))
        self.grid = generate_terrain(cfg.terrain, cfg.seed).grid
        self.map = RobotMap(self.grid, cfg.sim.mapping)
        ss = np.random.SeedSequence([cfg.seed, 0xB41D6E, self.stack.robot_id])
        self.map_rng = np.random.default_rng(ss)
        self.trajectories = np.zeros(self.grid.shape, dtype=np.float32)
        self.predictor = registry.make(
            cfg.predictor, self.grid, resolution=self.grid.resolution, seed=cfg.seed
        )
        self.policy = make_planner(cfg, self.grid.resolution, self.stack.robot_id)
        self.external = callable(getattr(self.policy, "set_goal", None))
        mode = self.stack.plan_mode
        self.sync_planning = mode == "sync" or (mode == "auto" and self._config.get("lockstep"))
        self.angles = cfg.sim.world.lidar.angles
        self._warm_up()
        node, qos = self.node, QOS_DEFAULT
        node.subscription(
            "/clock", {messages.CLOCK: self._on_clock}, keys.QoS("best_effort", depth=1)
        )
        self.pub_position = node.publisher("position", messages.POINT, qos)
        # One subscription for the tick's messages, so they are handled in the order the
        # bridge sent them: odom, tf, battery, trajectories, then the scan.
        node.ordered_subscription(
            {
                "odom": {messages.ODOM: self._on_odom},
                "tf": {messages.TF: self._on_tf},
                "battery": {messages.BATTERY: self._on_battery},
                "received_trajectories": {messages.PATH: self._on_trajectories},
                "scan": {messages.SCAN: self._on_scan},
            },
            {"tf": keys.QoS(depth=100), "scan": keys.QoS(depth=5)},
        )
        if self.stack.map_rate > 0:
            for topic, rtype in MAP_TOPICS.items():
                self.map_pubs[topic] = node.publisher(topic, rtype, QOS_MAP)
                self._map_next[topic] = -np.inf
                self._map_matched[topic] = False
        if self.external:
            self.pub_goal_status = node.publisher("goal_status", messages.STRING, qos)
            node.subscription("goal_pose", {messages.POSE: self._on_goal}, qos)
        # Declared last: the bridge takes this publisher's token as "the stack is ready".
        ctype = messages.TWIST_STAMPED if self.stack.stamped else messages.TWIST
        self.pub_cmd = node.publisher("cmd_vel", ctype, qos)

    # ------------------------------------------------------------------ the loop
    def run(self) -> dict[str, Any]:
        """Drive the robot until the bridge goes away; return the stack's summary."""
        try:
            self._setup()
            next_plan = 0
            while True:
                try:
                    msg = self._scans.get(timeout=0.1)
                except queue.Empty:
                    if self._server_gone.is_set():
                        break
                    continue
                stamp = messages.stamp_ns(msg.header.stamp)
                tick = int(round((stamp - self.t0_ns) * 1e-9 / self.dt))
                frame = self._frame(msg, stamp)
                if frame is None:
                    continue
                self.stats["scans"] += 1
                tilt = self._tilt(stamp)
                if self.stats["tipped_at"] is None and tilt > self.cfg.sim.tip_angle:
                    # As the testbed's own mapper does: a rolled-over robot's LiDAR no longer
                    # scans the plane it maps, so its map stays as it was when it fell.
                    self.stats["tipped_at"] = (stamp - self.t0_ns) * 1e-9
                if self.stats["tipped_at"] is None:
                    self.map.integrate(frame, self.map_rng)
                if not self._scans.empty():  # behind: map every scan, answer only the newest
                    self.stats["scans_skipped"] += 1
                    continue
                t0 = time.perf_counter()
                odom = self._odom_at(stamp)
                pose = self._pose(odom)
                left = self._energy_at(stamp)
                t = messages.seconds(msg.header.stamp)
                if self.external:
                    self._take_goals(left)
                due = tick >= next_plan
                if due:
                    next_plan = (tick // self.plan_every + 1) * self.plan_every
                # A new goal is planned at once (when no draft is still planning).
                if due or (self._plan_now and (self.sync_planning or self._planning is None)):
                    self._plan_now = False
                    self._start_plan(pose, left, t)
                if self._planning is not None and self._planning.done():
                    self.policy = self._planning.result()  # re-raises a planner error
                    self._planning = None
                    if self.external:
                        self._sync_goal()
                points, mates = frame.control_points(self.cfg.planning.navigation.teammate_body)
                v, w = self.policy.control(pose, points, self.dt, teammate_xy=mates, tilt=tilt)
                if self.stack.stamped:
                    self.pub_cmd.publish(
                        messages.twist_stamped(t, f"{self.ns[1:]}/base_link", v, w)
                    )
                else:
                    self.pub_cmd.publish(messages.twist(v, w))
                self._cmd_compute.append(time.perf_counter() - t0)
                if self.external:
                    self._goal_events(t, left, pose)
                if self.map_pubs:
                    self._publish_maps(t)
            return self.summary()
        finally:
            self._pool.shutdown(wait=True, cancel_futures=True)
            self.ctx.close()

    def _odom_at(self, stamp: int) -> Any:
        with self._pose_arrived:
            return self._odom.get(stamp)

    def _tilt(self, stamp: int) -> float:
        """Return the body's tilt (rad) in the odom of ``stamp`` (it arrived: see `_frame`)."""
        return tilt_of(messages.quat_wxyz(self._odom_at(stamp).pose.pose.orientation))

    def _energy_at(self, stamp: int) -> float | None:
        """Return the budget left at ``stamp`` (battery charge), waiting a moment for it."""
        with self._pose_arrived:
            self._pose_arrived.wait_for(lambda: stamp in self._battery, timeout=0.5)
            got = self._battery.get(stamp)
            if got is None and self._battery:
                got = self._battery[max(self._battery)]
        return None if got is None else got[0]

    def _frame(self, msg: Any, stamp: int) -> ScanFrame | None:
        """Return the scan's frame, or None when its pose (odom, tf) did not arrive.

        The bridge sends a tick's odom and tf before its scan, but Zenoh may run the
        callbacks of different subscriptions on different threads, so wait a moment."""
        with self._pose_arrived:
            self._pose_arrived.wait_for(
                lambda: stamp in self._odom and self._lidar is not None, timeout=0.5
            )
            odom = self._odom.get(stamp)
        if odom is None or self._lidar is None:
            self.stats["scans_without_pose"] += 1
            return None
        angles = beam_angles(msg, self.angles)
        return scan_frame(msg, odom, self._lidar[0], self._lidar[1], angles)

    def _pose(self, odom: Any) -> tuple[float, float, float]:
        p = odom.pose.pose
        yaw = messages.quat_yaw(messages.quat_wxyz(p.orientation))
        return (p.position.x, p.position.y, yaw)

    def _warm_up(self) -> None:
        """Run one throwaway planning cycle, so first-call costs (imports, caches) are paid
        before the stack tells the bridge it is ready rather than on its first ticks."""
        h, w = self.grid.shape
        centre = (
            self.grid.origin[0] + w * self.grid.resolution / 2,
            self.grid.origin[1] + h * self.grid.resolution / 2,
            0.0,
        )
        obs = np.zeros((1, h, w), np.float32)
        mask = np.zeros((1, h, w), bool)
        mask[0, h // 2 - 5 : h // 2 + 5, w // 2 - 5 : w // 2 + 5] = True
        policy = self._plan(
            copy.deepcopy(self.policy), obs, mask, self.trajectories.copy(), centre, None
        )
        policy.control(centre, np.zeros((0, 2)), self.dt)
        self.stats["plans"] = 0
        self._belief = None
        self._plan_time.clear()

    def _start_plan(
        self, pose: tuple[float, float, float], energy_left: float | None, stamp: float
    ) -> None:
        """Plan now (synchronous) or hand a snapshot to the planning thread (asynchronous);
        a cycle due while the previous one still runs is skipped. ``stamp`` (s) is the
        scan's: the time of the map the plan reads."""
        if not self.sync_planning and self._planning is not None:
            self.stats["plans_skipped"] += 1
            return
        obs = self.map.image()[None]
        mask = self.map.observed[None].copy()
        with self._lock:
            traj = self.trajectories.copy()
        if self.sync_planning:
            self._plan(self.policy, obs, mask, traj, pose, energy_left, stamp)
        else:
            # The draft is planned on the side while control follows the held path; its
            # control state (stuck timer, band) resumes from the snapshot when swapped in.
            draft = copy.deepcopy(self.policy)
            self._planning = self._pool.submit(
                self._plan, draft, obs, mask, traj, pose, energy_left, stamp
            )

    def _plan(
        self,
        policy: Any,
        obs: np.ndarray,
        mask: np.ndarray,
        traj: np.ndarray,
        pose: tuple[float, float, float],
        energy_left: float | None,
        stamp: float | None = None,
    ) -> Any:
        """Return ``policy`` after one planning cycle on this robot's map and trajectories;
        the belief is kept for the map topics unless ``stamp`` is None (a warm-up)."""
        from planner.belief import belief_from

        t0 = time.perf_counter()
        pred = self.predictor.predict(obs, mask, traj[None])
        belief = belief_from(pred, 0, self.grid, mask[0], traj)
        if stamp is not None:
            with self._lock:
                self._belief = (stamp, belief)
        policy.plan(belief, pose, energy_left)
        self.stats["plans"] += 1
        self._plan_time.append(time.perf_counter() - t0)
        return policy

    def summary(self) -> dict[str, Any]:
        """Return what this stack saw and did."""
        return {
            "robot": f"robot{self.stack.robot_id}",
            "coverage": 100 * self.map.coverage() if hasattr(self, "map") else None,
            "done": bool(self.policy.done) if hasattr(self, "policy") else None,
            **self.stats,
            "scan_latency_ms": percentiles(self._scan_latency, 1e-6),
            "scan_to_cmd_ms": percentiles(self._cmd_compute, 1e3),
            "plan_ms": percentiles(self._plan_time, 1e3),
            "planning": "sync" if getattr(self, "sync_planning", True) else "async",
            "rejected": {k: dict(v) for k, v in self.ctx.rejected.counts.items()},
            "maps_published": {k: v for k, v in self.maps_published.items() if v},
            # Stamp (sim s) and cell counts of the last /robotK/map sent (None: none sent).
            "last_map": self.last_map,
            "goals": (
                {k: v for k, v in self.policy.stats().items() if k.startswith("goals_")}
                if self.external
                else None
            ),
        }

    # ------------------------------------------------------------------ maps
    def _publish_maps(self, t: float) -> None:
        """Publish each map topic that a subscriber matches and that is due (every
        1 / map_rate simulated seconds, and at once for a subscriber that just appeared)."""
        due = []
        for topic, pub in self.map_pubs.items():
            matched = pub.matched
            if matched and (t >= self._map_next[topic] or not self._map_matched[topic]):
                due.append(topic)
            self._map_matched[topic] = matched
        if not due:
            return
        with self._lock:
            planned = self._belief
        m = self.map
        observed = m.observed
        obstacles = m.obstacles & observed
        res, origin = self.grid.resolution, self.grid.origin
        for topic in due:
            if topic == "map":
                cells = messages.occupancy(observed, obstacles)
                msg = messages.occupancy_grid(t, MAP_FRAME, cells, res, origin)
                self.last_map = {
                    "stamp": t - self.t0_ns * 1e-9,
                    "free": int((cells == 0).sum()),
                    "obstacle": int((cells == 100).sum()),
                    "unknown": int((cells == -1).sum()),
                }
            elif planned is None:
                continue  # no prediction yet: the first planning cycle brings one
            elif topic == "predicted_map":
                stamp, belief = planned
                cells = messages.occupancy(None, belief.obstacles)
                msg = messages.occupancy_grid(stamp, MAP_FRAME, cells, res, origin)
            elif topic == "confidence":
                stamp, belief = planned
                cells = confidence_cells(belief)
                msg = messages.occupancy_grid(stamp, MAP_FRAME, cells, res, origin)
            else:
                msg = messages.grid_map(t, MAP_FRAME, self._layers(planned[1]), res, origin)
            self.map_pubs[topic].publish(msg)
            self.maps_published[topic] += 1
            self._map_next[topic] = t + 1.0 / self.stack.map_rate - 1e-6

    def _layers(self, belief: Any) -> dict[str, np.ndarray]:
        """Return the GridMap layers (`GRID_MAP_LAYERS`, float32 [H, W], NaN = no value)."""
        m = self.map
        nan = np.float32(np.nan)
        seen = m.observed
        elevation = np.where(m.obstacles, np.float32(OBSTACLE_HEIGHT), m.heights)
        conf = belief.confidence
        if conf is None:
            confidence = np.where(belief.observed, np.float32(1.0), nan)
        else:
            confidence = np.asarray(conf, dtype=np.float32)
        return {
            "elevation": np.where(seen, elevation, nan),
            "observed": np.where(seen, m.image(), nan),
            "predicted": np.asarray(belief.image, dtype=np.float32),
            "confidence": confidence,
        }

    # ------------------------------------------------------------------ goals
    def _on_goal(self, msg: Any, info: Received) -> None:
        """Queue a goal_pose for the control loop; reject (publish, count) a bad one."""
        p = msg.pose.position
        frame = msg.header.frame_id
        frames = (MAP_FRAME, f"{self.ns[1:]}/odom")
        xy = (float(p.x), float(p.y))
        if frame not in frames:
            why = f"frame {frame!r}: goals are in {frames[0]!r} (or {frames[1]!r}, the same)"
        elif not all(np.isfinite(xy)):
            why = f"non-finite position ({xy[0]}, {xy[1]})"
        else:
            self._incoming_goals.put(xy)
            return
        self._status(None, xy, "rejected", why, messages.seconds(msg.header.stamp))
        raise messages.MessageError(f"goal_pose rejected: {why}")

    def _take_goals(self, energy_left: float | None) -> None:
        """Hand the goals that arrived to the planner (the newest replaces the others)."""
        while True:
            try:
                xy = self._incoming_goals.get_nowait()
            except queue.Empty:
                return
            self._goal_ids += 1
            gid = self._goal_ids
            self._goal = (gid, xy)
            self._goal_energy[gid] = energy_left
            self.policy.set_goal(xy, gid)
            self._plan_now = True

    def _sync_goal(self) -> None:
        """Make a swapped-in draft (planned on a snapshot) drive to the latest goal, or to
        none when that goal ended while the draft planned."""
        held = self.policy.goal_id
        if self._goal is not None and self._goal[0] not in self._goals_ended:
            if held != self._goal[0]:
                self.policy.set_goal(self._goal[1], self._goal[0])
                self._plan_now = True
        elif held is not None and held in self._goals_ended:
            self.policy.cancel()

    def _goal_events(self, t: float, energy_left: float | None, pose: Any) -> None:
        """Publish the planner's new goal events once each (a draft repeats a snapshot's)."""
        for ev in self.policy.pop_events():
            if ev.goal_id in self._goals_ended:
                continue
            if ev.status == "active":
                if ev.goal_id in self._goals_announced:
                    continue
                self._goals_announced.add(ev.goal_id)
            else:
                self._goals_ended.add(ev.goal_id)
            at = self._goal_energy.get(ev.goal_id)
            spent = None if at is None or energy_left is None else at - energy_left
            gap = float(np.hypot(pose[0] - ev.xy[0], pose[1] - ev.xy[1]))
            self._status(ev.goal_id, ev.xy, ev.status, ev.detail, t, spent, gap)

    def _status(
        self,
        goal_id: int | None,
        xy: tuple[float, float],
        status: str,
        detail: str,
        t: float,
        energy: float | None = None,
        distance: float | None = None,
    ) -> None:
        """Publish one goal_status (JSON in a std_msgs/String, `docs/bridge.md`)."""
        finite = lambda v: float(v) if v is not None and np.isfinite(v) else None  # noqa: E731
        record = {
            "id": goal_id,
            "status": status,
            "x": finite(xy[0]),
            "y": finite(xy[1]),
            "stamp": t,
            "energy_spent": finite(energy),
            "distance": finite(distance),
            "detail": detail,
        }
        self.goal_log.append(record)
        self.pub_goal_status.publish(messages.string(json.dumps(record)))
        if status != "active":
            log.info("robot%d goal %s %s %s", self.stack.robot_id, goal_id, status, detail)


def confidence_cells(belief: Any) -> np.ndarray:
    """Return the int8 confidence grid of a belief: 0-100 (rounded percent); without a
    confidence, 100 on observed cells and -1 (unknown) elsewhere."""
    if belief.confidence is None:
        return np.where(np.asarray(belief.observed, dtype=bool), 100, -1).astype(np.int8)
    c = np.clip(np.asarray(belief.confidence, dtype=np.float64), 0.0, 1.0)
    return np.rint(100 * c).astype(np.int8)
