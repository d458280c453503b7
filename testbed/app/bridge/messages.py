"""ROS 2 messages of the bridge: types, type hashes, CDR, and builders from simulator state.

Message definitions, CDR (de)serialisation and RIHS01 type hashes all come from `rosbags`'
offline ROS 2 Jazzy typestore, so the bytes are what a Jazzy node's typesupport produces
(the tests check them against an independent CDR encoder, mcap-ros2-support's, and the
hashes against the ones Jazzy's ``ros2 topic info -v`` prints). Builders take plain numbers
and arrays (SI units, world frame x east / y north / z up) and return rosbags messages.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cache
from typing import Any

import numpy as np

CLOCK = "rosgraph_msgs/msg/Clock"
SCAN = "sensor_msgs/msg/LaserScan"
ODOM = "nav_msgs/msg/Odometry"
GPS = "sensor_msgs/msg/NavSatFix"
BATTERY = "sensor_msgs/msg/BatteryState"
TF = "tf2_msgs/msg/TFMessage"
TWIST = "geometry_msgs/msg/Twist"
TWIST_STAMPED = "geometry_msgs/msg/TwistStamped"
PATH = "nav_msgs/msg/Path"
POINT = "geometry_msgs/msg/PointStamped"
STRING = "std_msgs/msg/String"
OCCUPANCY = "nav_msgs/msg/OccupancyGrid"
POSE = "geometry_msgs/msg/PoseStamped"
GRID_MAP = "grid_map_msgs/msg/GridMap"
GRID_MAP_INFO = "grid_map_msgs/msg/GridMapInfo"
ALL_TYPES = (CLOCK, SCAN, ODOM, GPS, BATTERY, TF, TWIST, TWIST_STAMPED, PATH, POINT, STRING)
MAP_TYPES = (OCCUPANCY, GRID_MAP, POSE)
"""The robot stack's map outputs and its goal input (`testbed.app.bridge.robot`)."""

# grid_map_msgs (ANYbotics/grid_map, its ROS 2 Jazzy release 2.2): not in rosbags' store, so
# registered from their .msg text (comments dropped: they do not enter the type hash).
GRID_MAP_MSGS = {
    GRID_MAP_INFO: (
        "float64 resolution\nfloat64 length_x\nfloat64 length_y\ngeometry_msgs/Pose pose\n"
    ),
    GRID_MAP: (
        "std_msgs/Header header\nGridMapInfo info\nstring[] layers\nstring[] basic_layers\n"
        "std_msgs/Float32MultiArray[] data\nuint16 outer_start_index\n"
        "uint16 inner_start_index\n"
    ),
}

# WGS 84 ellipsoid (NavSatFix latitude/longitude are WGS 84).
_A = 6378137.0  # m, semi-major axis
_E2 = 6.69437999014e-3  # first eccentricity squared


class MessageError(ValueError):
    """A payload is not a valid CDR message of the expected type (the text says why)."""


@cache
def typestore() -> Any:
    """Return rosbags' ROS 2 Jazzy typestore (message classes, CDR, hashes), with
    grid_map_msgs registered (`GRID_MAP_MSGS`)."""
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    store = get_typestore(Stores.ROS2_JAZZY)
    types: dict[str, Any] = {}
    for name, text in GRID_MAP_MSGS.items():
        types.update(get_types_from_msg(text, name))
    store.register(types)
    return store


@cache
def type_hash(ros_type: str) -> str:
    """Return the REP-2016 type hash (``RIHS01_<sha256 hex>``) of ``ros_type``."""
    return typestore().hash_rihs01(ros_type)


@cache
def msgdef(ros_type: str) -> str:
    """Return the concatenated ``.msg`` definition text of ``ros_type`` (MCAP ``ros2msg``)."""
    return typestore().generate_msgdef(ros_type, ros_version=2)[0]


def _cls(ros_type: str) -> Any:
    return typestore().types[ros_type]


def encode(msg: Any) -> bytes:
    """Return the CDR bytes (little-endian, with the 4-byte encapsulation header) of ``msg``."""
    return bytes(typestore().serialize_cdr(msg, msg.__msgtype__))


