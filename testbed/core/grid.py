"""Energy-optimal 8-connected grid paths (the paper's A* global planner, Section IV.C).

A move from cell ``a`` to a neighbour ``b`` costs the Eq. 1 energy of that move::

    distance_cost * step_length_m + climb_cost * max(0, h[b] - h[a])

so edge weights are directional (climbing costs, descending is free). A node-weighted A* such
as pyastar2d cannot represent that exactly, so both searches run on one sparse directed graph
(`build_graph`, its layout cached per grid shape):

- `astar`: one start, one goal. A* with the octile distance times ``distance_cost`` as its
  heuristic, which never overestimates (climbing only adds cost) and is consistent, so the
  first time the goal is popped its cost is optimal.
- `costs_from` + `path_to`: one start, every cell (`scipy.sparse.csgraph.dijkstra`, compiled);
  the planner prices all frontier goals with one run.

Diagonal moves may not cut a corner: both orthogonal cells they pass must be free, so a path
never squeezes between two diagonally touching obstacle cells.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import dataclass
from functools import lru_cache

import numpy as np
from scipy import ndimage
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

# (d_row, d_col) of the 8 neighbours; orthogonal first so ties prefer straight moves.
NEIGHBOURS = ((-1, 0), (1, 0), (0, -1), (0, 1), (-1, -1), (-1, 1), (1, -1), (1, 1))
_NO_PRED = -9999  # scipy's marker for "no predecessor"


@dataclass(frozen=True)
class GridPath:
    """A grid path from start to goal, both inclusive.

    cells: int ``[N, 2]`` of ``(row, col)``.
    length_m: summed step lengths in metres.
    cost: Eq. 1 energy of the path (energy units).
    climb_m: summed positive height increments in metres.
    """

    cells: np.ndarray
    length_m: float
    cost: float
    climb_m: float


def inflate_obstacles(obstacles: np.ndarray, radius_cells: float) -> np.ndarray:
    """Return a bool mask of cells within `radius_cells` (cell-centre distance) of an obstacle."""
    obstacles = np.asarray(obstacles, dtype=bool)
    if radius_cells <= 0 or not obstacles.any():
        return obstacles.copy()
    return dilate_disc(obstacles, radius_cells)


# Above this disc radius (cells) a distance transform is cheaper than scipy's dilation, whose
# cost grows with the disc's area (a 3 m disc at 0.1 m on 300 x 300 cells: 136 ms vs ~10 ms).
_EDT_RADIUS = 4.0


def dilate_disc(mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Return bool: cells within `radius_cells` (cell-centre distance) of a True cell of `mask`.

    Exactly ``binary_dilation(mask, disc_offsets_mask(radius_cells))`` (cells beyond the grid
    count False). Large discs go through the Euclidean distance transform: the nearest True
    cell's squared offset is an integer, compared with the disc's own criterion.
    """
    if not radius_cells >= 0:
        raise ValueError(f"dilate_disc: radius_cells = {radius_cells!r}; give a radius >= 0")
    mask = np.asarray(mask, dtype=bool)
    if not mask.any():
        return np.zeros_like(mask)
    if radius_cells < _EDT_RADIUS:
        return ndimage.binary_dilation(mask, structure=disc_offsets_mask(radius_cells))
    _, (ri, ci) = ndimage.distance_transform_edt(~mask, return_indices=True)
    rows, cols = np.indices(mask.shape)
    d2 = (ri - rows) ** 2 + (ci - cols) ** 2
    return d2 <= radius_cells**2 + 1e-9


def disc_offsets_mask(radius_cells: float) -> np.ndarray:
    """Return a bool ``[2r+1, 2r+1]`` disc of cells whose centre lies within `radius_cells`."""
    r = int(math.floor(radius_cells))
    d = np.arange(-r, r + 1)
    return (d[:, None] ** 2 + d[None, :] ** 2) <= radius_cells**2 + 1e-9


def disc_window(
    shape: tuple[int, int], centre: tuple[int, int], radius_cells: float
) -> tuple[tuple[slice, slice], np.ndarray]:
    """Return ``(grid slices, bool sub-disc)``: the part of a disc at `centre` inside `shape`.

    ``grid[slices][sub_disc]`` are the in-grid cells within `radius_cells` of `centre`.
    """
    disc = disc_offsets_mask(radius_cells)
    r = disc.shape[0] // 2
    rows, cols = shape
    g0, g1 = int(centre[0]), int(centre[1])
    r0, c0 = max(0, g0 - r), max(0, g1 - r)
    r1, c1 = min(rows, g0 + r + 1), min(cols, g1 + r + 1)
    if r0 >= r1 or c0 >= c1:
        return (slice(0, 0), slice(0, 0)), np.zeros((0, 0), dtype=bool)
    sub = disc[r0 - g0 + r : r1 - g0 + r, c0 - g1 + r : c1 - g1 + r]
    return (slice(r0, r1), slice(c0, c1)), sub


