"""Grid maps shared by every package: heights, obstacles and the map image of DESIGN.md.

Frames: world x east, y north, metres. Grid index ``[row, col] = [y, x]``; the centre of
cell ``(row, col)`` is ``origin + (col + 0.5, row + 0.5) * resolution``.

This module is numpy-only so `planner/` and `predictor/` can import it on a real robot.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

Z_MAX = 0.3  # m, default terrain elevation range [0, Z_MAX]
OBSTACLE_HEIGHT = 0.7  # m, obstacles are not traversable
TERRAIN_SCALE = 0.6  # terrain image value = TERRAIN_SCALE * z / z_max
OBSTACLE_VALUE = 1.0  # image value of an obstacle cell
OBSTACLE_THRESHOLD = 0.8  # image value above which a cell is an obstacle (ground truth)


@dataclass(frozen=True)
class GridMap:
    """A metric grid: terrain heights (m) plus an obstacle mask.

    heights: float32 ``[rows, cols]`` in metres, within ``[0, z_max]``.
    obstacles: bool ``[rows, cols]``, True where an obstacle stands.
    resolution: cell edge in metres.
    origin: world ``(x, y)`` in metres of the grid's lower-left corner.
    z_max: the elevation range the image is normalised by, metres.
    """

    heights: np.ndarray
    obstacles: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    z_max: float = Z_MAX

    def __post_init__(self) -> None:
        if self.heights.ndim != 2:
            raise ValueError(f"GridMap.heights must be 2-D, got shape {self.heights.shape}")
        if self.obstacles.shape != self.heights.shape:
            raise ValueError(
                f"GridMap.obstacles shape {self.obstacles.shape} != heights shape "
                f"{self.heights.shape}"
            )
        if not self.resolution > 0:
            raise ValueError(f"GridMap.resolution must be > 0 m, got {self.resolution}")
        if not self.z_max > 0:
            raise ValueError(f"GridMap.z_max must be > 0 m, got {self.z_max}")

    @property
    def shape(self) -> tuple[int, int]:
        """Return ``(rows, cols)``."""
        return self.heights.shape  # type: ignore[return-value]

    @property
    def size(self) -> tuple[float, float]:
        """Return the world extent ``(width_x, height_y)`` in metres."""
        rows, cols = self.shape
        return cols * self.resolution, rows * self.resolution

    def world_to_cell(self, xy: np.ndarray) -> np.ndarray:
        """Return integer ``[..., (row, col)]`` of world points ``[..., (x, y)]`` (unclipped)."""
        xy = np.asarray(xy, dtype=np.float64)
        col = np.floor((xy[..., 0] - self.origin[0]) / self.resolution).astype(np.int64)
        row = np.floor((xy[..., 1] - self.origin[1]) / self.resolution).astype(np.int64)
        return np.stack([row, col], axis=-1)

    def cell_to_world(self, rc: np.ndarray) -> np.ndarray:
        """Return world ``[..., (x, y)]`` in metres of cell centres ``[..., (row, col)]``."""
        rc = np.asarray(rc, dtype=np.float64)
        x = self.origin[0] + (rc[..., 1] + 0.5) * self.resolution
        y = self.origin[1] + (rc[..., 0] + 0.5) * self.resolution
        return np.stack([x, y], axis=-1)

    def in_bounds(self, rc: np.ndarray) -> np.ndarray:
        """Return a bool mask of which ``[..., (row, col)]`` lie inside the grid."""
        rc = np.asarray(rc)
        rows, cols = self.shape
        return (rc[..., 0] >= 0) & (rc[..., 0] < rows) & (rc[..., 1] >= 0) & (rc[..., 1] < cols)

    def height_at(self, xy: np.ndarray) -> np.ndarray:
        """Return terrain height in metres at world points ``[..., (x, y)]``.

        Heights are the vertices at cell centres; between them the surface is linear on the
        two triangles of each square split along its (row, col) -> (row + 1, col + 1)
        diagonal, the triangulation MuJoCo's heightfield uses, so this is exactly the ground
        the robots drive on. Points outside the centres' hull are clamped to the edge.
        """
        xy = np.asarray(xy, dtype=np.float64)
        rows, cols = self.shape
        fc = np.clip((xy[..., 0] - self.origin[0]) / self.resolution - 0.5, 0.0, cols - 1.0)
        fr = np.clip((xy[..., 1] - self.origin[1]) / self.resolution - 0.5, 0.0, rows - 1.0)
        c0 = np.clip(np.floor(fc).astype(np.int64), 0, max(cols - 2, 0))
        r0 = np.clip(np.floor(fr).astype(np.int64), 0, max(rows - 2, 0))
        c1 = np.minimum(c0 + 1, cols - 1)
        r1 = np.minimum(r0 + 1, rows - 1)
        tx = fc - c0
        ty = fr - r0
        h = self.heights.astype(np.float64)
        a, b, c, d = h[r0, c0], h[r0, c1], h[r1, c0], h[r1, c1]
        lower = a + tx * (b - a) + ty * (d - b)  # triangle (a, b, d), where tx >= ty
        upper = a + ty * (c - a) + tx * (d - c)  # triangle (a, c, d)
        return np.where(tx >= ty, lower, upper)

    def image(self) -> np.ndarray:
        """Return the map image of DESIGN.md: float32 in [0, 1], obstacles = 1."""
        return heights_to_image(self.heights, self.obstacles, self.z_max)


def heights_to_image(
    heights: np.ndarray, obstacles: np.ndarray, z_max: float = Z_MAX
) -> np.ndarray:
    """Return the float32 map image: terrain ``0.6 * z / z_max``, obstacle cells ``1.0``."""
    img = (TERRAIN_SCALE * np.clip(heights, 0.0, z_max) / z_max).astype(np.float32)
    img[np.asarray(obstacles, dtype=bool)] = OBSTACLE_VALUE
    return img


def image_to_heights(
    image: np.ndarray, threshold: float = OBSTACLE_THRESHOLD, z_max: float = Z_MAX
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(heights in m, obstacle mask)`` decoded from a map image.

    Cells above ``threshold`` are obstacles; their height is reported as ``z_max``.
    """
    image = np.asarray(image, dtype=np.float32)
    obstacles = image > threshold
    heights = np.clip(image / TERRAIN_SCALE, 0.0, 1.0) * z_max
    heights = np.where(obstacles, z_max, heights).astype(np.float32)
    return heights, obstacles


NPE_EMPTY_FILL = 0.3
"""Image value NPE assumes for unobserved cells when nothing observed is terrain."""


def npe_fill(image: np.ndarray, observed: np.ndarray) -> float:
    """Return the image value NPE assumes for every unobserved cell of one map: the mean of
    the observed terrain cells (flat free ground at the robot's typical height), or
    `NPE_EMPTY_FILL` when no observed cell is terrain."""
    terrain = np.asarray(observed, dtype=bool) & (image <= OBSTACLE_THRESHOLD)
    return float(image[terrain].mean()) if terrain.any() else NPE_EMPTY_FILL
