"""Maps out and goals in: a robot stack's maps reach an outside Zenoh subscriber, latched and
only while subscribed, and an outside publisher's goal poses drive the robot through the
testbed's navigation (``--planner external``).

The outside parties use plain Zenoh sessions and their own rosbags typestore (grid_map_msgs
registered here from the .msg text), not the bridge's code: what they decode is what any
rmw_zenoh node would. Server and stack run in threads of this process, in lockstep.
"""

from __future__ import annotations

import json
import math
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from testbed.app.bridge import keys, messages
from testbed.app.bridge.config import ServeConfig, StackConfig
from testbed.app.bridge.robot import RobotStack
from testbed.app.bridge.server import BridgeServer
from testbed.app.bridge.transport import Context, NetConfig, Node
from testbed.app.worlds import trial_config
from testbed.core.grid import inflate_obstacles
from testbed.world.terrain import generate_terrain
from tests.testbed.test_bridge_server import free_port

GRID_MAP_MSGS = {
    "grid_map_msgs/msg/GridMapInfo": (
        "float64 resolution\nfloat64 length_x\nfloat64 length_y\ngeometry_msgs/Pose pose\n"
    ),
    "grid_map_msgs/msg/GridMap": (
        "std_msgs/Header header\nGridMapInfo info\nstring[] layers\nstring[] basic_layers\n"
        "std_msgs/Float32MultiArray[] data\nuint16 outer_start_index\nuint16 inner_start_index\n"
    ),
}


def _store() -> Any:
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    for name, text in GRID_MAP_MSGS.items():
        store.register(get_types_from_msg(text, name))
    return store


STORE = _store()


def _trial(planner: str, max_time: float) -> Any:
    return trial_config(
        {
            "terrain": {"size": [6, 6], "obstacles": {"fraction": 0.05}},
            "robots": 1,
            "predictor": "npe",
            "planner": planner,
            "max_time": max_time,
            "budget_energy": 50.0,
            "record": False,
        }
    )


def _session(port: int) -> Any:
    """An outside party's plain Zenoh peer session connected to the bridge."""
    import zenoh

    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", '["tcp/127.0.0.1:0"]')
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return zenoh.open(conf)


def _ros_type(key: str) -> str:
    """Return pkg/msg/T of a data key's DDS type chunk, checking its type hash."""
    dds, thash = key.split("/")[-2:]
    pkg, kind, _, name = dds.split("::")
    ros_type = f"{pkg}/{kind}/{name[:-1]}"
    assert thash == STORE.hash_rihs01(ros_type), key
    return ros_type


class Bridge:
    """A server and one robot stack in threads, on a fresh port."""

    def __init__(self, planner: str, max_time: float, mcap: Path | None = None) -> None:
        self.port = free_port()
        self.cfg = _trial(planner, max_time)
        self.server = BridgeServer(
            self.cfg,
            ServeConfig(lockstep=True, wait_for_robots=30.0),
            NetConfig(listen=(f"tcp/127.0.0.1:{self.port}",)),
            mcap,
        )
        net = NetConfig(listen=("tcp/127.0.0.1:0",), connect=(f"tcp/127.0.0.1:{self.port}",))
        self.stack = RobotStack(StackConfig(robot_id=0, map_rate=1.0), net)
        self.results: dict[str, Any] = {}
        self.threads = [
            threading.Thread(target=self._run, args=(name, fn), daemon=True)
            for name, fn in (("server", self.server.run), ("stack", self.stack.run))
        ]
        for t in self.threads:
            t.start()

    def _run(self, name: str, fn: Any) -> None:
        self.results[name] = fn()

    def join(self) -> tuple[dict[str, Any], dict[str, Any]]:
        for t in self.threads:
            t.join(90)
            assert not t.is_alive(), "bridge did not finish"
        return self.results["server"], self.results["stack"]


