"""Slow reference twins for the dataset tests: line of sight re-derived cell by cell."""

from __future__ import annotations

import numpy as np

_STEP = 0.05  # cells between samples along a sight line


def _square_distance(poses: np.ndarray, cell: np.ndarray) -> np.ndarray:
    """Return the distance in cells from each pose's cell centre to the nearest point of `cell`."""
    centre = poses + 0.5
    lo, hi = cell.astype(float), cell + 1.0
    d = np.maximum(np.maximum(lo - centre, 0.0), centre - hi)
    return np.hypot(d[:, 0], d[:, 1])


def _clear(obstacles: np.ndarray, poses: np.ndarray, cell: np.ndarray, targets: np.ndarray) -> bool:
    """Return whether some pose sees some target point of `cell` without crossing an obstacle."""
    start = poses[:, None, :] + 0.5  # [P, 1, 2]
    for t in targets:  # [2] point offsets inside the cell
        end = cell + t
        span = end[None, None, :] - start
        n = int(np.ceil(np.abs(span).max() / _STEP)) + 1
        s = np.linspace(0.0, 1.0, n)[None, :, None]
        pts = np.floor(start + s * span).astype(int)  # [P, n, 2]
        other = (pts[..., 0] != cell[0]) | (pts[..., 1] != cell[1])
        blocked = obstacles[pts[..., 0], pts[..., 1]] & other
        if (~blocked.any(axis=1)).any():
            return True
    return False


def sight_violations(
    obstacles: np.ndarray, own_path: np.ndarray, observed: np.ndarray, range_cells: float
) -> tuple[int, int]:
    """Return ``(cells out of range of every pose, cells with no clear sight line)``.

    A cell is in range of a pose when the nearest point of the cell lies within
    `range_cells` of the pose's cell centre; its sight is clear when a straight segment from
    such a pose to the cell's centre (or, failing that, to one of 25 points inside it)
    crosses no obstacle cell but the cell itself.
    """
    poses = np.argwhere(own_path)
    grid = (np.arange(5) + 0.5) / 5.0
    inner = np.stack(np.meshgrid(grid, grid, indexing="ij"), axis=-1).reshape(-1, 2)
    centre = np.array([[0.5, 0.5]])
    far = blind = 0
    for cell in np.argwhere(observed):
        near = poses[_square_distance(poses, cell) <= range_cells + 1e-9]
        if not len(near):
            far += 1
        elif not (_clear(obstacles, near, cell, centre) or _clear(obstacles, near, cell, inner)):
            blind += 1
    return far, blind
