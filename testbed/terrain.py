"""Procedural terrain: Diamond-Square heightmaps plus irregular obstacles on a GridMap.

numpy-only (trimesh is used by `testbed.obstacles` for meshes), so the dataset generator of
`predictor/` can build ground-truth maps without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from testbed.config import ConfigError, check_range
from testbed.maps import Z_MAX, GridMap
from testbed.obstacles import Obstacle, ObstacleConfig, place_obstacles, rasterize


@dataclass(frozen=True)
class TerrainConfig:
    """How a world's ground is generated."""

    size: tuple[float, float] = (15.0, 15.0)
    """World extent (x, y) in metres; 15 x 15 is the paper's default, 30 x 30 and 45 x 15 work."""
    resolution: float = 0.1
    """Grid cell edge in metres (the world grid; predictors resample to their own)."""
    z_max: float = Z_MAX
    """Terrain elevation range [0, z_max] in metres (paper: 0.3)."""
    roughness: float = 0.55
    """Diamond-Square persistence in (0, 1): amplitude kept per octave; higher = rougher."""
    obstacles: ObstacleConfig = ObstacleConfig()
    """Obstacle shapes and density."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        if len(self.size) != 2:
            raise ConfigError(f"{n}.size must be (x, y) in metres, got {self.size!r}")
        for v in self.size:
            check_range(n, "size", v, 2.0, 500.0)
        check_range(n, "resolution", self.resolution, 0.01, 1.0)
        check_range(n, "z_max", self.z_max, 0.0, 5.0, lo_open=True)
        check_range(n, "roughness", self.roughness, 0.0, 1.0, lo_open=True)
        cols, rows = (round(s / self.resolution) for s in self.size)
        for v, s in zip((cols, rows), self.size, strict=True):
            if abs(v * self.resolution - s) > 1e-6:
                raise ConfigError(
                    f"{n}.size {s} m is not a whole number of {self.resolution} m cells; "
                    "pick a size divisible by the resolution"
                )

    @property
    def shape(self) -> tuple[int, int]:
        """Return the grid shape ``(rows, cols)``."""
        return round(self.size[1] / self.resolution), round(self.size[0] / self.resolution)


def diamond_square(n: int, roughness: float, rng: np.random.Generator) -> np.ndarray:
    """Return a ``(2**n + 1)``-square Diamond-Square heightmap normalised to [0, 1].

    Fournier, Fussell & Carpenter (1982), the paper's ref [86]: corners seeded, then each
    level sets square centres (diamond step) and edge midpoints (square step) to the mean of
    their neighbours plus noise whose amplitude shrinks by ``roughness`` per level.
    """
    if n < 1:
        raise ValueError(f"diamond_square needs n >= 1, got {n}")
    size = 2**n + 1
    h = np.zeros((size, size), dtype=np.float64)
    h[:: size - 1, :: size - 1] = rng.uniform(-1.0, 1.0, (2, 2))
    step = size - 1
    amp = 1.0
    while step > 1:
        half = step // 2
        # Diamond step: centres of squares.
        c = (
            h[:-step:step, :-step:step]
            + h[:-step:step, step::step]
            + h[step::step, :-step:step]
            + h[step::step, step::step]
        ) / 4.0
        h[half::step, half::step] = c + rng.uniform(-amp, amp, c.shape)
        # Square step: edge midpoints, averaging the 3-4 in-bounds diamond neighbours.
        for r0, c0 in ((0, half), (half, 0)):
            rr, cc = np.meshgrid(
                np.arange(r0, size, step), np.arange(c0, size, step), indexing="ij"
            )
            acc = np.zeros(rr.shape)
            cnt = np.zeros(rr.shape)
            for dr, dc in ((-half, 0), (half, 0), (0, -half), (0, half)):
                r, q = rr + dr, cc + dc
                ok = (r >= 0) & (r < size) & (q >= 0) & (q < size)
                acc[ok] += h[r[ok], q[ok]]
                cnt[ok] += 1
            h[rr, cc] = acc / cnt + rng.uniform(-amp, amp, rr.shape)
        step = half
        amp *= roughness
    h -= h.min()
    top = h.max()
    return h / top if top > 0 else h


def generate_heights(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """Return float32 heights in metres ``[rows, cols]`` spanning exactly ``[0, z_max]``."""
    rows, cols = cfg.shape
    # One Diamond-Square square covers the longer side; a 45 x 15 m world is a crop of it.
    n = max(1, int(np.ceil(np.log2(max(rows, cols)))))
    ds = diamond_square(n, cfg.roughness, rng)
    cells_per_ds = (2**n) / max(rows, cols)
    # Sample Diamond-Square at cell centres by bilinear interpolation.
    y = (np.arange(rows) + 0.5) * cells_per_ds
    x = (np.arange(cols) + 0.5) * cells_per_ds
    yi = np.clip(np.floor(y).astype(int), 0, ds.shape[0] - 2)
    xi = np.clip(np.floor(x).astype(int), 0, ds.shape[1] - 2)
    ty = (y - yi)[:, None]
    tx = (x - xi)[None, :]
    a = ds[np.ix_(yi, xi)]
    b = ds[np.ix_(yi, xi + 1)]
    c = ds[np.ix_(yi + 1, xi)]
    d = ds[np.ix_(yi + 1, xi + 1)]
    z = (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty
    z -= z.min()
    top = z.max()
    z = z / top if top > 0 else z
    return (z * cfg.z_max).astype(np.float32)


@dataclass(frozen=True)
class Terrain:
    """A generated world: the ground-truth GridMap and the obstacles it was rasterised from."""

    grid: GridMap
    obstacles: tuple[Obstacle, ...]
    seed: int


def generate_terrain(cfg: TerrainConfig, seed: int) -> Terrain:
    """Return the Terrain of ``cfg`` for ``seed`` (deterministic: same seed, same bytes)."""
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    ss = np.random.SeedSequence([seed, 0x7E44A1])
    h_rng, o_rng = (np.random.default_rng(s) for s in ss.spawn(2))
    heights = generate_heights(cfg, h_rng)
    extent = (float(cfg.size[0]), float(cfg.size[1]))
    obstacles = place_obstacles(cfg.obstacles, extent, o_rng, heights, cfg.resolution)
    mask = rasterize(obstacles, heights.shape, cfg.resolution)
    grid = GridMap(heights=heights, obstacles=mask, resolution=cfg.resolution, z_max=cfg.z_max)
    return Terrain(grid=grid, obstacles=tuple(obstacles), seed=seed)