@lru_cache(maxsize=4)
def _neighbour_index(rows: int, cols: int) -> np.ndarray:
    """Return int32 ``[rows * cols * 8]``: flat index of each cell's k-th neighbour (unclipped).

    Laid out cell-major, so masking it keeps CSR order without a sort; out-of-grid entries are
    garbage and always masked out.
    """
    offsets = np.asarray([dr * cols + dc for dr, dc in NEIGHBOURS], dtype=np.int64)
    index = np.arange(rows * cols, dtype=np.int64)[:, None] + offsets[None, :]
    return index.ravel().astype(np.int32)


def _window(rows: int, cols: int, dr: int, dc: int) -> tuple[tuple[slice, slice], ...]:
    """Return slices ``(src, dst, corner_a, corner_b)`` over cells whose move stays in grid."""

    def span(n: int, d: int, shift: int) -> slice:
        return slice(max(0, -d) + shift, n - max(0, d) + shift)

    src = (span(rows, dr, 0), span(cols, dc, 0))
    dst = (span(rows, dr, dr), span(cols, dc, dc))
    return src, dst, (dst[0], src[1]), (src[0], dst[1])


def build_graph(
    blocked: np.ndarray,
    heights: np.ndarray,
    resolution: float,
    distance_cost: float = 1.0,
    climb_cost: float = 2.0,
) -> csr_matrix:
    """Return the directed move graph as CSR ``[H*W, H*W]``, weights in Eq. 1 energy units."""
    free = ~np.asarray(blocked, dtype=bool)
    rows, cols = free.shape
    h = np.asarray(heights, dtype=np.float64)
    valid = np.zeros((rows, cols, len(NEIGHBOURS)), dtype=bool)
    weight = np.empty((rows, cols, len(NEIGHBOURS)))
    for k, (dr, dc) in enumerate(NEIGHBOURS):
        src, dst, corner_a, corner_b = _window(rows, cols, dr, dc)
        ok = free[src] & free[dst]
        if dr and dc:
            ok &= free[corner_a] & free[corner_b]
        valid[src + (k,)] = ok
        step = distance_cost * resolution * math.hypot(dr, dc)
        weight[src + (k,)] = step + climb_cost * np.maximum(0.0, h[dst] - h[src])
    keep = valid.ravel()
    indptr = np.zeros(rows * cols + 1, dtype=np.int32)
    np.cumsum(valid.sum(axis=2, dtype=np.int32).ravel(), out=indptr[1:])
    indices = _neighbour_index(rows, cols)[keep]
    return csr_matrix((weight.ravel()[keep], indices, indptr), shape=(rows * cols,) * 2)