def decode(data: bytes, ros_type: str) -> Any:
    """Return the ``ros_type`` message in CDR ``data``; raise MessageError when malformed."""
    try:
        return typestore().deserialize_cdr(bytes(data), ros_type)
    except Exception as exc:  # rosbags raises SerdeError, struct.error, ValueError, ...
        raise MessageError(f"not a valid {ros_type} CDR payload: {exc}") from None


# ----------------------------------------------------------------------------- primitives
def to_time(t: float) -> Any:
    """Return ``builtin_interfaces/Time`` of ``t`` seconds (nanoseconds rounded)."""
    ns = int(round(float(t) * 1e9))
    return _cls("builtin_interfaces/msg/Time")(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def seconds(stamp: Any) -> float:
    """Return a ``builtin_interfaces/Time`` as seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def stamp_ns(stamp: Any) -> int:
    """Return a ``builtin_interfaces/Time`` as integer nanoseconds."""
    return int(stamp.sec) * 1_000_000_000 + int(stamp.nanosec)


def header(t: float, frame_id: str) -> Any:
    """Return a ``std_msgs/Header`` stamped ``t`` s in ``frame_id``."""
    return _cls("std_msgs/msg/Header")(stamp=to_time(t), frame_id=frame_id)


def _vec(x: float, y: float, z: float) -> Any:
    return _cls("geometry_msgs/msg/Vector3")(x=float(x), y=float(y), z=float(z))


def _quat(wxyz: np.ndarray) -> Any:
    w, x, y, z = (float(v) for v in wxyz)
    return _cls("geometry_msgs/msg/Quaternion")(x=x, y=y, z=z, w=w)


def quat_wxyz(q: Any) -> np.ndarray:
    """Return a ``geometry_msgs/Quaternion`` as a (w, x, y, z) array."""
    return np.array([q.w, q.x, q.y, q.z], dtype=np.float64)


def quat_matrix(wxyz: np.ndarray) -> np.ndarray:
    """Return the 3 x 3 rotation matrix of a unit quaternion (w, x, y, z)."""
    w, x, y, z = (float(v) for v in wxyz)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def quat_yaw(wxyz: np.ndarray) -> float:
    """Return the yaw in rad of a (w, x, y, z) quaternion (same formula as the simulator's)."""
    w, x, y, z = wxyz
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))


# ----------------------------------------------------------------------------- sensors
def clock(t: float) -> Any:
    """Return ``rosgraph_msgs/Clock`` at simulation time ``t`` s."""
    return _cls(CLOCK)(clock=to_time(t))


def laser_scan(scan: Any, hit_kind: np.ndarray | None) -> Any:
    """Return ``sensor_msgs/LaserScan`` of a `testbed.world.lidar.LaserScan` (REP 117: +inf = none).

    ``intensities`` carries the simulator's per-beam return class (0 none, 1 terrain,
    2 obstacle, 3 robot) when ``hit_kind`` is given: a 2D scan cannot tell a slope from a
    wall, which the paper's 3D LiDAR height mapping can; empty otherwise.
    """
    ranges = np.asarray(scan.ranges, dtype=np.float32)
    inten = np.zeros(0, np.float32) if hit_kind is None else np.asarray(hit_kind, dtype=np.float32)
    return _cls(SCAN)(
        header=header(scan.stamp, scan.frame_id),
        angle_min=float(scan.angle_min),
        angle_max=float(scan.angle_max),
        angle_increment=float(scan.angle_increment),
        time_increment=float(scan.time_increment),
        scan_time=float(scan.scan_time),
        range_min=float(scan.range_min),
        range_max=float(scan.range_max),
        ranges=ranges,
        intensities=inten,
    )


def odometry(
    t: float,
    frame_id: str,
    child_frame_id: str,
    position: np.ndarray,
    wxyz: np.ndarray,
    linear: np.ndarray,
    angular: np.ndarray,
) -> Any:
    """Return ``nav_msgs/Odometry``: pose in ``frame_id``, twist in ``child_frame_id`` (m/s,
    rad/s). Covariances are zero: the simulated pose is exact (the paper's GPS assumption)."""
    pose = _cls("geometry_msgs/msg/Pose")(
        position=_cls("geometry_msgs/msg/Point")(
            x=float(position[0]), y=float(position[1]), z=float(position[2])
        ),
        orientation=_quat(wxyz),
    )
    twist = _cls("geometry_msgs/msg/Twist")(linear=_vec(*linear), angular=_vec(*angular))
    zeros = np.zeros(36, dtype=np.float64)
    return _cls(ODOM)(
        header=header(t, frame_id),
        child_frame_id=child_frame_id,
        pose=_cls("geometry_msgs/msg/PoseWithCovariance")(pose=pose, covariance=zeros),
        twist=_cls("geometry_msgs/msg/TwistWithCovariance")(twist=twist, covariance=zeros.copy()),
    )


