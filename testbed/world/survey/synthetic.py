"""A LiDAR-style survey of a testbed world: the point cloud a user would bring of a real site.

`survey_points` samples the ground the robots drive on (`GridMap.height_at`) and the
obstacles as solid prisms: their flat tops and their sides up to their height, each point
with Gaussian noise. Importing the cloud (`testbed.world.survey.read_site`) should give the
world back; the tests and ``runs/worlds/make_surveyed_site.py`` use it.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from testbed.world.obstacles import rasterize
from testbed.world.terrain import Terrain

SUBCELLS = 8  # obstacle footprints are looked up on a grid this much finer than the world's


def survey_points(
    terrain: Terrain,
    rng: np.random.Generator,
    density: float = 2000.0,
    noise: float = 0.01,
    side_share: float = 0.15,
) -> np.ndarray:
    """Return ``[n, 3]`` points (x, y, z metres, world frame) of ``terrain``.

    ``density``: points per square metre over the whole site; ``noise``: standard deviation
    in metres added to every coordinate; ``side_share``: extra points on the obstacles'
    sides, as a share of the points that fell on their tops.
    """
    grid = terrain.grid
    w, h = grid.size
    n = int(density * w * h)
    xy = rng.uniform((0.0, 0.0), (w, h), size=(n, 2))
    fine = grid.resolution / SUBCELLS
    shape = (grid.shape[0] * SUBCELLS, grid.shape[1] * SUBCELLS)
    top = np.full(shape, np.nan)
    for ob in terrain.obstacles:
        top[rasterize([ob], shape, fine)] = ob.z_top
    rc = np.minimum((xy[:, ::-1] / fine).astype(np.int64), np.array(shape) - 1)
    z = grid.height_at(xy)
    on_top = top[rc[:, 0], rc[:, 1]]
    hit = np.isfinite(on_top)
    z = np.where(hit, on_top, z)
    edge = np.isfinite(top) & ~ndimage.binary_erosion(np.isfinite(top))
    cells = np.argwhere(edge)
    n_side = int(side_share * hit.sum())
    if len(cells) and n_side:
        pick = cells[rng.integers(0, len(cells), n_side)]
        sxy = (pick[:, ::-1] + rng.uniform(0.0, 1.0, (n_side, 2))) * fine
        ground = grid.height_at(sxy)
        sz = ground + rng.uniform(0.0, 1.0, n_side) * (top[pick[:, 0], pick[:, 1]] - ground)
        xy = np.vstack([xy, sxy])
        z = np.concatenate([z, sz])
    pts = np.column_stack([xy, z])
    return pts + rng.normal(0.0, noise, pts.shape)
