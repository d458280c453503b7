"""The Clearpath Jackal as a dm-control MJCF entity with a differential-drive interface.

The robot file `assets/jackal/jackal.xml` is menagerie-style (robot only, its own free joint
so `scene.xml` simulates it alone). When several Jackals are attached to an arena the free
joint moves to the attachment frame, as dm-control requires, and every name is namespaced
(``robot0/lidar``).
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np
from dm_control import mjcf

ASSET_DIR = Path(__file__).resolve().parents[2] / "assets" / "jackal"
JACKAL_XML = ASSET_DIR / "jackal.xml"

WHEEL_RADIUS = 0.098  # m, Clearpath Jackal datasheet
WHEELBASE = 0.262  # m, front-rear axle distance
TRACK = 0.3756  # m, left-right wheel separation
MAX_SPEED = 2.0  # m/s, datasheet top speed
MAX_WHEEL_SPEED = MAX_SPEED / WHEEL_RADIUS  # rad/s, actuator ctrlrange
LIDAR_HEIGHT = 0.382  # m above the axle centre
BODY_RADIUS = 0.34  # m, half the diagonal of the 508 x 430 mm footprint

WHEELS = ("front_left_wheel", "front_right_wheel", "rear_left_wheel", "rear_right_wheel")
_LEFT = np.array([1.0, 0.0, 1.0, 0.0])


@dataclass(frozen=True)
class DriveConfig:
    """How (v, omega) commands become wheel velocity targets."""

    track_scale: float = 2.7
    """Effective track / geometric track of the skid-steer (slip: a four-wheel skid-steer turns
    slower than a differential drive with the same track). Calibrated on flat ground, see
    tests/testbed/test_drive.py."""

    def __post_init__(self) -> None:
        from testbed.core.config import check_range

        check_range(type(self).__name__, "track_scale", self.track_scale, 0.5, 5.0)


class Jackal:
    """One Jackal: its MJCF model and name-bound accessors into a compiled Physics."""

    def __init__(self, name: str, drive: DriveConfig | None = None, keep_ring: bool = True) -> None:
        self.name = name
        self.drive = drive or DriveConfig()
        self.mjcf_model = mjcf.from_path(str(JACKAL_XML))
        self.mjcf_model.model = name
        # In a composed world the free joint lives on the attachment frame (dm-control rule).
        self.mjcf_model.worldbody.body["base_link"].freejoint.remove()
        self.mjcf_model.keyframe.remove()
        self.base = self.mjcf_model.worldbody.body["base_link"]
        self.lidar_body = self.base  # LiDAR sites sit on the root body (see jackal.xml)
        self.lidar_site = self.mjcf_model.find("site", "lidar")
        self.actuators = [self.mjcf_model.find("actuator", w) for w in WHEELS]
        self.rangefinders = [
            s for s in self.mjcf_model.sensor.all_children() if s.tag == "rangefinder"
        ]
        if not keep_ring:
            # Hundreds of beam sites cost kinematics every physics step; trials cast the same
            # beams with mj_multiRay instead.
            for s in self.rangefinders:
                s.remove()
            for site in self.base.site:
                if site.name.startswith("beam"):
                    site.remove()
            self.rangefinders = []
        self.root_joint = None  # set by attach()

    def attach(self, arena: mjcf.RootElement) -> None:
        """Attach this robot to ``arena`` with a free joint on the attachment frame."""
        frame = arena.attach(self.mjcf_model)
        self.root_joint = frame.add("freejoint", name=f"{self.name}_root")
        self.frame = frame

    def wheel_targets(self, v: float, omega: float) -> np.ndarray:
        """Return wheel angular velocity targets in rad/s for body speed v (m/s), yaw rate (rad/s).

        Order follows WHEELS. Targets are clipped to the motors' range; when clipping, both
        sides scale together so the turn radius is kept.
        """
        half = 0.5 * TRACK * self.drive.track_scale
        left = (v - omega * half) / WHEEL_RADIUS
        right = (v + omega * half) / WHEEL_RADIUS
        peak = max(abs(left), abs(right))
        if peak > MAX_WHEEL_SPEED:
            left, right = left * MAX_WHEEL_SPEED / peak, right * MAX_WHEEL_SPEED / peak
        return _LEFT * left + (1.0 - _LEFT) * right


def yaw_quat(yaw: float) -> np.ndarray:
    """Return the unit quaternion (w, x, y, z) of a rotation by ``yaw`` rad about z."""
    return np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])


def quat_yaw(q: np.ndarray) -> float:
    """Return the yaw in rad of a (w, x, y, z) quaternion."""
    w, x, y, z = q
    return float(np.arctan2(2 * (w * z + x * y), 1 - 2 * (y * y + z * z)))
