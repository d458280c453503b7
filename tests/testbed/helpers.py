"""Small hand-built worlds for the testbed tests."""

from __future__ import annotations

import numpy as np

from testbed.core.maps import GridMap
from testbed.world.obstacles import Obstacle, rasterize
from testbed.world.terrain import Terrain


def box_piece(x0: float, y0: float, x1: float, y1: float) -> np.ndarray:
    """Return the CCW polygon of an axis-aligned rectangle in metres."""
    return np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]], dtype=np.float64)


def hand_terrain(
    size: float = 10.0,
    res: float = 0.1,
    heights: np.ndarray | None = None,
    pieces: list[np.ndarray] | None = None,
) -> Terrain:
    """Return a Terrain of ``size`` m square with the given heights and box obstacles."""
    n = round(size / res)
    h = np.zeros((n, n), np.float32) if heights is None else heights.astype(np.float32)
    obs = ()
    if pieces:
        obs = (
            Obstacle(kind="bed", pieces=tuple(pieces), z_bottom=-0.05, z_top=float(h.max()) + 0.7),
        )
    mask = rasterize(list(obs), h.shape, res)
    return Terrain(grid=GridMap(heights=h, obstacles=mask, resolution=res), obstacles=obs, seed=0)


def hill(
    size: float = 10.0, res: float = 0.1, centre=(5.0, 5.0), height: float = 0.3, sigma: float = 1.2
) -> np.ndarray:
    """Return heights (m) of a Gaussian hill ``height`` m tall."""
    n = round(size / res)
    c = (np.arange(n) + 0.5) * res
    x, y = np.meshgrid(c, c)
    return height * np.exp(-((x - centre[0]) ** 2 + (y - centre[1]) ** 2) / (2 * sigma**2))
