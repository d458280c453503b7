"""Procedural terrain: Diamond-Square heightmaps (optionally with smooth hills) plus irregular
obstacles on a GridMap, or a user's heightmap and obstacle mask from a file.

numpy-only (trimesh is used by `testbed.world.obstacles` for meshes), so the dataset generator of
`predictor/` can build ground-truth maps without MuJoCo.
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from testbed.core.config import ConfigError, check_range
from testbed.core.maps import Z_MAX, GridMap
from testbed.world.obstacles import Obstacle, ObstacleConfig, rasterize
from testbed.world.placement import place_obstacles
from testbed.world.resources import PROGRESS_SECONDS, Stages, WorldEstimate, check_world
from testbed.world.terrain_file import (
    SIZE_RANGE,
    check_file_matches,
    load_terrain_file,
    mask_rectangles,
    obstacles_from_mask,
)

GENERATED_FRACTION_MAX = 0.4  # most obstacle share random placement is asked for
TERRAIN_CACHE_SIZE = 8  # generated worlds `cached_terrain` keeps per process


@dataclass(frozen=True)
class TerrainConfig:
    """How a world's ground is generated."""

    size: tuple[float, float] = (15.0, 15.0)
    """World extent (x, y) in metres, each in [2, 500]; 15 x 15 is the paper's default, 30 x 30
    and 45 x 15 work. With `file`, the file's shape times resolution (filled in by
    `testbed.app.worlds.trial_config`)."""
    resolution: float = 0.1
    """Grid cell edge in metres, in [0.01, 1] (the world grid; predictors resample to their
    own). With an .npz `file`, the file's."""
    z_max: float = Z_MAX
    """Terrain elevation range [0, z_max] in metres (paper: 0.3)."""
    roughness: float = 0.55
    """Diamond-Square persistence in (0, 1): amplitude kept per octave; higher = rougher."""
    hills: float = 0.0
    """Share in [0, 1] of the relief given to smooth hills (Gaussian bumps of `hill_radius`)
    blended with the Diamond-Square ground before it is scaled to [0, z_max]; 0 = pure
    Diamond-Square (the sparse world). A hill is a climb Eq. 1 charges k per metre for, that
    a path round it avoids."""
    hill_radius: float = 2.5
    """Gaussian radius (sigma) of a hill in metres, in [0.5, 50]; one hill per
    (3 * hill_radius)^2 of area on average."""
    ridges: float = 0.0
    """Share in [0, 1] of the relief given to ridged noise (1 - |2 d - 1| of a second
    Diamond-Square draw d: sharp crests and creases, unlike the rounded hills) blended in after
    `hills`; 0 = none (every world before the `rocky` data family)."""
    obstacles: ObstacleConfig = ObstacleConfig()
    """Obstacle shapes and density (with `file`: only height is used; the resolved config
    records the file's obstacle share as fraction)."""
    max_memory: float | None = None
    """Gigabytes (1e9 bytes) the world may take, estimated from size, resolution, obstacle
    share and team size before it is built (`testbed.world.resources`); a larger one is
    refused naming the estimate and a coarser resolution that fits. None = the memory this
    machine has available when the trial starts."""
    file: str | None = None
    """Heightmap and obstacle mask to load instead of generating (`--terrain-file PATH`): an
    .npz with heights (float m, [rows, cols], row 0 = south), obstacles (bool, same shape)
    and resolution (m per cell), or a grayscale 8/16-bit heights .png (top row = north,
    scaled to [0, z_max]) beside a `<stem>_obstacles.png` mask (nonzero = obstacle) at
    `resolution`; or survey data read by `testbed.world.survey` with its default rules: a
    point cloud (.ply, .las, .laz, rasterised at `resolution`), a GeoTIFF DEM (.tif) or a ROS
    map_server map (.yaml); see docs/worlds.md. None = generate."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        if len(self.size) != 2:
            raise ConfigError(f"{n}.size must be (x, y) in metres, got {self.size!r}")
        for v in self.size:
            check_range(n, "size", v, *SIZE_RANGE)
        check_range(n, "resolution", self.resolution, 0.01, 1.0)
        check_range(n, "z_max", self.z_max, 0.0, 5.0, lo_open=True)
        check_range(n, "roughness", self.roughness, 0.0, 1.0, lo_open=True)
        check_range(n, "hills", self.hills, 0.0, 1.0)
        check_range(n, "hill_radius", self.hill_radius, 0.5, 50.0)
        check_range(n, "ridges", self.ridges, 0.0, 1.0)
        if self.max_memory is not None:
            check_range(n, "max_memory", self.max_memory, 0.01, 1e5)
        if self.file is None and self.obstacles.fraction > GENERATED_FRACTION_MAX:
            raise ConfigError(
                f"ObstacleConfig.fraction = {self.obstacles.fraction} is out of range for a "
                f"generated world; allowed [0, {GENERATED_FRACTION_MAX}] (denser worlds: load "
                "one with TerrainConfig.file)"
            )
        if self.file is not None and not self.file.strip():
            raise ConfigError(f"{n}.file is empty; give a path or leave it unset to generate")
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

    def check_resources(self, robots: int = 1, pieces: int | None = None) -> WorldEstimate:
        """Return the world's build estimate for a team of ``robots``; raise ResourceError
        when it exceeds `max_memory` (or the machine's available memory)."""
        return check_world(
            (float(self.size[0]), float(self.size[1])),
            self.resolution,
            self.obstacles.fraction,
            robots,
            from_file=self.file is not None,
            pieces=pieces,
            max_memory=self.max_memory,
        )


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
    return _unit(h)


def hill_field(
    shape: tuple[int, int], resolution: float, radius: float, rng: np.random.Generator
) -> np.ndarray:
    """Return ``[rows, cols]`` smooth hills normalised to [0, 1]: a sum of Gaussian bumps.

    One bump of radius (sigma) ``radius`` metres per (3 * radius)^2 of area on average, centres
    uniform over the world grown by ``radius`` (so hills may rise from beyond the edge),
    heights uniform in [0.5, 1].
    """
    rows, cols = shape
    w, h = cols * resolution, rows * resolution
    count = max(1, int(rng.poisson(w * h / (3.0 * radius) ** 2)))
    centres = rng.uniform([-radius, -radius], [w + radius, h + radius], (count, 2))
    amps = rng.uniform(0.5, 1.0, count)
    x = (np.arange(cols) + 0.5) * resolution
    y = (np.arange(rows) + 0.5) * resolution
    z = np.zeros(shape)
    for (cx, cy), a in zip(centres, amps, strict=True):
        gy = np.exp(-((y - cy) ** 2) / (2 * radius**2))
        gx = np.exp(-((x - cx) ** 2) / (2 * radius**2))
        z += a * np.outer(gy, gx)
    z -= z.min()
    top = z.max()
    return z / top if top > 0 else z


def _unit(z: np.ndarray) -> np.ndarray:
    """Return ``z`` shifted and scaled to [0, 1] (all zeros stay zeros)."""
    z = z - z.min()
    top = z.max()
    return z / top if top > 0 else z


def _sample_cells(ds: np.ndarray, rows: int, cols: int) -> np.ndarray:
    """Return a Diamond-Square square sampled at the cell centres of a ``rows x cols`` grid
    (bilinear; the square covers the longer side, so a 45 x 15 m world is a crop of it)."""
    cells_per_ds = (ds.shape[0] - 1) / max(rows, cols)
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
    return (a * (1 - tx) + b * tx) * (1 - ty) + (c * (1 - tx) + d * tx) * ty


def generate_heights(cfg: TerrainConfig, rng: np.random.Generator) -> np.ndarray:
    """Return float32 heights in metres ``[rows, cols]`` spanning exactly ``[0, z_max]``."""
    rows, cols = cfg.shape
    n = max(1, int(np.ceil(np.log2(max(rows, cols)))))
    z = _unit(_sample_cells(diamond_square(n, cfg.roughness, rng), rows, cols))
    if cfg.hills > 0:
        # Drawn after Diamond-Square, so hills = 0 leaves the sparse world's bytes unchanged.
        hills = hill_field((rows, cols), cfg.resolution, cfg.hill_radius, rng)
        z = (1.0 - cfg.hills) * z + cfg.hills * hills
        z = _unit(z)
    if cfg.ridges > 0:
        # Drawn last, so ridges = 0 leaves every earlier world's bytes unchanged.
        d = _unit(_sample_cells(diamond_square(n, cfg.roughness, rng), rows, cols))
        z = _unit((1.0 - cfg.ridges) * z + cfg.ridges * (1.0 - np.abs(2.0 * d - 1.0)))
    return (z * cfg.z_max).astype(np.float32)


@dataclass(frozen=True)
class Terrain:
    """A generated world: the ground-truth GridMap and the obstacles it was rasterised from."""

    grid: GridMap
    obstacles: tuple[Obstacle, ...]
    seed: int


def generate_terrain(cfg: TerrainConfig, seed: int) -> Terrain:
    """Return the Terrain of ``cfg`` for ``seed`` (deterministic: same seed, same bytes).

    With ``cfg.file`` the Terrain is the file's (the seed is only recorded); ``cfg`` must
    then state the file's size, resolution and obstacle share (`testbed.app.worlds.trial_config`
    fills them in), else ConfigError names both values.
    """
    if seed < 0:
        raise ConfigError(f"seed must be >= 0, got {seed}")
    if cfg.file is not None:
        return _terrain_from_file(cfg, seed)
    stages = Stages(cfg.check_resources(), "terrain")
    ss = np.random.SeedSequence([seed, 0x7E44A1])
    h_rng, o_rng = (np.random.default_rng(s) for s in ss.spawn(2))
    heights = generate_heights(cfg, h_rng)
    stages.done("heights")
    extent = (float(cfg.size[0]), float(cfg.size[1]))
    obstacles = place_obstacles(cfg.obstacles, extent, o_rng, heights, cfg.resolution)
    stages.done(f"{len(obstacles)} obstacles placed")
    mask = rasterize(obstacles, heights.shape, cfg.resolution)
    stages.done("obstacle mask")
    grid = GridMap(heights=heights, obstacles=mask, resolution=cfg.resolution, z_max=cfg.z_max)
    return Terrain(grid=grid, obstacles=tuple(obstacles), seed=seed)


_CACHE: OrderedDict[tuple[TerrainConfig, int], Terrain] = OrderedDict()


def cached_terrain(cfg: TerrainConfig, seed: int) -> Terrain:
    """Return `generate_terrain` ``(cfg, seed)``, kept for the last TERRAIN_CACHE_SIZE
    generated worlds of this process (a study worker runs many trials on few terrains:
    Table II's 324 trials share six). Generation is deterministic, so a hit is the same
    world; its arrays are made read-only, so a caller that wrote to a shared world would
    fail loudly instead of changing the next trial's. Worlds from files are read afresh.
    """
    if cfg.file is not None:
        return generate_terrain(cfg, seed)
    key = (cfg, int(seed))
    try:
        hit = _CACHE.get(key)
    except TypeError:  # a field holding a list (built by hand, not through from_dict)
        return generate_terrain(cfg, seed)
    if hit is not None:
        _CACHE.move_to_end(key)
        return hit
    terrain = generate_terrain(cfg, seed)
    for array in (terrain.grid.heights, terrain.grid.obstacles):
        array.setflags(write=False)
    for ob in terrain.obstacles:
        for piece in ob.pieces:
            piece.setflags(write=False)
    _CACHE[key] = terrain
    while len(_CACHE) > TERRAIN_CACHE_SIZE:
        _CACHE.popitem(last=False)
    return terrain


def clear_terrain_cache() -> None:
    """Forget every world `cached_terrain` kept (benchmarks time cold set-ups with it)."""
    _CACHE.clear()


def _terrain_from_file(cfg: TerrainConfig, seed: int) -> Terrain:
    """Return the Terrain of ``cfg.file``: its heights, its mask extruded as box prisms."""
    assert cfg.file is not None
    tf = load_terrain_file(cfg.file, cfg.resolution, cfg.z_max)
    check_file_matches(tf, cfg.size, cfg.resolution, cfg.obstacles.fraction)
    stages = Stages(cfg.check_resources(), "terrain")
    rects = mask_rectangles(tf.obstacles)
    # With the pieces counted, a mask of scattered cells (one prism each) is refused here.
    stages.on = stages.on or cfg.check_resources(pieces=len(rects)).seconds > PROGRESS_SECONDS
    stages.done(f"{len(rects)} mask rectangles")
    obstacles = obstacles_from_mask(
        tf.obstacles, tf.heights, tf.resolution, cfg.obstacles.height, rects
    )
    # The rectangles' edges lie on cell edges, half a cell from every centre, so their
    # rasterisation is the union of their cell ranges.
    mask = np.zeros(tf.obstacles.shape, dtype=bool)
    for r0, r1, c0, c1 in rects:
        mask[r0:r1, c0:c1] = True
    stages.done(f"{len(obstacles)} obstacles")
    if not np.array_equal(mask, tf.obstacles):
        raise RuntimeError(f"{cfg.file}: mask pieces rasterise to a different mask (a bug)")
    grid = GridMap(heights=tf.heights, obstacles=mask, resolution=tf.resolution, z_max=cfg.z_max)
    return Terrain(grid=grid, obstacles=tuple(obstacles), seed=seed)