def test_maps_reach_an_outside_subscriber_and_match_the_stacks_map() -> None:
    import zenoh.ext as zext

    bridge = Bridge("paper", max_time=12.0)
    outside = _session(bridge.port)
    got: dict[str, list[Any]] = {"map": [], "grid_map": []}

    def on_sample(sample: Any) -> None:
        key = str(sample.key_expr)
        topic = key.split("/")[2]
        got[topic].append(STORE.deserialize_cdr(sample.payload.to_bytes(), _ros_type(key)))

    history = zext.HistoryConfig(detect_late_publishers=True)
    subs = [
        zext.declare_advanced_subscriber(outside, f"0/robot0/{t}/*/*", on_sample, history=history)
        for t in got
    ]
    try:
        server, stack = bridge.join()
    finally:
        for s in subs:
            s.undeclare()
        outside.close()
    assert server["rejected"] == {} and stack["rejected"] == {}
    # Only what was subscribed is sent, about once a simulated second.
    assert set(stack["maps_published"]) == {"map", "grid_map"}
    assert 10 <= len(got["map"]) <= 13 and len(got["grid_map"]) >= 10
    last = got["map"][-1]
    cells = np.asarray(last.data, dtype=np.int8).reshape(last.info.height, last.info.width)
    summary_map = stack["last_map"]
    t0 = bridge.server._start_time
    assert last.header.stamp.sec + last.header.stamp.nanosec * 1e-9 - t0 == pytest.approx(
        summary_map["stamp"], abs=1e-6
    )
    for value, name in ((0, "free"), (100, "obstacle"), (-1, "unknown")):
        assert int((cells == value).sum()) == summary_map[name]
    # The cells are where the world's are: geometry and content against the ground truth.
    truth = generate_terrain(bridge.cfg.terrain, bridge.cfg.seed).grid
    assert last.header.frame_id == "map" and cells.shape == truth.shape
    assert last.info.resolution == pytest.approx(truth.resolution)
    assert (last.info.origin.position.x, last.info.origin.position.y) == pytest.approx(truth.origin)
    seen = cells >= 0
    assert 0.05 < seen.mean() <= stack["coverage"] / 100 + 1e-9
    obstacle = cells == 100
    # A LiDAR return lands in the cell behind the obstacle's surface, which the raster of
    # the obstacle (cells whose centre lies inside) may not hold: within two cells of it.
    near = inflate_obstacles(truth.obstacles, 2.0)
    assert obstacle.sum() > 5 and near[obstacle].all()
    assert (~truth.obstacles[cells == 0]).mean() > 0.95
    # The GridMap of the same tick carries the same observation (grid_map's layout: the
    # grid turned by 180 degrees, column-major), the prediction and the confidence.
    same = {m.header.stamp.sec * 10**9 + m.header.stamp.nanosec: m for m in got["grid_map"]}
    stamp = last.header.stamp.sec * 10**9 + last.header.stamp.nanosec
    gm = same[stamp]
    assert list(gm.layers) == ["elevation", "observed", "predicted", "confidence"]
    rows, cols = truth.shape
    assert gm.info.length_x == pytest.approx(cols * truth.resolution)
    assert gm.info.pose.position.x == pytest.approx(truth.origin[0] + gm.info.length_x / 2)
    layers = {}
    for name, arr in zip(gm.layers, gm.data, strict=True):
        assert [d.label for d in arr.layout.dim] == ["column_index", "row_index"]
        assert (arr.layout.dim[0].size, arr.layout.dim[1].size) == (rows, cols)
        layers[name] = np.asarray(arr.data).reshape(rows, cols)[::-1, ::-1]
    np.testing.assert_array_equal(np.isfinite(layers["observed"]), seen)
    np.testing.assert_array_equal(layers["observed"] > 0.8, obstacle)
    assert np.isfinite(layers["predicted"]).all()  # predicted everywhere
    elevation = layers["elevation"][seen & ~obstacle]
    np.testing.assert_allclose(elevation, truth.heights[seen & ~obstacle], atol=1e-6)


