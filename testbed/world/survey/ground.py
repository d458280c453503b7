"""Ground and obstacles from a surface of heights, the same rules for every survey source.

A surface is one height per cell (a point cloud's low percentile, an elevation model's
value), NaN where nothing was surveyed. `classify`:

1. fills holes from the nearest surveyed cell up to ``max_hole`` away; cells farther out
   were never surveyed and are obstacles;
2. finds the ground: the largest region of cells joined by passable rises between
   4-neighbours (at most ``max_step``, or within ``max_slope`` over one cell). Tops of
   things (a box, a wall seen from above) stand apart from it behind a step;
3. fills the ground under everything else smoothly from the ground around it;
4. marks as obstacles the cells off the ground that stand more than ``max_step`` above or
   below it, and ground steeper than ``max_slope`` from one cell to the next.

A point cloud adds its own rule on top (`testbed.world.survey.points`): cells whose points
mostly stand above the ground. `close_pockets` (when asked) turns free cells that no path
joins to the largest free area into obstacles.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components
from scipy.sparse.linalg import spsolve

from testbed.world.survey.site import Site, SurveyOptions, free_components


@dataclass(frozen=True)
class Ground:
    """A classified surface."""

    heights: np.ndarray
    """float64 ground heights in metres (surveyed ground as measured, the rest filled)."""
    obstacles: np.ndarray
    """bool: off-ground cells standing apart, steep ground and unsurveyed cells."""
    ground: np.ndarray
    """bool: the cells of the ground region."""
    unsurveyed: np.ndarray
    """bool: cells farther than max_hole from any surveyed cell."""
    filled: int
    """Holes filled from a neighbour (cells)."""


def fill_holes(z: np.ndarray, max_hole_cells: float) -> tuple[np.ndarray, np.ndarray, int]:
    """Return ``(z with NaNs filled from the nearest value, unsurveyed mask, cells filled)``."""
    have = np.isfinite(z)
    dist, idx = ndimage.distance_transform_edt(~have, return_indices=True)
    filled = z[idx[0], idx[1]]
    unsurveyed = dist > max_hole_cells
    return filled, unsurveyed, int((~have & ~unsurveyed).sum())


def ground_region(z: np.ndarray, limit: float, usable: np.ndarray) -> np.ndarray:
    """Return the largest set of ``usable`` cells joined by 4-neighbour rises <= ``limit``."""
    rows, cols = z.shape
    ids = np.arange(rows * cols).reshape(rows, cols)
    pairs = []
    for a, b, za, zb, ua, ub in (
        (ids[:, :-1], ids[:, 1:], z[:, :-1], z[:, 1:], usable[:, :-1], usable[:, 1:]),
        (ids[:-1], ids[1:], z[:-1], z[1:], usable[:-1], usable[1:]),
    ):
        ok = (np.abs(za - zb) <= limit) & ua & ub
        pairs.append((a[ok], b[ok]))
    src = np.concatenate([p[0] for p in pairs])
    dst = np.concatenate([p[1] for p in pairs])
    graph = coo_matrix((np.ones(src.size, np.int8), (src, dst)), shape=(rows * cols,) * 2)
    _n, labels = connected_components(graph, directed=False)
    labels = labels.reshape(rows, cols)
    sizes = np.bincount(labels[usable], minlength=labels.max() + 1)
    if sizes.max() == 0:
        return np.zeros_like(usable)
    return (labels == int(sizes.argmax())) & usable


def inpaint(z: np.ndarray, known: np.ndarray) -> np.ndarray:
    """Return ``z`` with the cells outside ``known`` filled smoothly from the known ones: the
    harmonic fill (each filled cell the mean of its 4-neighbours, edges reflecting), which
    never overshoots the heights around a hole."""
    z = z.astype(np.float64)
    if known.all() or not known.any():
        return z
    rows, cols = z.shape
    unknown = ~known
    index = np.full(z.shape, -1, np.int64)
    index[unknown] = np.arange(int(unknown.sum()))
    n = int(unknown.sum())
    diag = np.zeros(n)
    rhs = np.zeros(n)
    src, dst = [], []
    for dr, dc in ((0, 1), (0, -1), (1, 0), (-1, 0)):
        r0, r1 = max(0, -dr), rows - max(0, dr)
        c0, c1 = max(0, -dc), cols - max(0, dc)
        here = unknown[r0:r1, c0:c1]
        there_idx = index[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        there_known = known[r0 + dr : r1 + dr, c0 + dc : c1 + dc]
        me = index[r0:r1, c0:c1][here]
        np.add.at(diag, me, 1.0)
        k = there_known[here]
        np.add.at(rhs, me[k], z[r0 + dr : r1 + dr, c0 + dc : c1 + dc][here][k])
        src.append(me[~k])
        dst.append(there_idx[here][~k])
    i = np.concatenate(src)
    j = np.concatenate(dst)
    rows_ = np.r_[np.arange(n), i]
    cols_ = np.r_[np.arange(n), j]
    values = np.concatenate([diag, -np.ones(i.size)])
    lap = coo_matrix((values, (rows_, cols_)), shape=(n, n)).tocsr()
    out = z.copy()
    out[unknown] = spsolve(lap, rhs)
    return out


def steep(heights: np.ndarray, resolution: float, max_slope: float) -> np.ndarray:
    """Return cells with a rise to a 4-neighbour steeper than ``max_slope`` degrees."""
    limit = resolution * math.tan(math.radians(max_slope))
    out = np.zeros(heights.shape, bool)
    dx = np.abs(np.diff(heights, axis=1)) > limit
    dy = np.abs(np.diff(heights, axis=0)) > limit
    out[:, :-1] |= dx
    out[:, 1:] |= dx
    out[:-1] |= dy
    out[1:] |= dy
    return out


def classify(surface: np.ndarray, resolution: float, opts: SurveyOptions) -> Ground:
    """Return the Ground of ``surface`` (metres, NaN = no data) under ``opts``'s rules."""
    z, unsurveyed, filled = fill_holes(surface, opts.max_hole / resolution)
    region = ground_region(z, opts.rise_limit(resolution), ~unsurveyed)
    heights = inpaint(z, region)
    raised = ~region & ~unsurveyed & (np.abs(z - heights) > opts.max_step)
    obstacles = raised | unsurveyed | steep(heights, resolution, opts.max_slope)
    return Ground(heights, obstacles, region, unsurveyed, filled)