@dataclass(frozen=True)
class Datum:
    """The geodetic point the world origin (0, 0, 0) sits on."""

    latitude: float
    """Degrees north (WGS 84)."""
    longitude: float
    """Degrees east (WGS 84)."""
    altitude: float
    """Metres above the WGS 84 ellipsoid."""

    def radii(self) -> tuple[float, float]:
        """Return the meridian and prime-vertical radii of curvature (m) at the datum."""
        s = math.sin(math.radians(self.latitude))
        d = 1.0 - _E2 * s * s
        return _A * (1 - _E2) / d**1.5, _A / math.sqrt(d)

    def to_geodetic(self, xyz: np.ndarray) -> tuple[float, float, float]:
        """Return (lat deg, lon deg, alt m) of world point ``xyz`` (east, north, up; m).

        Local tangent-plane approximation: exact to < 1 mm over the few hundred metres a
        world spans."""
        m, n = self.radii()
        lat = self.latitude + math.degrees(float(xyz[1]) / m)
        lon = self.longitude + math.degrees(
            float(xyz[0]) / (n * math.cos(math.radians(self.latitude)))
        )
        return lat, lon, self.altitude + float(xyz[2])

    def to_local(self, lat: float, lon: float, alt: float) -> np.ndarray:
        """Return the world point (m) of a geodetic position; inverse of `to_geodetic`."""
        m, n = self.radii()
        y = math.radians(lat - self.latitude) * m
        x = math.radians(lon - self.longitude) * n * math.cos(math.radians(self.latitude))
        return np.array([x, y, alt - self.altitude])


def navsatfix(t: float, frame_id: str, xyz: np.ndarray, datum: Datum, sigma: float) -> Any:
    """Return ``sensor_msgs/NavSatFix`` of world point ``xyz`` with ``sigma`` m std per axis."""
    lat, lon, alt = datum.to_geodetic(xyz)
    status = _cls("sensor_msgs/msg/NavSatStatus")
    cov = np.zeros(9, dtype=np.float64)
    cov[[0, 4, 8]] = sigma**2
    return _cls(GPS)(
        header=header(t, frame_id),
        status=status(status=status.STATUS_FIX, service=status.SERVICE_GPS),
        latitude=lat,
        longitude=lon,
        altitude=alt,
        position_covariance=cov,
        position_covariance_type=_cls(GPS).COVARIANCE_TYPE_DIAGONAL_KNOWN,
    )


def battery(t: float, frame_id: str, left: float, budget: float, exhausted: bool) -> Any:
    """Return ``sensor_msgs/BatteryState`` of the Eq. 1 budget: ``charge`` = energy left,
    ``capacity`` = ``design_capacity`` = budget (Eq. 1 units, in place of Ah), ``percentage``
    = left / budget in [0, 1]; voltage, current and temperature are unmeasured (NaN)."""
    cls = _cls(BATTERY)
    nan = float("nan")
    return cls(
        header=header(t, frame_id),
        voltage=nan,
        temperature=nan,
        current=nan,
        charge=float(left),
        capacity=float(budget),
        design_capacity=float(budget),
        percentage=float(left / budget) if budget > 0 else 0.0,
        power_supply_status=(
            cls.POWER_SUPPLY_STATUS_NOT_CHARGING
            if exhausted
            else cls.POWER_SUPPLY_STATUS_DISCHARGING
        ),
        power_supply_health=cls.POWER_SUPPLY_HEALTH_DEAD
        if exhausted
        else cls.POWER_SUPPLY_HEALTH_GOOD,
        power_supply_technology=cls.POWER_SUPPLY_TECHNOLOGY_UNKNOWN,
        present=True,
        cell_voltage=np.zeros(0, np.float32),
        cell_temperature=np.zeros(0, np.float32),
        location="",
        serial_number="",
    )


