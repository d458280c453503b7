"""The data part of a preset: how big the maps are, how many samples, what each one holds.

A `DataPreset` fixes everything the generator draws from except the seed, so ``(preset,
seed)`` names a dataset exactly; it is written into the manifest and read back by the loader.
The built-in ones are the ``data`` of `predictor.presets.PRESETS`: ``small`` (64 x 64 cells
for 15 x 15 m, 10,000 samples: the grid of the models trained on CPU) and ``paper`` (224 x
224 cells, 75,000 samples: the paper's D_MT, Section V).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from testbed.core.config import ConfigError, check_range
from testbed.core.maps import Z_MAX
from testbed.world.obstacles import ObstacleConfig
from testbed.world.terrain import TerrainConfig

NPY_HEADER_BYTES = 128  # bytes of a version-1 .npy header for the shapes written here


@dataclass(frozen=True)
class DataPreset:
    """What one map-trajectory dataset (D_MT) holds and how its samples are drawn."""

    name: str
    """Preset name, written into the manifest."""
    cells: int
    """Map edge in cells (the predictor's grid is cells x cells)."""
    count: int
    """Number of samples a full generation writes."""
    world_size: float = 15.0
    """Map edge in metres (the square world the cells cover; paper: 15)."""
    robots_min: int = 2
    """Fewest other robots whose trajectories a multi-robot sample carries (paper: 2)."""
    robots_max: int = 6
    """Most other robots whose trajectories a multi-robot sample carries (paper: 6)."""
    single_robot_fraction: float = 1.0 / 6.0
    """Share of samples with no other robots (empty trajectory images), in [0, 1]."""
    csp: tuple[float, ...] = (0.25, 0.5, 1.0)
    """Communication success probabilities q, one trajectory image each (Eq. 4; paper: 75 %,
    50 % and 0 % dropout)."""
    coverage_min: float = 0.1
    """Least observed share of the map in a sample, in (0, 1]."""
    coverage_max: float = 0.7
    """Largest observed share of the map in a sample (the target is uniform in [min, max])."""
    lidar_range: float = 1.5
    """LiDAR range in metres of the exploring robot's line-of-sight discs (paper: 1.5)."""
    lidar_rays: int = 90
    """Beams per LiDAR disc (angularly uniform); enough that beams are < 1 cell apart at range."""
    robot_radius: float = 0.3
    """Jackal radius in metres: obstacles are inflated by it before choosing cells and paths."""
    min_travel: float = 1.0
    """Least straight-line distance in metres between another robot's start and goal."""
    shard_size: int = 500
    """Samples per shard (one directory of .npy files); a multiple of samples_per_map."""
    samples_per_map: int = 4
    """Samples drawn on one terrain (each with its own robots and observed mask)."""
    test_fraction: float = 0.2
    """Share of maps (and so of samples) in the test split (paper: 20 %)."""
    family: str = "sparse"
    """Name of the world generator family the terrain fields below come from
    (`predictor.data.families`; written into the manifest, for reports)."""
    roughness: float = 0.55
    """Diamond-Square persistence of the terrain, in (0, 1) (TerrainConfig.roughness)."""
    hills: float = 0.0
    """Share of the relief in smooth hills (TerrainConfig.hills; 0 = none)."""
    hill_radius: float = 2.5
    """Hill radius in metres (TerrainConfig.hill_radius)."""
    ridges: float = 0.0
    """Share of the relief in ridged noise (TerrainConfig.ridges; 0 = none)."""
    z_max: float = Z_MAX
    """Terrain elevation range in metres (the image is 0.6 * z / z_max)."""
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)
    """Obstacle shapes and density (TerrainConfig.obstacles)."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        if not self.name:
            raise ConfigError(f"{n}.name must not be empty")
        if not self.family:
            raise ConfigError(f"{n}.family must not be empty")
        check_range(n, "cells", self.cells, 8, 4096)
        check_range(n, "count", self.count, 1, 10**8)
        check_range(n, "world_size", self.world_size, 2.0, 500.0)
        check_range(n, "robots_min", self.robots_min, 1, 64)
        check_range(n, "robots_max", self.robots_max, self.robots_min, 64)
        check_range(n, "single_robot_fraction", self.single_robot_fraction, 0.0, 1.0)
        if not self.csp:
            raise ConfigError(f"{n}.csp is empty; give at least one probability, e.g. (1.0,)")
        for q in self.csp:
            check_range(n, "csp", q, 0.0, 1.0, lo_open=True)
        if len(set(self.csp)) != len(self.csp):
            raise ConfigError(f"{n}.csp = {self.csp!r} repeats a value")
        check_range(n, "coverage_min", self.coverage_min, 0.0, 1.0, lo_open=True)
        check_range(n, "coverage_max", self.coverage_max, self.coverage_min, 1.0)
        check_range(n, "lidar_range", self.lidar_range, 0.0, 50.0, lo_open=True)
        check_range(n, "lidar_rays", self.lidar_rays, 8, 4096)
        check_range(n, "robot_radius", self.robot_radius, 0.0, 5.0)
        check_range(n, "min_travel", self.min_travel, 0.0, self.world_size)
        check_range(n, "samples_per_map", self.samples_per_map, 1, 10**4)
        check_range(n, "shard_size", self.shard_size, self.samples_per_map, 10**6)
        if self.shard_size % self.samples_per_map:
            raise ConfigError(
                f"{n}.shard_size = {self.shard_size} is not a multiple of samples_per_map = "
                f"{self.samples_per_map}; shards must hold whole maps"
            )
        check_range(n, "test_fraction", self.test_fraction, 0.0, 1.0)
        # Builds (and so validates) the terrain config: size must be whole cells.
        self.terrain_config()

    @property
    def resolution(self) -> float:
        """Return the cell edge in metres."""
        return self.world_size / self.cells

    @property
    def lidar_range_cells(self) -> float:
        """Return the LiDAR range in cells."""
        return self.lidar_range / self.resolution

    def terrain_config(self) -> TerrainConfig:
        """Return the TerrainConfig that generates this preset's ground-truth maps."""
        return TerrainConfig(
            size=(self.world_size, self.world_size),
            resolution=self.resolution,
            z_max=self.z_max,
            roughness=self.roughness,
            hills=self.hills,
            hill_radius=self.hill_radius,
            ridges=self.ridges,
            obstacles=self.obstacles,
        )

    def n_maps(self, count: int | None = None) -> int:
        """Return the number of terrains ``count`` samples (default: the preset's) need."""
        return math.ceil((self.count if count is None else count) / self.samples_per_map)

    def sample_bytes(self) -> int:
        """Return the on-disk bytes of one sample (uint8 truth, bit-packed masks, scalars)."""
        s = self.cells
        packed = s * math.ceil(s / 8)
        # truth + observed + own_path + one trajectory image per CSP; map_id, n_robots,
        # coverage, terrain_seed.
        return s * s + packed * (2 + len(self.csp)) + 4 + 2 + 4 + 4

    def expected_bytes(self, count: int | None = None) -> int:
        """Return the expected on-disk size in bytes of ``count`` samples (default: preset's)."""
        count = self.count if count is None else count
        shards = math.ceil(count / self.shard_size)
        # Per shard: the 8 field files' headers, shard.json and its manifest entry (~1 KB
        # each); the manifest also lists the test maps.
        per_shard = 8 * NPY_HEADER_BYTES + 2 * 1024
        return count * self.sample_bytes() + shards * per_shard + 2048 + 8 * self.n_maps(count)


def format_bytes(n: int) -> str:
    """Return ``n`` bytes as a short human string (KB/MB/GB, powers of 1000)."""
    for unit, scale in (("GB", 1e9), ("MB", 1e6), ("KB", 1e3)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{n} B"
