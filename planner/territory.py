"""Territories: the world split among a team from its start positions, before radio contact.

Every robot knows the team's starts (the deployment plan) and computes the same split, so a
team needs no radio to agree on it. ``TerritoryConfig.mode = "starts"`` gives each cell to the
nearest start (a Voronoi diagram); ``"balanced"`` moves the borders (an additively weighted
Voronoi diagram, `balanced_weights`) until every robot holds 1/N of the world. The visibility
utility weights the unobserved cells outside a robot's own territory by
`TerritoryConfig.weight` (`planner.visibility.sweep_gain`).
"""

from __future__ import annotations

import numpy as np

from testbed.core.maps import GridMap

_BALANCE_ITERATIONS = 200  # weight updates of a balanced split
_BALANCE_TOLERANCE = 0.01  # largest share of the grid a balanced territory may be off by


def territory_mask(
    grid: GridMap, starts_xy: np.ndarray, own: int, balanced: bool = False
) -> np.ndarray:
    """Return bool ``[H, W]`` of `grid`: cells whose centre is nearer start `own` than any
    other start (``balanced``: less its weight, `balanced_weights`, so shares are equal).

    `starts_xy` is ``[N, 2]`` world positions in metres (the team's start positions); ties go
    to the lower index, so the N masks of a team partition the grid. With one start the whole
    grid is the robot's.
    """
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    if not 0 <= own < starts.shape[0]:
        raise ValueError(f"territory_mask: own = {own} is not an index of {starts.shape[0]} starts")
    return territory_masks(grid, starts, balanced)[own]


def territory_masks(
    grid: GridMap, starts_xy: np.ndarray, balanced: bool = False
) -> list[np.ndarray]:
    """Return every start's `territory_mask`, the split computed once for the whole team."""
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    d2 = _start_distances(grid, starts)
    if balanced:
        d = np.sqrt(d2)
        owner = np.argmin(d - balanced_weights(d)[:, None, None], axis=0)
    else:
        owner = np.argmin(d2, axis=0)
    return [owner == i for i in range(starts.shape[0])]


def team_territories(
    grid: GridMap, starts_xy: np.ndarray, mode: str
) -> list[np.ndarray | None]:
    """Return each robot's territory for `TerritoryConfig.mode` `mode` (``"none"``, or a
    team of one: None for every robot)."""
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    if mode == "none" or starts.shape[0] < 2:
        return [None] * starts.shape[0]
    return list(territory_masks(grid, starts, balanced=mode == "balanced"))


def _start_distances(grid: GridMap, starts: np.ndarray) -> np.ndarray:
    """Return float ``[N, H, W]``: squared metres from every cell centre to every start."""
    centres = grid.cell_to_world(np.stack(np.indices(grid.shape), axis=-1))
    return ((centres[None] - starts[:, None, None, :]) ** 2).sum(axis=-1)


def balanced_weights(d: np.ndarray) -> np.ndarray:
    """Return additive weights ``[N]`` (m) that split the grid into N equal shares.

    `d` ``[N, H, W]`` holds each cell's distance to each start in metres. Cell -> argmin over
    starts of ``d - weight`` (an additively weighted Voronoi diagram, whose border between
    two starts moves by half of their weights' difference, however close the starts are):
    with all weights 0 that is the nearest start. Starts set down close together or against
    an edge give some robots a small cell; raising a small cell's weight pushes its border
    outwards until every cell holds 1/N of the grid (to `_BALANCE_TOLERANCE`), by steps that
    grow while the misassigned cells shrink and halve when they do not. Deterministic: the
    same starts give the same split on every robot.
    """
    n = d.shape[0]
    weights = np.zeros(n)
    if n < 2:
        return weights
    flat = d.reshape(n, -1)
    total = flat.shape[1]
    target = total / n

    def shares(w: np.ndarray) -> np.ndarray:
        return np.bincount(np.argmin(flat - w[:, None], axis=0), minlength=n)

    share = shares(weights)
    miss = np.abs(share - target).sum()  # cells on the wrong side of a balanced split
    step = float(np.median(flat))  # m per share's worth of imbalance; halved on overshoot
    for _ in range(_BALANCE_ITERATIONS):
        if np.abs(share - target).max() <= _BALANCE_TOLERANCE * total or step < 1e-9:
            break
        trial = weights + step * (target - share) / target
        trial -= trial.mean()
        trial_share = shares(trial)
        trial_miss = np.abs(trial_share - target).sum()
        if trial_miss < miss:
            weights, share, miss = trial, trial_share, trial_miss
            step *= 1.2
        else:
            step *= 0.5
    return weights
