"""The Clearpath Jackal as a dm-control composer entity with a differential-drive interface.

The robot file ``jackal/jackal.xml`` of the package data (`testbed.core.resources`) is
menagerie-style (robot only, its own free joint so ``scene.xml`` simulates it alone).
`Jackal` loads it as a ``composer.Entity``: the free joint and the keyframe are dropped (an
arena attaches the robot with a free joint on its attachment frame, as dm-control requires),
and the wheels, geoms and LiDAR site are exposed as MJCF elements for ``physics.bind``. Every
name is namespaced by the entity (``robot0/lidar``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from dm_control import composer, mjcf

from testbed.core.config import check_range
from testbed.core.resources import assets_dir

ASSET_DIR = assets_dir() / "jackal"
JACKAL_XML = ASSET_DIR / "jackal.xml"

WHEEL_RADIUS = 0.098  # m, Clearpath Jackal datasheet
WHEELBASE = 0.262  # m, front-rear axle distance
TRACK = 0.3756  # m, left-right wheel separation
MAX_SPEED = 2.0  # m/s, datasheet top speed
MAX_WHEEL_SPEED = MAX_SPEED / WHEEL_RADIUS  # rad/s, actuator ctrlrange
BODY_RADIUS = 0.34  # m, half the diagonal of the 508 x 430 mm footprint


@dataclass(frozen=True)
class DriveConfig:
    """How (v, omega) commands become wheel velocity targets."""

    track_scale: float = 2.7
    """Effective track / geometric track of the skid-steer (slip: a four-wheel skid-steer turns
    slower than a differential drive with the same track). Calibrated on flat ground, see
    tests/testbed/test_drive.py."""

    def __post_init__(self) -> None:
        check_range(type(self).__name__, "track_scale", self.track_scale, 0.5, 5.0)


class Jackal(composer.Entity):
    """One Jackal: its MJCF model, its parts as MJCF elements and its drive mapping."""

    def _build(
        self,
        name: str = "jackal",
        drive: DriveConfig | None = None,
        ring_beams: int = 0,
    ) -> None:
        """Load ``jackal.xml`` as entity ``name``.

        ``ring_beams`` > 0 adds a ring of that many MuJoCo rangefinders at the LiDAR site (see
        `_add_ring`); 0 (trials) adds none.
        """
        self.drive = drive or DriveConfig()
        model = mjcf.from_path(str(JACKAL_XML))
        model.model = name
        self._mjcf_root = model
        self._base = model.worldbody.body[0]
        # In a composed world the free joint lives on the attachment frame (dm-control rule);
        # the keyframe's qpos would no longer match the model's.
        self._base.freejoint.remove()
        model.keyframe.remove()
        self._lidar_site = model.find("site", "lidar")
        # Wheels are what the motors drive: actuator -> joint -> body, in actuator order.
        self._actuators = tuple(model.find_all("actuator"))
        self._wheel_joints = tuple(a.joint for a in self._actuators)
        self._wheel_bodies = tuple(j.parent for j in self._wheel_joints)
        wheel_class = model.find("default", "wheel_collision")
        self._wheel_geoms = tuple(
            g for b in self._wheel_bodies for g in b.find_all("geom") if g.dclass is wheel_class
        )
        collision = model.find("default", "collision")
        self._collision_geoms = tuple(g for g in self._base.geom if g.dclass is collision)
        # Left wheels sit at +y (x forward, y left): they turn slower in a left (+omega) turn.
        self._left = np.array([float(b.pos[1] > 0) for b in self._wheel_bodies])
        self._beam_sites: tuple = ()
        self._rangefinders: tuple = ()
        if ring_beams > 0:
            self._add_ring(ring_beams)

    def _add_ring(self, beams: int) -> None:
        """Add one site per beam at the LiDAR and a rangefinder on each.

        Beam ``k``'s site has its +z axis (what a rangefinder measures along) at angle
        ``2 pi k / beams`` counter-clockwise from forward in the LiDAR's plane: the beams
        `testbed.world.lidar.LidarCaster` casts. No cutoff: a reading is the distance to the
        first geom hit, or -1 for none.
        """
        body = self._lidar_site.parent
        pos = np.asarray(self._lidar_site.pos, dtype=np.float64)
        sites, sensors = [], []
        for k in range(beams):
            a = 2 * np.pi * k / beams
            site = body.add(
                "site",
                name=f"beam{k:04d}",
                type="sphere",
                size=[0.002],
                pos=pos,
                zaxis=[np.cos(a), np.sin(a), 0.0],
                group=4,
                rgba=[1.0, 0.2, 0.2, 0.5],
            )
            sites.append(site)
            sensors.append(
                self._mjcf_root.sensor.add("rangefinder", name=f"range{k:04d}", site=site)
            )
        self._beam_sites = tuple(sites)
        self._rangefinders = tuple(sensors)

    # ----------------------------------------------------------------- elements
    @property
    def mjcf_model(self) -> mjcf.RootElement:
        """Return the robot's MJCF root (namespace = the entity's name)."""
        return self._mjcf_root

    @property
    def name(self) -> str:
        """Return the robot's name, its MJCF namespace (``robot0``)."""
        return self._mjcf_root.model

    @property
    def base(self):
        """Return the root body (``base_link``): chassis, mast, LiDAR; pose of the robot."""
        return self._base

    @property
    def lidar_site(self):
        """Return the LiDAR site: the beams' origin and frame."""
        return self._lidar_site

    @property
    def lidar_body(self):
        """Return the body carrying the LiDAR site, which the ray casts exclude."""
        return self._lidar_site.parent

    @property
    def actuators(self) -> tuple:
        """Return the four wheel velocity servos (order of `wheel_targets`)."""
        return self._actuators

    @property
    def wheel_joints(self) -> tuple:
        """Return the four wheel hinge joints, in actuator order."""
        return self._wheel_joints

    @property
    def wheel_bodies(self) -> tuple:
        """Return the four wheel bodies, in actuator order."""
        return self._wheel_bodies

    @property
    def wheel_geoms(self) -> tuple:
        """Return the four wheel collision spheres, in actuator order."""
        return self._wheel_geoms

    @property
    def collision_geoms(self) -> tuple:
        """Return the chassis, mast and LiDAR puck collision geoms (wheels excluded)."""
        return self._collision_geoms

    @property
    def geoms(self) -> list:
        """Return every geom of the robot, visual and collision."""
        return self._mjcf_root.find_all("geom")

    @property
    def rangefinders(self) -> tuple:
        """Return the rangefinder ring's sensors, in beam order (empty without a ring)."""
        return self._rangefinders

    @property
    def beam_sites(self) -> tuple:
        """Return the rangefinder ring's sites, in beam order (empty without a ring)."""
        return self._beam_sites

    @property
    def root_joint(self):
        """Return the free joint on the attachment frame, or None while not attached."""
        if self._mjcf_root.parent_model is None:
            return None
        return mjcf.get_frame_freejoint(self._mjcf_root)

    # ----------------------------------------------------------------- drive
    def wheel_targets(self, v: float, omega: float) -> np.ndarray:
        """Return wheel angular velocity targets in rad/s for body speed v (m/s), yaw rate (rad/s).

        Order follows `actuators`. Targets are clipped to the motors' range; when clipping, both
        sides scale together so the turn radius is kept.
        """
        half = 0.5 * TRACK * self.drive.track_scale
        left = (v - omega * half) / WHEEL_RADIUS
        right = (v + omega * half) / WHEEL_RADIUS
        peak = max(abs(left), abs(right))
        if peak > MAX_WHEEL_SPEED:
            left, right = left * MAX_WHEEL_SPEED / peak, right * MAX_WHEEL_SPEED / peak
        return self._left * left + (1.0 - self._left) * right


def yaw_quat(yaw: float) -> np.ndarray:
    """Return the unit quaternion (w, x, y, z) of a rotation by ``yaw`` rad about z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_yaw(q: np.ndarray) -> float:
    """Return the yaw in rad of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
