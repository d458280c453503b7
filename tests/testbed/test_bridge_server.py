"""The bridge server over real Zenoh on loopback: watchdog, rejected payloads, reconnect and
the MCAP record, each against a scripted client in this process (one unique port per test)."""

from __future__ import annotations

import socket
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from testbed.app.bridge import keys, messages
from testbed.app.bridge.config import ServeConfig
from testbed.app.bridge.server import BridgeServer
from testbed.app.bridge.transport import Context, NetConfig, Node
from testbed.app.worlds import trial_config


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def tiny_trial(max_time: float) -> Any:
    return trial_config(
        {
            "terrain": {"size": [6, 6], "obstacles": {"fraction": 0.03}},
            "robots": 1,
            "predictor": "npe",
            "max_time": max_time,
            "budget_energy": 50.0,
            "record": False,
        }
    )


class Served:
    """A BridgeServer running in a thread; `result` holds its summary when it ends."""

    def __init__(self, max_time: float, mcap: Path | None = None, **serve: Any) -> None:
        self.port = free_port()
        net = NetConfig(listen=(f"tcp/127.0.0.1:{self.port}",))
        self.server = BridgeServer(
            tiny_trial(max_time), ServeConfig(wait_for_robots=20.0, **serve), net, mcap
        )
        self.result: dict[str, Any] | None = None
        self.thread = threading.Thread(target=self._run, daemon=True)
        self.thread.start()

    def _run(self) -> None:
        self.result = self.server.run()

    def join(self, timeout: float = 60.0) -> dict[str, Any]:
        self.thread.join(timeout)
        assert not self.thread.is_alive(), "bridge server did not finish"
        assert self.result is not None
        return self.result


class Client:
    """A scripted robot stack: answers every scan with a cmd_vel until told to stop."""

    def __init__(self, port: int, v: float = 0.4, until: float = 1e9) -> None:
        self.ctx = Context(
            NetConfig(listen=("tcp/127.0.0.1:0",), connect=(f"tcp/127.0.0.1:{port}",))
        )
        self.node = Node(self.ctx, "/robot0", "test_client")
        self.v, self.until = v, until
        self.poses: list[tuple[float, float, float]] = []
        self.before_first: list[Any] = []  # callables run on the first scan
        self.node.subscription("odom", {messages.ODOM: self._on_odom})
        self.node.subscription("scan", {messages.SCAN: self._on_scan})
        self.cmd = self.node.publisher("cmd_vel", messages.TWIST_STAMPED)
        self.scans = 0

    def _on_odom(self, msg: Any, info: Any) -> None:
        p = msg.pose.pose.position
        self.poses.append((messages.seconds(msg.header.stamp), p.x, p.y))

    def _on_scan(self, msg: Any, info: Any) -> None:
        self.scans += 1
        while self.before_first:
            self.before_first.pop(0)()
        t = messages.seconds(msg.header.stamp)
        if t < self.until:
            self.cmd.publish(messages.twist_stamped(t, "robot0/base_link", self.v, 0.2))

    def moved(self, t0: float, t1: float) -> float:
        """Return the distance (m) between the odom poses nearest t0 and t1 (sim s)."""
        arr = np.array(self.poses)
        a = arr[np.argmin(abs(arr[:, 0] - t0))]
        b = arr[np.argmin(abs(arr[:, 0] - t1))]
        return float(np.hypot(*(a[1:] - b[1:])))

    def close(self) -> None:
        self.ctx.close()


def test_watchdog_stops_a_silent_robot() -> None:
    served = Served(max_time=3.0, rate=10.0)
    t0 = served.server._start_time
    client = Client(served.port, v=0.5, until=t0 + 1.0)
    try:
        summary = served.join()
    finally:
        client.close()
    r = summary["robots"][0]
    assert r["watchdog_stops"] == 1
    gap = r["watchdog_gaps"][0]
    assert 0.5 < gap <= 0.6 + 1e-9  # silent for more than 0.5 s: stopped at the next tick
    assert client.moved(t0 + 0.2, t0 + 1.0) > 0.1
    assert client.moved(t0 + 2.0, t0 + 2.9) < 0.01  # stopped and stays stopped


def test_bad_payloads_are_counted_and_the_server_keeps_running() -> None:
    import zenoh

    # Real time (2 s of wall time): at 4x the run could end before the last bad payloads
    # arrived on a loaded machine (seen once in a fresh-clone `make test`).
    served = Served(max_time=2.0, rate=1.0)
    client = Client(served.port)
    z = client.ctx.session
    h = messages.type_hash

    def attack() -> None:
        twist = keys.topic_key(0, "/robot0/cmd_vel", messages.TWIST, h(messages.TWIST))
        stamped = keys.topic_key(
            0, "/robot0/cmd_vel", messages.TWIST_STAMPED, h(messages.TWIST_STAMPED)
        )
        string = keys.topic_key(0, "/robot0/cmd_vel", messages.STRING, h(messages.STRING))
        z.put(stamped, b"\x00\x01\x00\x00garbage")  # malformed
        z.put(twist, bytes(100_000), congestion_control=zenoh.CongestionControl.BLOCK)  # too big
        z.put(string, messages.encode(messages.string("forward!")))  # wrong type
        z.put(twist, messages.encode(messages.twist(float("nan"), 0.0)))  # invalid values
        z.put(twist, messages.encode(messages.twist(0.0, 0.0)), attachment=b"junk")

    client.before_first.append(attack)
    try:
        summary = served.join()
    finally:
        client.close()
    rejected = summary["rejected"]["/robot0/cmd_vel"]
    assert rejected == {
        "malformed": 1,
        "oversized": 1,
        "wrong_type": 1,
        "invalid": 1,
        "bad_attachment": 1,
    }
    assert summary["ticks"] == 20  # every tick ran
    assert summary["robots"][0]["distance"] > 0.1  # valid commands still drove it