def costs_from(
    blocked: np.ndarray,
    heights: np.ndarray,
    start: tuple[int, int],
    resolution: float,
    distance_cost: float = 1.0,
    climb_cost: float = 2.0,
    limit: float = math.inf,
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(cost float64[H, W] in energy units, inf if unreachable, predecessor int[H, W])``.

    Single-source Dijkstra from `start`; `pred` holds the flat index of each cell's parent, the
    start's own flat index at the start (so `path_to` knows where to stop) and -1 at unreached
    cells. Cells costing more than `limit` are left unreached (cost inf).
    """
    blocked = np.asarray(blocked, dtype=bool)
    shape = blocked.shape
    cost = np.full(shape, np.inf)
    pred = np.full(shape, -1, dtype=np.int64)
    if not _is_free(blocked, start):
        return cost, pred
    graph = build_graph(blocked, heights, resolution, distance_cost, climb_cost)
    dist, parent = dijkstra(
        graph,
        directed=True,
        indices=int(start[0]) * shape[1] + int(start[1]),
        return_predecessors=True,
        limit=limit,
    )
    source = int(start[0]) * shape[1] + int(start[1])
    parent = np.where(parent == _NO_PRED, -1, parent).astype(np.int64)
    parent[source] = source
    return dist.reshape(shape), parent.reshape(shape)


def path_to(
    pred: np.ndarray, goal: tuple[int, int], flat: list[int] | None = None
) -> np.ndarray | None:
    """Return int ``[N, 2]`` cells from the source to `goal` through `pred`, or None if unreached.

    `pred` is the predecessor grid of `costs_from`; a goal equal to the source gives one cell.
    `flat` may hold ``pred.ravel().tolist()``, made once by a caller that walks many paths on
    the same grid (a Python list walks faster than array scalars).
    """
    rows, cols = pred.shape
    g = (int(goal[0]), int(goal[1]))
    if not (0 <= g[0] < rows and 0 <= g[1] < cols):
        return None
    if flat is None:
        flat = pred.ravel()
    node = g[0] * cols + g[1]
    if flat[node] < 0:
        return None
    chain = [node]
    while flat[node] != node:
        node = int(flat[node])
        chain.append(node)
        if len(chain) > pred.size:
            raise ValueError("path_to: predecessor array contains a cycle")
    idx = np.asarray(chain[::-1], dtype=np.int64)
    return np.stack([idx // cols, idx % cols], axis=1)


def grid_path(
    cells: np.ndarray,
    heights: np.ndarray,
    resolution: float,
    distance_cost: float = 1.0,
    climb_cost: float = 2.0,
) -> GridPath:
    """Return the `GridPath` of `cells` with its length (m), climb (m) and Eq. 1 energy."""
    cells = np.asarray(cells, dtype=np.int64).reshape(-1, 2)
    steps = np.diff(cells, axis=0)
    length = float(np.hypot(steps[:, 0], steps[:, 1]).sum() * resolution)
    h = np.asarray(heights)[cells[:, 0], cells[:, 1]].astype(np.float64)
    climb = float(np.maximum(0.0, np.diff(h)).sum())
    return GridPath(cells, length, distance_cost * length + climb_cost * climb, climb)


def astar(
    blocked: np.ndarray,
    heights: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int],
    resolution: float,
    distance_cost: float = 1.0,
    climb_cost: float = 2.0,
) -> GridPath | None:
    """Return the minimum-energy (Eq. 1) 8-connected path start -> goal, or None if none exists.

    A* over `build_graph`'s moves with the admissible, consistent octile heuristic
    ``distance_cost * resolution * (max(dr, dc) + (sqrt 2 - 1) * min(dr, dc))``. None when
    start or goal is out of bounds or blocked, or the goal is unreachable.
    """
    blocked = np.asarray(blocked, dtype=bool)
    if not (_is_free(blocked, start) and _is_free(blocked, goal)):
        return None
    if tuple(start) == tuple(goal):
        return grid_path(np.asarray([start]), heights, resolution, distance_cost, climb_cost)
    rows, cols = blocked.shape
    graph = build_graph(blocked, heights, resolution, distance_cost, climb_cost)
    indptr, indices, weights = graph.indptr, graph.indices, graph.data
    src = int(start[0]) * cols + int(start[1])
    dst = int(goal[0]) * cols + int(goal[1])
    gr, gc = int(goal[0]), int(goal[1])
    unit = distance_cost * resolution
    diag = math.sqrt(2.0) - 1.0

    def h(node: int) -> float:
        dr, dc = abs(node // cols - gr), abs(node % cols - gc)
        return unit * (max(dr, dc) + diag * min(dr, dc))

    best = np.full(rows * cols, np.inf)
    parent = np.full(rows * cols, -1, dtype=np.int64)
    closed = np.zeros(rows * cols, dtype=bool)
    best[src] = 0.0
    parent[src] = src
    heap: list[tuple[float, float, int]] = [(h(src), 0.0, src)]
    while heap:
        _, g, node = heapq.heappop(heap)
        if closed[node]:
            continue
        if node == dst:
            break
        closed[node] = True
        for k in range(indptr[node], indptr[node + 1]):
            nxt = int(indices[k])
            cand = g + float(weights[k])
            if cand < best[nxt] and not closed[nxt]:
                best[nxt] = cand
                parent[nxt] = node
                heapq.heappush(heap, (cand + h(nxt), cand, nxt))
    if parent[dst] < 0:
        return None
    cells = path_to(parent.reshape(rows, cols), goal)
    if cells is None:
        return None
    return grid_path(cells, heights, resolution, distance_cost, climb_cost)


def _is_free(blocked: np.ndarray, cell: tuple[int, int]) -> bool:
    """Return whether `cell` is inside `blocked` and not blocked."""
    rows, cols = blocked.shape
    r, c = int(cell[0]), int(cell[1])
    return 0 <= r < rows and 0 <= c < cols and not blocked[r, c]
