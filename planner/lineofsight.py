"""What a robot's LiDAR would newly see along a path: line-of-sight ray casting on a belief.

The information gain of the ``visibility`` utility (`planner.visibility`; MapEx-style, Ho et
al. 2025): from viewpoints sampled along a candidate path and at its goal, every cell within
the sensing range whose line of sight is not blocked by a believed obstacle is seen; the gain
is the sum of a per-cell weight (unobserved x traversability x uncertainty, teammate-covered
cells discounted) over the union of the cells seen, in square metres. Predicted obstacles occlude,
so a better map gives a better estimate of what a path reveals.

Lines of sight come from one table per sensing radius: for every cell offset in the disc, the
offsets of the cells its line passes through (sampled every quarter cell). A viewpoint first
keeps the disc cells with positive weight, so near the robot (mostly observed) almost no line
is tested. `visible_reference` is the slow per-line twin the tests compare against.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

_SUBSTEP = 0.25  # cells between samples along a line of sight


@lru_cache(maxsize=16)
def sight_lines(radius_cells: float) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(targets int[K, 2], lines int[K, L, 2])`` row/col offsets for a disc.

    `targets` are the cells whose centre lies within `radius_cells` of the origin cell's
    centre (the origin excluded); ``lines[k]`` are the cells strictly between the origin and
    ``targets[k]`` that its centre-to-centre segment passes, padded with the origin (0, 0),
    which never occludes.
    """
    r = int(math.floor(radius_cells))
    rr, cc = np.mgrid[-r : r + 1, -r : r + 1]
    inside = (rr**2 + cc**2 <= radius_cells**2) & ((rr != 0) | (cc != 0))
    targets = np.stack([rr[inside], cc[inside]], axis=1).astype(np.int64)
    lines: list[list[tuple[int, int]]] = []
    for dr, dc in targets:
        n = max(1, int(math.ceil(math.hypot(dr, dc) / _SUBSTEP)))
        t = np.arange(1, n) / n
        pts = np.stack([np.rint(t * dr), np.rint(t * dc)], axis=1).astype(np.int64)
        seen: list[tuple[int, int]] = []
        for p in map(tuple, pts):
            if p != (0, 0) and p != (int(dr), int(dc)) and (not seen or seen[-1] != p):
                seen.append(p)
        lines.append(seen)
    length = max(1, max((len(x) for x in lines), default=0))  # no targets under 1 cell
    table = np.zeros((len(lines), length, 2), dtype=np.int64)
    for k, cells in enumerate(lines):
        if cells:
            table[k, : len(cells)] = cells
    return targets, table


@lru_cache(maxsize=16)
def _disc(radius_cells: float) -> np.ndarray:
    """Return a bool ``[2r + 1, 2r + 1]`` disc, r = floor(radius): `sight_lines`'s targets and
    the origin (what `visible` can return around a viewpoint)."""
    targets, _ = sight_lines(radius_cells)
    r = int(math.floor(radius_cells))
    disc = np.zeros((2 * r + 1, 2 * r + 1), dtype=bool)
    disc[targets[:, 0] + r, targets[:, 1] + r] = True
    disc[r, r] = True
    return disc


@lru_cache(maxsize=32)
def _flat_table(radius_cells: float, cols: int) -> tuple[np.ndarray, np.ndarray, int]:
    """Return `sight_lines`'s offsets flattened for a grid of `cols` columns.

    ``(flat targets int[K], flat lines int[K, L], r)``: ``row * cols + col`` of each offset,
    so one gather on the raveled grid tests every line; `r` is the disc's reach in cells.
    """
    targets, lines = sight_lines(radius_cells)
    flat_targets = targets[:, 0] * cols + targets[:, 1]
    flat_lines = lines[..., 0] * cols + lines[..., 1]
    return flat_targets, flat_lines, int(math.floor(radius_cells))


def visible(
    occluders: np.ndarray, view: tuple[int, int], radius_cells: float, candidates: np.ndarray
) -> np.ndarray:
    """Return flat indices of the cells of `candidates` seen from `view` (bool mask in, ids out).

    `occluders` is a bool ``[H, W]`` mask of cells that block sight (they are seen themselves);
    `candidates` a bool ``[H, W]`` mask of the cells worth testing (e.g. positive weight); only
    those within `radius_cells` of `view` are tested.
    """
    rows, cols = occluders.shape
    flat_targets, flat_lines, r = _flat_table(float(radius_cells), cols)
    r0, c0 = int(view[0]), int(view[1])
    base = r0 * cols + c0
    cand = np.ravel(candidates)
    if r <= r0 < rows - r and r <= c0 < cols - r:  # the whole disc lies inside the grid
        keep = np.flatnonzero(cand[base + flat_targets])
    else:
        targets, _ = sight_lines(float(radius_cells))  # cached: the offsets' rows and columns
        tr = targets[:, 0] + r0
        tc = targets[:, 1] + c0
        inb = np.flatnonzero((tr >= 0) & (tr < rows) & (tc >= 0) & (tc < cols))
        keep = inb[cand[base + flat_targets[inb]]]
    if keep.size == 0:
        return np.zeros(0, dtype=np.int64)
    # A line between two in-bounds cells stays in bounds (the grid is convex).
    blocked = np.ravel(occluders)[base + flat_lines[keep]].any(axis=1)
    return base + flat_targets[keep[~blocked]]