def test_a_client_that_reconnects_resumes_control() -> None:
    # 2x real time: 2.5 s of wall time, so a loaded machine still reconnects mid-run.
    served = Served(max_time=5.0, rate=2.0)
    t0 = served.server._start_time
    first = Client(served.port, v=0.5)
    while not first.poses or first.poses[-1][0] < t0 + 1.0:
        time.sleep(0.01)
    first.close()  # the stack goes away mid-run
    second: Client | None = None
    try:
        while served.server.sim.time < t0 + 2.0:
            time.sleep(0.01)
        second = Client(served.port, v=0.5)
        summary = served.join()
    finally:
        if second is not None:
            second.close()
    r = summary["robots"][0]
    assert r["controller_connects"] == 2 and r["controller_disconnects"] >= 1
    assert r["watchdog_stops"] >= 1
    assert second.moved(t0 + 3.5, t0 + 4.9) > 0.2  # the new client drives it again


def test_mcap_records_what_crossed_the_wire(tmp_path: Path) -> None:
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    path = tmp_path / "run.mcap"
    served = Served(max_time=1.0, mcap=path, lockstep=True)
    client = Client(served.port, v=0.3)
    try:
        summary = served.join()
    finally:
        client.close()
    sim = served.server.sim
    counts: dict[str, int] = {}
    last: dict[str, Any] = {}
    with open(path, "rb") as f:
        reader = make_reader(f, decoder_factories=[DecoderFactory()])
        for schema, channel, _, ros_msg in reader.iter_decoded_messages():
            counts[channel.topic] = counts.get(channel.topic, 0) + 1
            last[channel.topic] = (schema.name, ros_msg)
    ticks = summary["ticks"]
    assert ticks == 10
    for topic in ("/clock", "/robot0/scan", "/robot0/odom", "/robot0/tf", "/robot0/gps"):
        assert counts[topic] == ticks + 1, topic
    assert counts["/robot0/battery"] == ticks + 1
    assert counts["/robot0/cmd_vel"] == summary["robots"][0]["commands"] >= ticks
    assert counts["/fourcnet/trial_config"] >= 1
    schema, odom = last["/robot0/odom"]
    assert schema == messages.ODOM
    pose = sim.world.pose(0)
    assert (odom.pose.pose.position.x, odom.pose.pose.position.y) == (pose[0], pose[1])
    assert odom.header.frame_id == "robot0/odom"
    assert odom.child_frame_id == "robot0/base_link"
    scan = last["/robot0/scan"][1]
    assert len(scan.ranges) == sim.cfg.world.lidar.beams and scan.range_max == pytest.approx(1.5)
    np.testing.assert_array_equal(np.array(scan.ranges, np.float32), sim.scans[0].scan.ranges)
    cmd = last["/robot0/cmd_vel"][1]
    assert cmd.twist.linear.x == pytest.approx(0.3) and cmd.twist.angular.z == pytest.approx(0.2)
    clock = last["/clock"][1].clock
    assert clock.sec + clock.nanosec * 1e-9 == pytest.approx(sim.time, abs=1e-9)
    batt = last["/robot0/battery"][1]
    assert batt.charge == pytest.approx(sim.energy[0].left, rel=1e-6)
    assert batt.capacity == pytest.approx(sim.energy[0].budget)


def test_loopback_by_default_and_config_errors_name_the_field() -> None:
    from testbed.app.bridge.config import StackConfig
    from testbed.core.config import ConfigError

    assert NetConfig().listen == ("tcp/127.0.0.1:7447",)
    with pytest.raises(ConfigError, match="not a loopback address.*--allow-remote"):
        NetConfig(listen=("tcp/0.0.0.0:7447",))
    assert NetConfig(listen=("tcp/0.0.0.0:7447",), allow_remote=True).allow_remote
    with pytest.raises(ConfigError, match="NetConfig.connect.*not a Zenoh endpoint"):
        NetConfig(connect=("127.0.0.1:7447",))
    with pytest.raises(ConfigError, match="ServeConfig.rate"):
        ServeConfig(rate=0.0)
    with pytest.raises(ConfigError, match="StackConfig.plan_mode"):
        StackConfig(plan_mode="later")