def test_a_late_subscriber_gets_the_latched_map_and_publishers_know_who_listens() -> None:
    import zenoh.ext as zext

    port = free_port()
    ctx = Context(NetConfig(listen=(f"tcp/127.0.0.1:{port}",)))
    pub = Node(ctx, "/robot0", "fourcnet_e").publisher(
        "map", messages.OCCUPANCY, keys.QoS(durability="transient_local", depth=1)
    )
    outside = _session(port)
    try:
        assert not pub.matched
        for k in (1, 2):
            cells = np.full((3, 4), k, np.int8)
            pub.publish(messages.occupancy_grid(float(k), "map", cells, 0.5, (0.0, 0.0)))
        got: list[Any] = []
        sub = zext.declare_advanced_subscriber(
            outside,
            "0/robot0/map/*/*",
            lambda s: got.append(
                STORE.deserialize_cdr(s.payload.to_bytes(), _ros_type(str(s.key_expr)))
            ),
            history=zext.HistoryConfig(detect_late_publishers=True),
        )
        deadline = time.monotonic() + 5
        while not (got and pub.matched) and time.monotonic() < deadline:
            time.sleep(0.05)
        assert [m.header.stamp.sec for m in got] == [2]  # the last one only, as latched
        sub.undeclare()
        deadline = time.monotonic() + 5
        while pub.matched and time.monotonic() < deadline:
            time.sleep(0.05)
        assert not pub.matched
    finally:
        outside.close()
        ctx.close()
    token = keys.Token.parse(pub.token.keyexpr())
    assert token.qos == keys.QoS(durability="transient_local", depth=1)
    assert pub.token.keyexpr().endswith("/:1:,1:,:,:,,")


def _goal_key(ros_type: str) -> str:
    name = ros_type.split("/")
    return f"0/robot0/goal_pose/{name[0]}::msg::dds_::{name[2]}_/{STORE.hash_rihs01(ros_type)}"


def _pose(frame: str, x: float, y: float) -> bytes:
    t = STORE.types
    stamp = t["builtin_interfaces/msg/Time"](sec=0, nanosec=0)
    msg = t["geometry_msgs/msg/PoseStamped"](
        header=t["std_msgs/msg/Header"](stamp=stamp, frame_id=frame),
        pose=t["geometry_msgs/msg/Pose"](
            position=t["geometry_msgs/msg/Point"](x=x, y=y, z=0.0),
            orientation=t["geometry_msgs/msg/Quaternion"](x=0.0, y=0.0, z=0.0, w=1.0),
        ),
    )
    return bytes(STORE.serialize_cdr(msg, "geometry_msgs/msg/PoseStamped"))


def _reachable_goal(cfg: Any, start: tuple[float, ...], distance: float) -> tuple[float, float]:
    """Return a free point `distance` m from the start, 0.6 m clear of every obstacle and
    the world's edge (ground truth)."""
    grid = generate_terrain(cfg.terrain, cfg.seed).grid
    clear = ~inflate_obstacles(grid.obstacles, 0.6 / grid.resolution)
    lo = np.asarray(grid.origin) + 0.6
    hi = np.asarray(grid.origin) + np.array(grid.shape[::-1]) * grid.resolution - 0.6
    for a in np.linspace(0.0, 2 * math.pi, 72, endpoint=False):
        xy = np.array(start[:2]) + distance * np.array([math.cos(a), math.sin(a)])
        if (xy > lo).all() and (xy < hi).all() and clear[tuple(grid.world_to_cell(xy))]:
            return float(xy[0]), float(xy[1])
    raise AssertionError("no free goal around the start")


