"""CDR of every message type the bridge publishes or accepts, byte for byte against an
independent encoder (mcap-ros2-support's) fed the field values the ROS 2 definitions call
for, and round-tripped through rosbags."""

from __future__ import annotations

import math

import numpy as np
import pytest
from mcap_ros2._dynamic import generate_dynamic, serialize_dynamic

from testbed.app.bridge import messages as M
from testbed.world.lidar import LaserScan


def _stamp(t: float) -> dict:
    ns = round(t * 1e9)
    return {"sec": ns // 10**9, "nanosec": ns % 10**9}


def _header(t: float, frame: str) -> dict:
    return {"stamp": _stamp(t), "frame_id": frame}


def _vec(x: float, y: float, z: float) -> dict:
    return {"x": x, "y": y, "z": z}


def _quat(w: float, x: float, y: float, z: float) -> dict:
    return {"x": x, "y": y, "z": z, "w": w}


def _independent(ros_type: str, fields: dict) -> bytes:
    return serialize_dynamic(ros_type, M.msgdef(ros_type))[ros_type](fields)


T = 12.3456789
Q = np.array([0.9, 0.1, -0.2, 0.3844])
Q = Q / np.linalg.norm(Q)
POS = np.array([1.25, -3.5, 0.125])


def _cases() -> list[tuple[str, object, dict]]:
    scan = LaserScan(
        stamp=T,
        frame_id="robot0/lidar",
        angle_min=0.0,
        angle_max=float(2 * np.pi * 3 / 4),
        angle_increment=float(np.pi / 2),
        time_increment=0.0,
        scan_time=0.1,
        range_min=0.05,
        range_max=1.5,
        ranges=np.array([0.5, np.inf, 1.25, np.inf], dtype=np.float32),
    )
    kinds = np.array([2, 0, 1, 0], dtype=np.int8)
    w, x, y, z = (float(v) for v in Q)
    datum = M.Datum(43.0, -79.0, 100.0)
    lat, lon, alt = datum.to_geodetic(POS)
    nan = float("nan")
    pts = np.array([[1.0, 2.0], [1.5, 2.25]])
    return [
        (M.CLOCK, M.clock(T), {"clock": _stamp(T)}),
        (
            M.SCAN,
            M.laser_scan(scan, kinds),
            {
                "header": _header(T, "robot0/lidar"),
                "angle_min": 0.0,
                "angle_max": float(np.float32(2 * np.pi * 3 / 4)),
                "angle_increment": float(np.float32(np.pi / 2)),
                "time_increment": 0.0,
                "scan_time": float(np.float32(0.1)),
                "range_min": float(np.float32(0.05)),
                "range_max": 1.5,
                "ranges": [0.5, math.inf, 1.25, math.inf],
                "intensities": [2.0, 0.0, 1.0, 0.0],
            },
        ),
        (
            M.ODOM,
            M.odometry(T, "robot0/odom", "robot0/base_link", POS, Q, [0.4, 0, 0], [0, 0, 0.2]),
            {
                "header": _header(T, "robot0/odom"),
                "child_frame_id": "robot0/base_link",
                "pose": {
                    "pose": {"position": _vec(*POS), "orientation": _quat(w, x, y, z)},
                    "covariance": [0.0] * 36,
                },
                "twist": {
                    "twist": {"linear": _vec(0.4, 0, 0), "angular": _vec(0, 0, 0.2)},
                    "covariance": [0.0] * 36,
                },
            },
        ),
        (
            M.GPS,
            M.navsatfix(T, "robot0/base_link", POS, datum, 0.5),
            {
                "header": _header(T, "robot0/base_link"),
                "status": {"status": 0, "service": 1},
                "latitude": lat,
                "longitude": lon,
                "altitude": alt,
                "position_covariance": [0.25, 0, 0, 0, 0.25, 0, 0, 0, 0.25],
                "position_covariance_type": 2,
            },
        ),
        (
            M.BATTERY,
            M.battery(T, "robot0/base_link", 7.5, 10.0, False),
            {
                "header": _header(T, "robot0/base_link"),
                "voltage": nan,
                "temperature": nan,
                "current": nan,
                "charge": 7.5,
                "capacity": 10.0,
                "design_capacity": 10.0,
                "percentage": 0.75,
                "power_supply_status": 2,
                "power_supply_health": 1,
                "power_supply_technology": 0,
                "present": True,
                "cell_voltage": [],
                "cell_temperature": [],
                "location": "",
                "serial_number": "",
            },
        ),
        (
            M.TF,
            M.tf_message(
                [
                    M.transform(T, "robot0/odom", "robot0/base_link", POS, Q),
                    M.transform(T, "robot0/base_link", "robot0/lidar", [0, 0, 0.382], [1, 0, 0, 0]),
                ]
            ),
            {
                "transforms": [
                    {
                        "header": _header(T, "robot0/odom"),
                        "child_frame_id": "robot0/base_link",
                        "transform": {"translation": _vec(*POS), "rotation": _quat(w, x, y, z)},
                    },
                    {
                        "header": _header(T, "robot0/base_link"),
                        "child_frame_id": "robot0/lidar",
                        "transform": {
                            "translation": _vec(0, 0, 0.382),
                            "rotation": _quat(1, 0, 0, 0),
                        },
                    },
                ]
            },
        ),
        (
            M.PATH,
            M.path(T, "map", pts),
            {
                "header": _header(T, "map"),
                "poses": [
                    {
                        "header": _header(T, "map"),
                        "pose": {"position": _vec(px, py, 0.0), "orientation": _quat(1, 0, 0, 0)},
                    }
                    for px, py in pts
                ],
            },
        ),
        (
            M.POINT,
            M.point_stamped(T, "map", POS),
            {"header": _header(T, "map"), "point": _vec(*POS)},
        ),
        (
            M.TWIST,
            M.twist(0.6, -0.4),
            {"linear": _vec(0.6, 0, 0), "angular": _vec(0, 0, -0.4)},
        ),
        (
            M.TWIST_STAMPED,
            M.twist_stamped(T, "robot0/base_link", 0.6, -0.4),
            {
                "header": _header(T, "robot0/base_link"),
                "twist": {"linear": _vec(0.6, 0, 0), "angular": _vec(0, 0, -0.4)},
            },
        ),
        (M.STRING, M.string('{"a": 1}'), {"data": '{"a": 1}'}),
    ]


@pytest.mark.parametrize("case", _cases(), ids=lambda c: c[0])
def test_cdr_byte_for_byte(case: tuple[str, object, dict]) -> None:
    ros_type, msg, fields = case
    ours = M.encode(msg)
    assert ours[:4] == b"\x00\x01\x00\x00"  # CDR little endian encapsulation
    assert ours == _independent(ros_type, fields)
    # rosbags reads it back into the same message and writes the same bytes again.
    again = M.encode(M.decode(ours, ros_type))
    assert again == ours
    decoded = generate_dynamic(ros_type, M.msgdef(ros_type))[ros_type](ours)
    assert decoded is not None


def test_types_covered() -> None:
    assert {c[0] for c in _cases()} == set(M.ALL_TYPES)


def test_decoded_values() -> None:
    cases = {c[0]: c for c in _cases()}
    scan = M.decode(M.encode(cases[M.SCAN][1]), M.SCAN)
    assert scan.ranges.dtype == np.float32 and np.isinf(scan.ranges[1])  # REP 117
    assert scan.header.frame_id == "robot0/lidar"
    assert M.seconds(scan.header.stamp) == pytest.approx(T, abs=1e-9)
    odom = M.decode(M.encode(cases[M.ODOM][1]), M.ODOM)
    np.testing.assert_array_equal(M.quat_wxyz(odom.pose.pose.orientation), Q)
    assert M.command(M.decode(M.encode(cases[M.TWIST_STAMPED][1]), M.TWIST_STAMPED)) == (
        0.6,
        -0.4,
    )
    with pytest.raises(M.MessageError, match="non-finite"):
        M.command(M.twist(float("nan"), 0.0))
    with pytest.raises(M.MessageError, match="not a valid geometry_msgs/msg/Twist"):
        M.decode(b"\x00\x01\x00\x00" + b"\x00" * 10, M.TWIST)


def test_time_rounding() -> None:
    assert (M.to_time(0.1).sec, M.to_time(0.1).nanosec) == (0, 100_000_000)
    assert (M.to_time(1.9999999999).sec, M.to_time(1.9999999999).nanosec) == (2, 0)
    assert M.stamp_ns(M.to_time(3.25)) == 3_250_000_000


def test_datum_round_trip() -> None:
    d = M.Datum(43.6629, -79.3957, 100.0)
    assert d.to_geodetic(np.zeros(3)) == (43.6629, -79.3957, 100.0)
    lat, lon, alt = d.to_geodetic(np.array([30.0, -40.0, 0.25]))
    np.testing.assert_allclose(d.to_local(lat, lon, alt), [30.0, -40.0, 0.25], atol=1e-9)
    # 1 m north is 1 / (meridian radius) rad: about 9.0e-6 degrees at 43.7 N.
    lat1, _, _ = d.to_geodetic(np.array([0.0, 1.0, 0.0]))
    assert (lat1 - 43.6629) * 111_120 == pytest.approx(1.0, rel=0.01)


def test_stack_rebuilds_scans_and_maps_bit_for_bit() -> None:
    """The external stack's ScanFrame from (scan, odom, tf) equals the simulator's, so its
    map from received messages equals the in-process map exactly."""
    from testbed.app.bridge.robot import beam_angles, scan_frame
    from testbed.app.bridge.server import build_world
    from testbed.app.worlds import trial_config
    from testbed.world.mapping import RobotMap
    from testbed.world.sim import TeamSim

    cfg = trial_config({"terrain": {"size": [6, 6], "obstacles": {"fraction": 0.03}}, "robots": 1})
    terrain, starts, budget = build_world(cfg)
    sim = TeamSim(terrain, starts, cfg.sim, [budget], cfg.seed)
    try:
        w = sim.world
        body = w.physics.bind(w.robots[0].base)
        site = w.physics.bind(w.robots[0].lidar_site)
        lidar = (np.array(site.pos, float), np.array(site.quat, float))
        stack_map = RobotMap(terrain.grid, cfg.sim.mapping)
        for k in range(26):
            if k:  # k = 0 is the scan TeamSim casts (and maps) when it is built
                sim.tick(np.array([[0.5, 0.6 if k < 12 else -0.4]]))
            odom = M.decode(
                M.encode(
                    M.odometry(sim.time, "o", "b", body.xpos, body.xquat, np.zeros(3), np.zeros(3))
                ),
                M.ODOM,
            )
            ref = sim.scans[0]
            scan = M.decode(M.encode(M.laser_scan(ref.scan, ref.hit_kind)), M.SCAN)
            frame = scan_frame(scan, odom, *lidar, beam_angles(scan, cfg.sim.world.lidar.angles))
            np.testing.assert_array_equal(frame.origin, ref.origin)
            np.testing.assert_array_equal(frame.directions, ref.directions)
            np.testing.assert_array_equal(frame.hit_kind, ref.hit_kind)
            np.testing.assert_array_equal(frame.scan.ranges, ref.scan.ranges)
            stack_map.integrate(frame)
        np.testing.assert_array_equal(stack_map.observed, sim.maps[0].observed)
        np.testing.assert_array_equal(stack_map.obstacles, sim.maps[0].obstacles)
        points, mates = frame.control_points(0.0)
        assert len(points) == int(np.isin(ref.hit_kind, (2, 3)).sum()) and mates is None
        points, mates = frame.control_points(0.3)  # teammates apart, for their bodies
        assert len(points) == int((ref.hit_kind == 2).sum())
        assert len(mates) == int((ref.hit_kind == 3).sum())
        # Without return classes (a hardware scan) every return counts as an obstacle.
        scan.intensities = np.zeros(0, np.float32)
        bare = scan_frame(scan, odom, *lidar, beam_angles(scan, cfg.sim.world.lidar.angles))
        assert (bare.hit_kind == 2).sum() == np.isfinite(ref.scan.ranges).sum()
    finally:
        sim.close()