def transform(t: float, parent: str, child: str, xyz: np.ndarray, wxyz: np.ndarray) -> Any:
    """Return ``geometry_msgs/TransformStamped``: ``child``'s pose in ``parent`` (m)."""
    tr = _cls("geometry_msgs/msg/Transform")(translation=_vec(*xyz), rotation=_quat(wxyz))
    return _cls("geometry_msgs/msg/TransformStamped")(
        header=header(t, parent), child_frame_id=child, transform=tr
    )


def tf_message(transforms: list[Any]) -> Any:
    """Return ``tf2_msgs/TFMessage`` of ``transforms``."""
    return _cls(TF)(transforms=list(transforms))


# ----------------------------------------------------------------------------- robot side
def path(t: float, frame_id: str, points_xy: np.ndarray) -> Any:
    """Return ``nav_msgs/Path`` through world points ``[k, 2]`` (m), identity orientations."""
    pose_cls = _cls("geometry_msgs/msg/Pose")
    stamped = _cls("geometry_msgs/msg/PoseStamped")
    point = _cls("geometry_msgs/msg/Point")
    h = header(t, frame_id)
    ident = _quat(np.array([1.0, 0.0, 0.0, 0.0]))
    poses = [
        stamped(
            header=h,
            pose=pose_cls(position=point(x=float(x), y=float(y), z=0.0), orientation=ident),
        )
        for x, y in np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    ]
    return _cls(PATH)(header=h, poses=poses)


def path_points(msg: Any) -> np.ndarray:
    """Return the ``[k, 2]`` world points (m) of a ``nav_msgs/Path``."""
    return np.array([[p.pose.position.x, p.pose.position.y] for p in msg.poses]).reshape(-1, 2)


def point_stamped(t: float, frame_id: str, xyz: np.ndarray) -> Any:
    """Return ``geometry_msgs/PointStamped`` of ``xyz`` (m)."""
    p = _cls("geometry_msgs/msg/Point")(x=float(xyz[0]), y=float(xyz[1]), z=float(xyz[2]))
    return _cls(POINT)(header=header(t, frame_id), point=p)


def twist(v: float, omega: float) -> Any:
    """Return ``geometry_msgs/Twist`` of forward speed ``v`` m/s and yaw rate ``omega`` rad/s."""
    return _cls(TWIST)(linear=_vec(v, 0.0, 0.0), angular=_vec(0.0, 0.0, omega))


def twist_stamped(t: float, frame_id: str, v: float, omega: float) -> Any:
    """Return ``geometry_msgs/TwistStamped`` (Clearpath's Jazzy ``cmd_vel``) stamped ``t`` s."""
    return _cls(TWIST_STAMPED)(header=header(t, frame_id), twist=twist(v, omega))


def command(msg: Any) -> tuple[float, float]:
    """Return (v m/s, omega rad/s) of a Twist or TwistStamped; raise MessageError if not finite.

    A planar robot uses linear.x and angular.z; the other components are ignored, as the
    Jackal's base controller does."""
    tw = msg.twist if msg.__msgtype__ == TWIST_STAMPED else msg
    v, w = float(tw.linear.x), float(tw.angular.z)
    if not (math.isfinite(v) and math.isfinite(w)):
        raise MessageError(f"cmd_vel with non-finite velocity ({v}, {w})")
    return v, w


def string(text: str) -> Any:
    """Return ``std_msgs/String`` of ``text``."""
    return _cls(STRING)(data=text)


# ----------------------------------------------------------------------------- maps, goals
def occupancy(observed: np.ndarray | None, obstacles: np.ndarray) -> np.ndarray:
    """Return int8 ``[H, W]`` occupancy of map_server's convention: 100 obstacle, 0 free,
    -1 unknown (cells outside ``observed``; None: every cell known)."""
    occ = np.where(np.asarray(obstacles, dtype=bool), 100, 0).astype(np.int8)
    if observed is not None:
        occ[~np.asarray(observed, dtype=bool)] = -1
    return occ