def test_goal_poses_drive_the_robot_and_bad_ones_are_rejected(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    mcap = tmp_path / "goals.mcap"
    bridge = Bridge("external", max_time=120.0, mcap=mcap)
    outside = _session(bridge.port)
    statuses: list[dict[str, Any]] = []
    maps: list[Any] = []
    arrived = threading.Condition()

    def on_status(sample: Any) -> None:
        msg = STORE.deserialize_cdr(sample.payload.to_bytes(), _ros_type(str(sample.key_expr)))
        with arrived:
            statuses.append(json.loads(msg.data))
            arrived.notify_all()

    def on_map(sample: Any) -> None:
        maps.append(STORE.deserialize_cdr(sample.payload.to_bytes(), "nav_msgs/msg/OccupancyGrid"))

    def wait_for(status: str, goal: int | None, timeout: float = 30.0) -> dict[str, Any]:
        def found() -> dict[str, Any] | None:
            return next((s for s in statuses if s["status"] == status and s["id"] == goal), None)

        with arrived:
            arrived.wait_for(lambda: found() is not None, timeout)
        hit = found()
        assert hit is not None, (status, goal, statuses)
        return hit

    subs = [
        outside.declare_subscriber("0/robot0/goal_status/*/*", on_status),
        outside.declare_subscriber("0/robot0/map/*/*", on_map),
    ]
    pose_key = _goal_key("geometry_msgs/msg/PoseStamped")
    goal_pub = outside.declare_publisher(pose_key)
    try:
        deadline = time.monotonic() + 60
        while not (maps and goal_pub.matching_status.matching) and time.monotonic() < deadline:
            time.sleep(0.05)
        start = bridge.server.starts[0]
        goal = _reachable_goal(bridge.cfg, start, 1.5)
        goal_pub.put(_pose("map", *goal))
        wait_for("active", 1)
        reached = wait_for("reached", 1, timeout=60)
        # A goal on an obstacle the robot has seen, and one outside the world.
        seen = maps[-1]
        cells = np.asarray(seen.data, dtype=np.int8).reshape(seen.info.height, seen.info.width)
        r, c = np.argwhere(cells == 100)[0]
        res, o = seen.info.resolution, seen.info.origin.position
        goal_pub.put(_pose("map", o.x + (c + 0.5) * res, o.y + (r + 0.5) * res))
        on_obstacle = wait_for("unreachable", 2)
        goal_pub.put(_pose("robot0/odom", 40.0, -3.0))
        outside_world = wait_for("unreachable", 3)
        # Bad goals: NaN, a wrong frame, a wrong type.
        goal_pub.put(_pose("map", float("nan"), 1.0))
        goal_pub.put(_pose("base_link", 1.0, 1.0))
        string = STORE.types["std_msgs/msg/String"](data="go")
        outside.put(
            _goal_key("std_msgs/msg/String"),
            bytes(STORE.serialize_cdr(string, "std_msgs/msg/String")),
        )
        with arrived:
            arrived.wait_for(lambda: sum(s["status"] == "rejected" for s in statuses) == 2, 10)
        goal_pub.put(_pose("map", start[0], start[1]))  # back home: the stack still drives
        home = wait_for("reached", 4, timeout=60)
    finally:
        bridge.server.stop()
        server, stack = bridge.join()
        for s in subs:
            s.undeclare()
        goal_pub.undeclare()
        outside.close()
    tolerance = bridge.cfg.planning.navigation.goal_tolerance
    assert reached["distance"] <= tolerance and home["distance"] <= tolerance
    assert reached["energy_spent"] > 0 and (reached["x"], reached["y"]) == pytest.approx(goal)
    robot = server["robots"][0]
    assert robot["distance"] > 2.5 and robot["energy_used"] > reached["energy_spent"]
    assert "blocked" in on_obstacle["detail"] and outside_world["detail"] == "outside the map"
    rejected = [s for s in statuses if s["status"] == "rejected"]
    assert [s["id"] for s in rejected] == [None, None]
    assert "non-finite" in rejected[0]["detail"] and "frame 'base_link'" in rejected[1]["detail"]
    assert stack["rejected"] == {"/robot0/goal_pose": {"invalid": 2, "wrong_type": 1}}
    assert stack["goals"] == {
        "goals_received": 4,
        "goals_reached": 2,
        "goals_unreachable": 2,
        "goals_stuck": 0,
        "goals_replaced": 0,
        "goals_cancelled": 0,
        "goals_abandoned": 0,
    }
    # The recording holds the maps, the goals and their statuses, readable by mcap-ros2.
    decoded: dict[str, list[Any]] = {}
    with mcap.open("rb") as f:
        for _, channel, _, msg in make_reader(
            f, decoder_factories=[DecoderFactory()]
        ).iter_decoded_messages():
            decoded.setdefault(channel.topic, []).append(msg)
    for topic in ("map", "predicted_map", "confidence", "grid_map"):
        assert len(decoded[f"/robot0/{topic}"]) >= 3, topic
    assert list(decoded["/robot0/grid_map"][-1].layers) == [
        "elevation",
        "observed",
        "predicted",
        "confidence",
    ]
    recorded = [json.loads(m.data)["status"] for m in decoded["/robot0/goal_status"]]
    assert recorded == [s["status"] for s in statuses]
    assert len(decoded["/robot0/goal_pose"]) == 6  # the wrong type is not recorded


def test_map_and_goal_types_byte_for_byte_against_an_independent_encoder() -> None:
    from mcap_ros2._dynamic import serialize_dynamic

    def independent(ros_type: str, fields: dict) -> bytes:
        return serialize_dynamic(ros_type, messages.msgdef(ros_type))[ros_type](fields)

    stamp = {"sec": 12, "nanosec": 500_000_000}
    head = {"stamp": stamp, "frame_id": "map"}
    ident = {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0}
    cells = np.array([[-1, 0, 100], [0, 100, -1]], np.int8)
    occ = messages.occupancy_grid(12.5, "map", cells, 0.25, (-1.0, 2.0))
    occ_fields = {
        "header": head,
        "info": {
            "map_load_time": stamp,
            "resolution": 0.25,
            "width": 3,
            "height": 2,
            "origin": {"position": {"x": -1.0, "y": 2.0, "z": 0.0}, "orientation": ident},
        },
        "data": [-1, 0, 100, 0, 100, -1],
    }
    layer = np.array([[1.0, 2.0, 3.0], [4.0, np.nan, 6.0]], np.float32)
    gm = messages.grid_map(12.5, "map", {"elevation": layer}, 0.25, (-1.0, 2.0))
    gm_fields = {
        "header": head,
        "info": {
            "resolution": 0.25,
            "length_x": 0.75,
            "length_y": 0.5,
            "pose": {"position": {"x": -0.625, "y": 2.25, "z": 0.0}, "orientation": ident},
        },
        "layers": ["elevation"],
        "basic_layers": [],
        "data": [
            {
                "layout": {
                    "dim": [
                        {"label": "column_index", "size": 2, "stride": 6},
                        {"label": "row_index", "size": 3, "stride": 3},
                    ],
                    "data_offset": 0,
                },
                # Index (i, j) runs along -x, -y from the corner of largest x and y.
                "data": [6.0, float("nan"), 4.0, 3.0, 2.0, 1.0],
            }
        ],
        "outer_start_index": 0,
        "inner_start_index": 0,
    }
    pose = messages.pose_stamped(12.5, "map", 1.5, -2.0, math.pi / 2)
    pose_fields = {
        "header": head,
        "pose": {
            "position": {"x": 1.5, "y": -2.0, "z": 0.0},
            "orientation": {
                "x": 0.0,
                "y": 0.0,
                "z": math.sin(math.pi / 4),
                "w": math.cos(math.pi / 4),
            },
        },
    }
    for msg, fields in ((occ, occ_fields), (gm, gm_fields), (pose, pose_fields)):
        ours = messages.encode(msg)
        assert ours == independent(msg.__msgtype__, fields), msg.__msgtype__
        assert messages.encode(messages.decode(ours, msg.__msgtype__)) == ours
    back = messages.grid_map_layers(messages.decode(messages.encode(gm), messages.GRID_MAP))
    np.testing.assert_array_equal(back["elevation"], layer)
    np.testing.assert_array_equal(messages.occupancy_cells(occ), cells)
    for ros_type in messages.MAP_TYPES:  # our store's hashes equal an independent store's
        assert messages.type_hash(ros_type) == STORE.hash_rihs01(ros_type)
