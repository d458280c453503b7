"""Lane sweeps: a lawnmower's moves, offered by the ``visibility`` utility beside its frontier
and deep goals (`UtilityConfig.lanes`).

The world is cut into parallel lanes along its longer side, as many as a swath of 2 x the
sensing radius needs to cover it. Every run of unobserved, reachable cells at least
`goal_spacing` long on a lane's centre line offers two sweeps, one from each end: the
minimum-energy path to the entry cell, then the lane's cells to the other end. This module
builds their paths; `planner.visibility` scores them.
"""

from __future__ import annotations

import math

import numpy as np

from planner.belief import Belief, CostField
from planner.config import PlannerConfig
from testbed.core.grid import GridPath, grid_path


def lane_axis(shape: tuple[int, int]) -> int:
    """Return the axis lanes run along for a grid of `shape`: 0 (rows, along x) when the
    grid is at least as wide as it is tall, else 1 (columns, along y)."""
    rows, cols = shape
    return 0 if cols >= rows else 1


def lane_indices(shape: tuple[int, int], resolution: float, sensing_radius: float) -> np.ndarray:
    """Return the row (axis 0) or column (axis 1) indices of the lanes' centre lines.

    The grid's extent across the lanes is cut into ``n = ceil(extent / (2 s))`` equal strips,
    ``s`` the sensing radius, and each lane runs along the middle of one: on 15 or 30 m with
    s = 1.5 m the lanes are 3 m apart, the first 1.5 m from the edge.
    """
    axis = lane_axis(shape)
    across = shape[axis]
    extent = across * resolution
    n = max(1, math.ceil(extent / (2.0 * sensing_radius) - 1e-9))
    centres = (np.arange(n) + 0.5) * extent / n
    return np.clip(np.floor(centres / resolution).astype(np.int64), 0, across - 1)


def lane_cells(shape: tuple[int, int], axis: int, index: int) -> np.ndarray:
    """Return int ``[L, 2]`` cells of lane `index` along `axis`, in increasing order."""
    rows, cols = shape
    if axis == 0:
        return np.stack([np.full(cols, index), np.arange(cols)], axis=1)
    return np.stack([np.arange(rows), np.full(rows, index)], axis=1)


def lane_runs(
    belief: Belief, field: CostField, allowed: np.ndarray, config: PlannerConfig
) -> list[tuple[int, int, int, int]]:
    """Return lane sweeps ``(axis, index, entry, end)``: for every run of unobserved,
    allowed, unblocked cells at least `goal_spacing` long on a lane's centre line, one
    sweep from each end to the other (`entry` and `end` are positions along the lane)."""
    axis = lane_axis(belief.shape)
    observed = np.asarray(belief.observed, dtype=bool)
    usable = allowed & ~observed & ~field.blocked & np.isfinite(field.cost)
    shortest = max(2, int(round(config.utility.goal_spacing / belief.resolution)))
    sensing = config.utility.sensing_radius
    sweeps = []
    for index in lane_indices(belief.shape, belief.resolution, sensing):
        line = usable[index] if axis == 0 else usable[:, index]
        edges = np.diff(np.concatenate([[0], line.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            if b - a + 1 >= shortest:
                sweeps += [(axis, int(index), a, b), (axis, int(index), b, a)]
    return sweeps


def lane_path(
    belief: Belief,
    field: CostField,
    lane: tuple[int, int],
    entry: int,
    end: int,
    config: PlannerConfig,
) -> tuple[np.ndarray, GridPath, np.ndarray, tuple[int, int]] | None:
    """Return ``(cells [N, 2], GridPath, spent [N], via)`` of sweeping lane `lane`
    ``(axis, index)`` from position `entry` to `end`, or None when its entry is unreachable.

    The path is the minimum-energy path to the entry cell `via`, then the lane's cells to
    `end`, cut before the first blocked or unreachable one; `spent` is the Eq. 1 energy from
    the start to each cell. A robot already beside the run (within the sensing radius of the
    centre line, between entry and end) enters the lane abreast of where it stands, so a held
    sweep is not driven back to its entry.
    """
    axis, index = lane
    line = lane_cells(belief.shape, axis, index)
    along = 1 - axis
    start = field.start
    near = max(1, int(round(config.utility.sensing_radius / belief.resolution)))
    lo, hi = min(entry, end), max(entry, end)
    if abs(start[axis] - index) <= near and lo <= start[along] <= hi:
        entry = int(start[along])
    step = 1 if end >= entry else -1
    seg = line[entry : end + step : step] if end + step >= 0 else line[entry::step]
    ok = ~field.blocked[seg[:, 0], seg[:, 1]] & np.isfinite(field.cost[seg[:, 0], seg[:, 1]])
    bad = np.flatnonzero(~ok)
    if bad.size:
        seg = seg[: bad[0]]
    if seg.shape[0] < 2:
        return None
    head = field.path_to((int(seg[0, 0]), int(seg[0, 1])))
    if head is None:
        return None
    cells = np.concatenate([head, seg[1:]])
    path = grid_path(
        cells, belief.heights, belief.resolution, config.distance_cost, config.climb_cost
    )
    h = belief.heights[seg[:, 0], seg[:, 1]].astype(np.float64)
    steps = config.distance_cost * belief.resolution + config.climb_cost * np.maximum(
        0.0, np.diff(h)
    )
    spent = np.concatenate(
        [
            field.cost[head[:, 0], head[:, 1]],
            float(field.cost[tuple(seg[0])]) + np.cumsum(steps),
        ]
    )
    return cells, path, spent, (int(seg[0, 0]), int(seg[0, 1]))
