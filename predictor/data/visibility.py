"""Line-of-sight LiDAR discs on a grid: what an exploring robot sees along its path.

A beam leaves the centre of the robot's cell and marches outwards; every cell it enters
within the LiDAR range is observed, up to and including the first obstacle cell it enters
(the cell the beam hits), and nothing behind it. The world's edge stops a beam (walls fence
the world). Because every pose is a cell centre, the cells a beam crosses relative to its
pose are the same everywhere: `beam_table` computes them once (exact up to 1/200 of a cell,
the sampling step of the beam), and `observe_along` looks up a whole batch of poses at once.

This mirrors `testbed.world.mapping` (cells a beam passes over are observed; the cell hit on an
obstacle becomes obstacle) on the dataset's coarser grid, without MuJoCo.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import numpy as np

_MARCH_STEP = 0.005  # cells between beam samples when building the table
_CHUNK = 48  # poses looked up per vectorised batch


@dataclass(frozen=True)
class BeamTable:
    """The cells each beam of a disc crosses, relative to the pose cell, nearest first.

    offsets: int32 ``[rays, K, 2]`` of ``(d_row, d_col)``; ``offsets[:, 0]`` is the pose cell.
    valid: bool ``[rays, K]``; False pads the shorter beams to K.
    range_cells: the LiDAR range in cells (every listed cell is entered within it).
    """

    offsets: np.ndarray
    valid: np.ndarray
    range_cells: float


@lru_cache(maxsize=8)
def beam_table(range_cells: float, rays: int) -> BeamTable:
    """Return the `BeamTable` of `rays` beams (angles ``2 pi i / rays``) of range `range_cells`."""
    if range_cells <= 0 or rays < 1:
        raise ValueError(
            f"beam_table needs range_cells > 0 and rays >= 1, got {range_cells}, {rays}"
        )
    t = np.arange(0.0, range_cells + 1e-12, _MARCH_STEP)
    ang = 2.0 * np.pi * np.arange(rays) / rays
    # Pose at the centre (0.5, 0.5) of its own cell, in cell units, (row, col) = (y, x).
    rr = np.floor(0.5 + np.sin(ang)[:, None] * t[None, :]).astype(np.int32)
    cc = np.floor(0.5 + np.cos(ang)[:, None] * t[None, :]).astype(np.int32)
    beams = []
    for r, c in zip(rr, cc, strict=True):
        change = np.ones(len(r), dtype=bool)
        change[1:] = (r[1:] != r[:-1]) | (c[1:] != c[:-1])
        beams.append(np.stack([r[change], c[change]], axis=1))
    k = max(len(b) for b in beams)
    offsets = np.zeros((rays, k, 2), dtype=np.int32)
    valid = np.zeros((rays, k), dtype=bool)
    for i, b in enumerate(beams):
        offsets[i, : len(b)] = b
        offsets[i, len(b) :] = b[-1]
        valid[i, : len(b)] = True
    offsets.setflags(write=False)
    valid.setflags(write=False)
    return BeamTable(offsets=offsets, valid=valid, range_cells=float(range_cells))


def visible_cells(obstacles: np.ndarray, poses: np.ndarray, table: BeamTable) -> np.ndarray:
    """Return bool ``[P, rays, K]``: which table cells each pose ``[P, (row, col)]`` observes.

    A beam observes its cells up to and including the first obstacle cell; a cell outside
    the grid stops it unobserved.
    """
    return _cast(obstacles, poses, table)[0]


def _cast(
    obstacles: np.ndarray, poses: np.ndarray, table: BeamTable
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(visible bool [P, rays, K], flat cell index int32 [P, rays, K])``."""
    rows, cols = obstacles.shape
    cells = np.asarray(poses, dtype=np.int32)[:, None, None, :] + table.offsets[None]
    r, c = cells[..., 0], cells[..., 1]
    inside = (r >= 0) & (r < rows) & (c >= 0) & (c < cols) & table.valid[None]
    flat = np.clip(r, 0, rows - 1) * cols + np.clip(c, 0, cols - 1)
    hit = obstacles.reshape(-1)[flat] & inside
    stop = hit | ~inside
    k = table.offsets.shape[1]
    first = np.where(stop.any(axis=-1), stop.argmax(axis=-1), k)[..., None]  # [P, rays, 1]
    idx = np.arange(k)[None, None, :]
    return ((idx < first) & inside) | ((idx == first) & hit), flat


def observe_along(
    obstacles: np.ndarray,
    poses: np.ndarray,
    table: BeamTable,
    observed: np.ndarray,
    target_cells: int,
) -> int:
    """Return how many poses were used: discs are added in order until ``target_cells`` seen.

    `observed` (bool ``[rows, cols]``) is updated in place with the union of the discs of
    ``poses[:n]``, where ``n`` is the first count at which the observed cell count reaches
    `target_cells` (or all poses if it never does).
    """
    if not observed.flags.c_contiguous or observed.shape != obstacles.shape:
        raise ValueError(
            "observe_along: observed must be a C-contiguous array shaped like obstacles"
        )
    flat_obs = observed.reshape(-1)  # a view: updates land in `observed`
    seen = int(flat_obs.sum())
    if seen >= target_cells or len(poses) == 0:
        return 0
    poses = np.asarray(poses, dtype=np.int64)
    for c0 in range(0, len(poses), _CHUNK):
        chunk = poses[c0 : c0 + _CHUNK]
        vis, flat = _cast(obstacles, chunk, table)
        pose_id = np.broadcast_to(np.arange(len(chunk))[:, None, None], vis.shape)[vis]
        flat = flat[vis]
        new = ~flat_obs[flat]
        flat, pose_id = flat[new], pose_id[new]
        flat_obs[flat] = True
        total = int(flat_obs.sum())
        if total < target_cells:  # the whole chunk fits under the target: no ordering needed
            seen = total
            continue
        flat_obs[flat] = False  # only new cells were set, so this restores the state
        # Entries are pose-major, so a cell's first occurrence is the pose that first sees it.
        uniq, first = np.unique(flat, return_index=True)
        owner = pose_id[first]
        gained = np.cumsum(np.bincount(owner, minlength=len(chunk)))
        last = int(np.nonzero(seen + gained >= target_cells)[0][0])
        flat_obs[uniq[owner <= last]] = True
        return c0 + last + 1
    return len(poses)