def close_pockets(obstacles: np.ndarray) -> tuple[np.ndarray, int]:
    """Return ``(obstacles with every free cell outside the largest free area added, count)``."""
    labels, sizes = free_components(obstacles)
    if sizes.max() == 0:
        return obstacles, 0
    pockets = (labels != int(sizes.argmax())) & ~obstacles
    return obstacles | pockets, int(pockets.sum())


def make_site(
    path: Path,
    heights: np.ndarray,
    obstacles: np.ndarray,
    resolution: float,
    corner: tuple[float, float, float],
    opts: SurveyOptions,
    notes: list[str],
) -> Site:
    """Return the Site of classified ``heights`` and ``obstacles``: pockets closed when asked,
    heights shifted so the lowest cell is 0 (the shift recorded in the origin's z).
    ``corner`` is ``(x, y, yaw)`` of the grid's south-west corner in the source's frame."""
    if opts.close_pockets:
        obstacles, pockets = close_pockets(obstacles)
        notes.append(f"{pockets} free cells cut off from the largest free area made obstacles")
    base = float(heights.min())
    return Site(
        source=path,
        heights=(heights - base).astype(np.float32),
        obstacles=np.asarray(obstacles, bool),
        resolution=float(resolution),
        origin=(float(corner[0]), float(corner[1]), base, float(corner[2])),
        notes=tuple(notes),
    )
