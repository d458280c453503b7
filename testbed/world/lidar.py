"""360-degree planar LiDAR: ROS-style scans cast with ``mj_multiRay``.

The Jackal MJCF carries the same LiDAR as a ring of MuJoCo rangefinder sensors (its
self-description; MuJoCo's viewer shows the rays). Stepping 360 rangefinders per robot at
500 Hz would cast every beam every physics step, so the world disables sensors and the trial
loop casts the beams itself at the scan rate with one ``mj_multiRay`` per robot. A test shows
both give the same ranges within 1 mm.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import mujoco
import numpy as np

from testbed.core.config import check_range

HIT_NONE, HIT_TERRAIN, HIT_OBSTACLE, HIT_ROBOT = 0, 1, 2, 3
# Geom groups the beams test: all but group 1 (the Jackal's wheel spheres, below the beams)
# and group 2 (visual-only duplicates of collision geoms); skipping them made scans cheaper.
RAY_GROUPS = np.array([1, 0, 0, 1, 1, 1], dtype=np.uint8)


@dataclass(frozen=True)
class LidarConfig:
    """The LiDAR on every robot."""

    beams: int = 360
    """Beams per revolution, evenly spaced from angle 0 (robot forward) counter-clockwise."""
    range_max: float = 1.5
    """Maximum range in metres (paper: 1.5 in simulation, 2.5 on hardware)."""
    range_min: float = 0.05
    """Minimum range in metres; closer returns are discarded as in ROS."""
    range_noise: float = 0.0
    """Standard deviation of additive Gaussian range noise in metres."""
    angle_noise: float = 0.0
    """Standard deviation of Gaussian beam-direction noise in radians."""
    rate: float = 10.0
    """Scans per second (Hz)."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "beams", self.beams, 1, 4096)
        check_range(n, "range_max", self.range_max, 0.0, 100.0, lo_open=True)
        check_range(n, "range_min", self.range_min, 0.0, self.range_max)
        check_range(n, "range_noise", self.range_noise, 0.0, 1.0)
        check_range(n, "angle_noise", self.angle_noise, 0.0, 0.5)
        check_range(n, "rate", self.rate, 0.0, 1000.0, lo_open=True)

    @property
    def angles(self) -> np.ndarray:
        """Return the beam angles in rad in the LiDAR frame."""
        return np.arange(self.beams) * (2 * np.pi / self.beams)


@dataclass
class LaserScan:
    """One scan with the fields of ROS ``sensor_msgs/LaserScan`` (REP 117: +inf = no return)."""

    stamp: float
    """Simulation time of the scan in seconds."""
    frame_id: str
    angle_min: float
    angle_max: float
    angle_increment: float
    time_increment: float
    scan_time: float
    range_min: float
    range_max: float
    ranges: np.ndarray
    intensities: np.ndarray = field(default_factory=lambda: np.zeros(0, np.float32))


@dataclass
class ScanFrame:
    """A scan plus what the simulator knows about it: sensor pose and what each beam hit."""

    scan: LaserScan
    origin: np.ndarray
    """LiDAR position in world metres (x, y, z)."""
    directions: np.ndarray
    """Unit beam directions in world frame, ``[beams, 3]``."""
    hit_kind: np.ndarray
    """Per beam: HIT_NONE, HIT_TERRAIN, HIT_OBSTACLE or HIT_ROBOT."""

    def hit_points(self) -> np.ndarray:
        """Return world ``[k, 3]`` points of the beams that returned."""
        ok = np.isfinite(self.scan.ranges)
        return self.origin + self.directions[ok] * self.scan.ranges[ok, None]


class LidarCaster:
    """Casts one robot's beams with ``mj_multiRay`` from its LiDAR site."""

    def __init__(
        self,
        cfg: LidarConfig,
        model: mujoco.MjModel,
        site_id: int,
        body_id: int,
        geom_kind: np.ndarray,
        own_geoms: np.ndarray,
        frame_id: str,
    ) -> None:
        self.cfg = cfg
        self.model = model
        self.site_id = site_id
        self.body_id = body_id
        self.geom_kind = geom_kind
        self.own_geoms = own_geoms
        self.frame_id = frame_id
        ang = cfg.angles
        self._local = np.column_stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)])
        self._geomid = np.zeros(cfg.beams, dtype=np.int32)
        self._dist = np.zeros(cfg.beams, dtype=np.float64)

    def cast(self, data: mujoco.MjData, rng: np.random.Generator | None) -> ScanFrame:
        """Return the scan at the current state; noise (if configured) is drawn from ``rng``."""
        cfg = self.cfg
        local = self._local
        if cfg.angle_noise > 0 and rng is not None:
            ang = cfg.angles + rng.normal(0.0, cfg.angle_noise, cfg.beams)
            local = np.column_stack([np.cos(ang), np.sin(ang), np.zeros_like(ang)])
        rot = data.site_xmat[self.site_id].reshape(3, 3)
        dirs = local @ rot.T
        origin = data.site_xpos[self.site_id].copy()
        mujoco.mj_multiRay(
            self.model,
            data,
            origin,
            dirs.reshape(-1),
            RAY_GROUPS,
            1,
            self.body_id,
            self._geomid,
            self._dist,
            None,
            cfg.beams,
            cfg.range_max,
        )
        dist = self._dist.copy()
        gid = self._geomid
        if cfg.range_noise > 0 and rng is not None:
            dist = dist + rng.normal(0.0, cfg.range_noise, cfg.beams)
        # mj_multiRay's cutoff only culls geoms by bounding sphere: farther hits still return.
        ok = (gid >= 0) & (dist >= cfg.range_min) & (dist <= cfg.range_max)
        # Only the LiDAR body is excluded by the ray cast; a beam that tilts into its own
        # chassis on a steep slope is not a return either.
        ok &= ~self.own_geoms[np.maximum(gid, 0)]
        kind = np.where(ok, self.geom_kind[np.maximum(gid, 0)], HIT_NONE).astype(np.int8)
        ranges = np.where(ok, dist, np.inf).astype(np.float32)
        scan = LaserScan(
            stamp=float(data.time),
            frame_id=self.frame_id,
            angle_min=0.0,
            angle_max=float(cfg.angles[-1]),
            angle_increment=float(2 * np.pi / cfg.beams),
            time_increment=0.0,
            scan_time=1.0 / cfg.rate,
            range_min=cfg.range_min,
            range_max=cfg.range_max,
            ranges=ranges,
        )
        return ScanFrame(scan=scan, origin=origin, directions=dirs, hit_kind=kind)
