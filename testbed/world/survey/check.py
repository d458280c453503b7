"""Whether a surveyed site can hold a trial: relief, extent, cell size and room for the team.

Kept apart from the readers: it places Jackals (`testbed.world.starts`), which imports the
MuJoCo entity, while `testbed.world.terrain_file` reads surveys without MuJoCo.
"""

from __future__ import annotations

import math

import numpy as np

from testbed.core.config import check_range
from testbed.core.maps import Z_MAX, GridMap
from testbed.world.jackal import BODY_RADIUS
from testbed.world.starts import MIN_SEPARATION, free_start_cells
from testbed.world.survey.site import Site, fail, free_components
from testbed.world.terrain_file import HEIGHT_TOLERANCE, RESOLUTION_RANGE, SIZE_RANGE


def check_site(site: Site, robots: int, z_max: float = Z_MAX) -> None:
    """Raise ConfigError naming the file and the problem when ``site`` cannot hold a trial
    of ``robots`` Jackals: relief over z_max, extent or cell size out of range, or fewer
    than ``robots`` start cells 1 m apart in its largest free area."""
    path = site.source
    check_range("world import", "robots", robots, 1, None, integer=True)
    relief = float(site.heights.max())
    if relief > z_max + HEIGHT_TOLERANCE:  # within it, loading clips to z_max
        raise fail(
            path,
            f"ground relief {relief:.3f} m exceeds z_max {z_max:g} m; pass --z-max "
            f"{math.ceil(relief * 100) / 100:g} (and terrain.z_max in the trial), or crop",
        )
    res = site.resolution
    if not RESOLUTION_RANGE[0] <= res <= min(RESOLUTION_RANGE[1], BODY_RADIUS):
        raise fail(
            path,
            f"cells of {res:g} m cannot resolve the gaps a Jackal (body radius {BODY_RADIUS} m) "
            f"drives through; use --resolution between {RESOLUTION_RANGE[0]} and {BODY_RADIUS}",
        )
    for axis, extent in zip("xy", site.size, strict=True):
        if not SIZE_RANGE[0] <= extent <= SIZE_RANGE[1]:
            raise fail(
                path,
                f"site {axis} extent {extent:g} m is outside [{SIZE_RANGE[0]:g}, "
                f"{SIZE_RANGE[1]:g}] m; crop it (--crop) or survey a larger area",
            )
    labels, sizes = free_components(site.obstacles)
    grid = GridMap(heights=site.heights, obstacles=site.obstacles, resolution=res, z_max=z_max)
    starts = free_start_cells(grid) & (labels == int(sizes.argmax()))
    placed = _spread(grid.cell_to_world(np.argwhere(starts)), robots, MIN_SEPARATION)
    if placed < robots:
        area = float(sizes.max()) * res**2
        raise fail(
            path,
            f"--robots {robots} do not fit: the largest free area ({area:.1f} m^2, "
            f"{site.obstacles.mean():.0%} of the site is obstacle) holds {placed} start "
            f"place(s) {MIN_SEPARATION:g} m apart; use fewer robots, a larger crop or a "
            "higher --max-step/--max-slope",
        )


def _spread(xy: np.ndarray, n: int, separation: float) -> int:
    """Return how many of ``n`` points farthest-point sampling places ``separation`` apart."""
    if len(xy) == 0:
        return 0
    chosen = [xy[0]]
    dist = np.linalg.norm(xy - xy[0], axis=1)
    while len(chosen) < n:
        k = int(dist.argmax())
        if dist[k] < separation:
            break
        chosen.append(xy[k])
        dist = np.minimum(dist, np.linalg.norm(xy - xy[k], axis=1))
    return len(chosen)