def visible_reference(
    occluders: np.ndarray, view: tuple[int, int], radius_cells: float
) -> np.ndarray:
    """Return sorted flat indices of cells seen from `view`, marching each line (slow twin)."""
    rows, cols = occluders.shape
    out = []
    r = int(math.floor(radius_cells))
    for dr in range(-r, r + 1):
        for dc in range(-r, r + 1):
            if (dr, dc) == (0, 0) or dr * dr + dc * dc > radius_cells**2:
                continue
            tr, tc = view[0] + dr, view[1] + dc
            if not (0 <= tr < rows and 0 <= tc < cols):
                continue
            n = max(1, int(math.ceil(math.hypot(dr, dc) / _SUBSTEP)))
            ok = True
            for k in range(1, n):
                pr = int(np.rint(k / n * dr)) + view[0]
                pc = int(np.rint(k / n * dc)) + view[1]
                if (pr, pc) in ((view[0], view[1]), (tr, tc)):
                    continue
                if occluders[pr, pc]:
                    ok = False
                    break
            if ok:
                out.append(tr * cols + tc)
    return np.array(sorted(out), dtype=np.int64)


def viewpoints(cells: np.ndarray, step_cells: float) -> np.ndarray:
    """Return int ``[M, 2]`` path cells spaced about `step_cells` apart, first and last kept."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    if cells.shape[0] <= 1:
        return cells
    step = cells[1:] - cells[:-1]
    arc = np.empty(cells.shape[0])
    arc[0] = 0.0
    np.cumsum(np.hypot(step[:, 0], step[:, 1]), out=arc[1:])
    marks = np.arange(0.0, arc[-1], step_cells)
    # Marks lie below arc[-1], so their indices are sorted and below the last cell's: the
    # sorted unique indices are the first of each run, then the last cell.
    idx = np.append(np.searchsorted(arc, marks), cells.shape[0] - 1)
    first = np.empty(idx.shape[0], dtype=bool)
    first[0] = True
    np.not_equal(idx[1:], idx[:-1], out=first[1:])
    return cells[idx[first]]


class SweepGain:
    """Gain of paths on one belief: a cache of what each viewpoint cell sees.

    weights: float ``[H, W]`` >= 0, the value of seeing each cell (0 for known cells).
    occluders: bool ``[H, W]`` cells that block sight (believed obstacles).
    radius_cells: sensing range in cells. cell_area: square metres per cell.
    """

    def __init__(
        self, weights: np.ndarray, occluders: np.ndarray, radius_cells: float, cell_area: float
    ) -> None:
        self.weights = np.asarray(weights, dtype=np.float64)
        self.occluders = np.asarray(occluders, dtype=bool)
        self.radius = float(radius_cells)
        self.cell_area = float(cell_area)
        self._positive = self.weights > 0
        self._flat = self.weights.ravel()
        self._cache: dict[int, np.ndarray] = {}

    def seen_from(self, cell: tuple[int, int]) -> np.ndarray:
        """Return flat indices of positive-weight cells visible from `cell` (cached)."""
        key = int(cell[0]) * self.weights.shape[1] + int(cell[1])
        hit = self._cache.get(key)
        if hit is None:
            hit = visible(self.occluders, (int(cell[0]), int(cell[1])), self.radius, self._positive)
            self._cache[key] = hit
        return hit

    def upper_bound(self, views: np.ndarray) -> float:
        """Return a bound (m^2) that `gain(views)` cannot exceed, without casting a ray.

        It is the weight of the union of the viewpoints' sensing discs, as if nothing
        occluded: every cell `seen_from` a viewpoint lies in its disc. A small relative slack
        keeps the bound above the gain's own rounding.
        """
        views = np.asarray(views, dtype=np.int64).reshape(-1, 2)
        if views.shape[0] == 0:
            return 0.0
        disc = _disc(self.radius)
        r = disc.shape[0] // 2
        rows, cols = self.weights.shape
        top, left = max(0, int(views[:, 0].min()) - r), max(0, int(views[:, 1].min()) - r)
        bottom = min(rows, int(views[:, 0].max()) + r + 1)
        right = min(cols, int(views[:, 1].max()) + r + 1)
        union = np.zeros((bottom - top, right - left), dtype=bool)
        for vr, vc in views.tolist():
            r0, r1 = max(top, vr - r), min(bottom, vr + r + 1)
            c0, c1 = max(left, vc - r), min(right, vc + r + 1)
            union[r0 - top : r1 - top, c0 - left : c1 - left] |= disc[
                r0 - vr + r : r1 - vr + r, c0 - vc + r : c1 - vc + r
            ]
        inside = self.weights[top:bottom, left:right]
        return float(inside[union].sum()) * self.cell_area * (1.0 + 1e-6) + 1e-12

    def gain(self, views: np.ndarray) -> float:
        """Return the summed weight (m^2) of the union of cells seen from the `views` cells."""
        parts = [self.seen_from((int(r), int(c))) for r, c in np.asarray(views).reshape(-1, 2)]
        parts = [p for p in parts if p.size]
        if not parts:
            return 0.0
        # A mask selects the union in ascending index order, as np.unique would, so the sum
        # is the same to the bit, without the sort.
        union = np.zeros(self._flat.size, dtype=bool)
        union[np.concatenate(parts)] = True
        return float(self._flat[union].sum() * self.cell_area)