def occupancy_grid(
    t: float, frame_id: str, cells: np.ndarray, resolution: float, origin: tuple[float, float]
) -> Any:
    """Return ``nav_msgs/OccupancyGrid`` of int8 ``cells`` ``[H, W]`` (row = y, col = x, row 0
    at ``origin``, the grid's lower-left corner in m), ``resolution`` m per cell."""
    cells = np.asarray(cells, dtype=np.int8)
    h, w = cells.shape
    pose = _cls("geometry_msgs/msg/Pose")(
        position=_cls("geometry_msgs/msg/Point")(x=float(origin[0]), y=float(origin[1]), z=0.0),
        orientation=_quat(np.array([1.0, 0.0, 0.0, 0.0])),
    )
    info = _cls("nav_msgs/msg/MapMetaData")(
        map_load_time=to_time(t), resolution=float(resolution), width=w, height=h, origin=pose
    )
    return _cls(OCCUPANCY)(header=header(t, frame_id), info=info, data=cells.ravel().copy())


def occupancy_cells(msg: Any) -> np.ndarray:
    """Return the int8 ``[height, width]`` cells of a ``nav_msgs/OccupancyGrid``."""
    return np.asarray(msg.data, dtype=np.int8).reshape(msg.info.height, msg.info.width)


def grid_map(
    t: float,
    frame_id: str,
    layers: dict[str, np.ndarray],
    resolution: float,
    origin: tuple[float, float],
) -> Any:
    """Return ``grid_map_msgs/GridMap`` of float ``[H, W]`` layers on our grid (row = y,
    col = x, lower-left corner ``origin``).

    grid_map stores a layer as an Eigen column-major matrix whose index (i, j) runs along -x
    and -y from the corner of largest x and y, so the data is the grid turned by 180 degrees
    (``cells[::-1, ::-1]``) in C order, labelled ``column_index`` (H columns) then
    ``row_index`` (W rows), as grid_map_ros writes it."""
    arrays = [np.asarray(a, dtype=np.float32) for a in layers.values()]
    h, w = arrays[0].shape
    dim = _cls("std_msgs/msg/MultiArrayDimension")
    layout = _cls("std_msgs/msg/MultiArrayLayout")(
        dim=[
            dim(label="column_index", size=h, stride=h * w),
            dim(label="row_index", size=w, stride=w),
        ],
        data_offset=0,
    )
    data = [
        _cls("std_msgs/msg/Float32MultiArray")(layout=layout, data=a[::-1, ::-1].ravel().copy())
        for a in arrays
    ]
    centre = _cls("geometry_msgs/msg/Pose")(
        position=_cls("geometry_msgs/msg/Point")(
            x=float(origin[0]) + w * resolution / 2, y=float(origin[1]) + h * resolution / 2, z=0.0
        ),
        orientation=_quat(np.array([1.0, 0.0, 0.0, 0.0])),
    )
    info = _cls(GRID_MAP_INFO)(
        resolution=float(resolution), length_x=w * resolution, length_y=h * resolution, pose=centre
    )
    return _cls(GRID_MAP)(
        header=header(t, frame_id),
        info=info,
        layers=list(layers),
        basic_layers=[],
        data=data,
        outer_start_index=0,
        inner_start_index=0,
    )


def grid_map_layers(msg: Any) -> dict[str, np.ndarray]:
    """Return the float32 ``[H, W]`` layers (row = y, col = x) of a column-major
    ``grid_map_msgs/GridMap`` (the inverse of `grid_map`)."""
    out = {}
    for name, arr in zip(msg.layers, msg.data, strict=True):
        cols, rows = arr.layout.dim[0].size, arr.layout.dim[1].size
        if arr.layout.dim[0].label != "column_index":
            raise MessageError(f"GridMap layer {name!r}: only column-major layers are read")
        out[name] = np.asarray(arr.data, dtype=np.float32).reshape(cols, rows)[::-1, ::-1]
    return out


def pose_stamped(t: float, frame_id: str, x: float, y: float, yaw: float = 0.0) -> Any:
    """Return ``geometry_msgs/PoseStamped`` at ``(x, y)`` m heading ``yaw`` rad."""
    pose = _cls("geometry_msgs/msg/Pose")(
        position=_cls("geometry_msgs/msg/Point")(x=float(x), y=float(y), z=0.0),
        orientation=_quat(np.array([math.cos(yaw / 2), 0.0, 0.0, math.sin(yaw / 2)])),
    )
    return _cls(POSE)(header=header(t, frame_id), pose=pose)
