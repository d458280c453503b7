"""What a world takes to build, estimated from its size and resolution before anything is built.

`check_world` refuses a world this machine cannot hold (its available memory, or
``TerrainConfig.max_memory``) with one line naming the estimate and the way out, and `Stages`
prints one line per build stage on stderr for builds estimated to take more than a few seconds.

The figures are calibrated on this project's worlds (``python -m benchmarks.world_speed
--big``): a grid cell costs about 600 bytes (ground truth, MuJoCo heightfield tiles, planner
rasters), each robot about 40 more per cell (its map, belief and received trajectories), an
obstacle piece (one convex prism mesh) about 30 kB and 1.5 ms to build.
"""

from __future__ import annotations

import os
import sys
import time
from dataclasses import dataclass

from testbed.core.config import ConfigError

CELL_BYTES = 600
ROBOT_CELL_BYTES = 40
PIECE_BYTES = 30e3
CELL_SECONDS = 5e-6  # heightfield tiles, MJCF and compile, per cell
PIECE_SECONDS = 1.5e-3  # prism mesh, MJCF and compile, per obstacle piece
OBSTACLE_SECONDS = 7e-3  # random placement, per generated obstacle
FILE_CELL_SECONDS = 0.5e-6  # mask to rectangles and their check, per cell of a world file
OBSTACLE_AREA = 0.75  # m^2, mean footprint of a generated obstacle (the sparse world's)
PIECES_PER_OBSTACLE = 4.0  # convex pieces per generated obstacle (the sparse world's)
FILE_PIECE_AREA = 0.15  # m^2 per mask rectangle of a world file (blob-like masks)
PROGRESS_SECONDS = 5.0  # builds estimated longer than this print their stages
GB = 1e9


class ResourceError(ConfigError):
    """A world too large for this machine's memory (or ``TerrainConfig.max_memory``)."""


@dataclass(frozen=True)
class WorldEstimate:
    """A world's estimated size and cost before it is built."""

    cells: int
    obstacles: int
    pieces: int
    memory: float
    """Bytes the world adds to the process (terrain, physics model, every robot's rasters)."""
    seconds: float
    """Seconds to build it (terrain, obstacles, physics model)."""

    def describe(self) -> str:
        """Return e.g. ``4,000,000 cells, ~19,000 obstacle pieces, ~3.0 GB, ~1 min``."""
        return (
            f"{self.cells:,} cells, ~{self.pieces:,} obstacle pieces, "
            f"~{self.memory / GB:.1f} GB, ~{_duration(self.seconds)} to build"
        )


def _duration(s: float) -> str:
    return f"{s:.0f} s" if s < 90 else f"{s / 60:.0f} min"


def estimate_world(
    size: tuple[float, float],
    resolution: float,
    fraction: float,
    robots: int = 1,
    from_file: bool = False,
    pieces: int | None = None,
) -> WorldEstimate:
    """Return the estimate of a ``size`` m world of ``resolution`` m cells with ``fraction``
    of its area under obstacles and ``robots`` robots; ``pieces`` is the exact number of
    obstacle pieces when known (a loaded world file's mask rectangles)."""
    rows, cols = round(size[1] / resolution), round(size[0] / resolution)
    cells = rows * cols
    area = fraction * size[0] * size[1]
    if from_file:
        n_pieces = int(pieces if pieces is not None else area / FILE_PIECE_AREA)
        obstacles = n_pieces
        seconds = cells * (CELL_SECONDS + FILE_CELL_SECONDS) + n_pieces * PIECE_SECONDS
    else:
        obstacles = int(area / OBSTACLE_AREA)
        n_pieces = int(pieces if pieces is not None else obstacles * PIECES_PER_OBSTACLE)
        seconds = cells * CELL_SECONDS + n_pieces * PIECE_SECONDS + obstacles * OBSTACLE_SECONDS
    memory = cells * (CELL_BYTES + ROBOT_CELL_BYTES * robots) + n_pieces * PIECE_BYTES
    return WorldEstimate(cells, obstacles, n_pieces, float(memory), float(seconds))


def available_memory() -> float:
    """Return the bytes this machine can give a process now (MemAvailable, else free pages)."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return float(line.split()[1]) * 1024
    except OSError:
        pass
    try:
        return float(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return float("inf")


def check_world(
    size: tuple[float, float],
    resolution: float,
    fraction: float,
    robots: int = 1,
    from_file: bool = False,
    pieces: int | None = None,
    max_memory: float | None = None,
) -> WorldEstimate:
    """Return the world's estimate, or raise ResourceError when it needs more memory than
    ``max_memory`` GB (None: what this machine has available now)."""
    est = estimate_world(size, resolution, fraction, robots, from_file, pieces)
    limit = available_memory() if max_memory is None else max_memory * GB
    if est.memory <= limit:
        return est
    where = "TerrainConfig.max_memory" if max_memory is not None else "available memory"
    if from_file:
        way = "resample the file to coarser cells or crop it"
    else:
        way = _coarser(size, resolution, fraction, robots, limit)
    raise ResourceError(
        f"TerrainConfig: the {size[0]:g} x {size[1]:g} m world at {resolution:g} m "
        f"({est.describe()}) needs more than the {limit / GB:.1f} GB of {where}; {way}, "
        "use a smaller TerrainConfig.size or fewer robots, or raise TerrainConfig.max_memory"
    )


def _coarser(
    size: tuple[float, float], resolution: float, fraction: float, robots: int, limit: float
) -> str:
    """Return advice naming the finest coarser resolution that fits ``limit`` bytes."""
    for res in (0.02, 0.05, 0.1, 0.2, 0.25, 0.5, 1.0):
        if res <= resolution or any(abs(round(s / res) * res - s) > 1e-6 for s in size):
            continue
        est = estimate_world(size, res, fraction, robots)
        if est.memory <= limit:
            return f"use a coarser TerrainConfig.resolution ({res:g} m: ~{est.memory / GB:.1f} GB)"
    return "use a coarser TerrainConfig.resolution"


class Stages:
    """One line per build stage on stderr (``fourcnet: world: ...``), for slow builds only."""

    def __init__(self, est: WorldEstimate | None, what: str = "world") -> None:
        self.on = est is not None and est.seconds > PROGRESS_SECONDS
        self._t0 = self._last = time.perf_counter()
        if self.on and est is not None:
            self._say(f"building the {what} (whole world: {est.describe()})")

    def done(self, stage: str) -> None:
        """Report that ``stage`` finished, with its seconds."""
        now = time.perf_counter()
        if self.on:
            self._say(f"{stage} in {now - self._last:.1f} s (total {now - self._t0:.1f} s)")
        self._last = now

    @staticmethod
    def _say(msg: str) -> None:
        print(f"fourcnet: world: {msg}", file=sys.stderr, flush=True)
