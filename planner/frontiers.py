"""Frontier detection: observed free cells bordering unobserved space, clustered into goals.

A frontier cell is an observed, non-obstacle cell with at least one unobserved cell among its
8 neighbours. Frontier cells are grouped into 8-connected clusters; each cluster offers one
goal, the member cell nearest its centroid, so the goal is itself observed free space (a
centroid can fall inside an obstacle or in unobserved space for a curved frontier).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy import ndimage

_EIGHT = np.ones((3, 3), dtype=bool)


@dataclass(frozen=True)
class Frontier:
    """One frontier cluster.

    cells: int ``[N, 2]`` of ``(row, col)`` member cells.
    goal: ``(row, col)`` of the member cell nearest the cluster centroid.
    centroid: ``(row, col)`` mean of the member cells, in fractional cells.
    """

    cells: np.ndarray
    goal: tuple[int, int]
    centroid: tuple[float, float]

    @property
    def size(self) -> int:
        """Return the number of member cells."""
        return int(self.cells.shape[0])


def frontier_mask(observed_mask: np.ndarray, obstacles: np.ndarray) -> np.ndarray:
    """Return a bool ``[H, W]`` mask of observed free cells 8-adjacent to an unobserved cell."""
    observed = np.asarray(observed_mask, dtype=bool)
    obstacles = np.asarray(obstacles, dtype=bool)
    if observed.shape != obstacles.shape:
        raise ValueError(
            f"frontier_mask: observed_mask shape {observed.shape} != obstacles shape "
            f"{obstacles.shape}"
        )
    # The grid border is not unobserved space: dilation pads with False (observed-outside).
    near_unobserved = ndimage.binary_dilation(~observed, structure=_EIGHT)
    return observed & ~obstacles & near_unobserved


def find_frontiers(
    observed_mask: np.ndarray, obstacles: np.ndarray, min_size: int = 5
) -> list[Frontier]:
    """Return frontier clusters of at least `min_size` cells, largest first.

    `obstacles` is the belief's obstacle mask; obstacle cells are never frontier.
    """
    mask = frontier_mask(observed_mask, obstacles)
    labels, count = ndimage.label(mask, structure=_EIGHT)
    if count == 0:
        return []
    rows, cols = np.nonzero(labels)
    ids = labels[rows, cols]
    order = np.argsort(ids, kind="stable")
    rows, cols, ids = rows[order], cols[order], ids[order]
    bounds = np.searchsorted(ids, np.arange(1, count + 2))
    frontiers = []
    for k in range(count):
        lo, hi = bounds[k], bounds[k + 1]
        if hi - lo < min_size:
            continue
        cells = np.stack([rows[lo:hi], cols[lo:hi]], axis=1).astype(np.int64)
        centroid = cells.mean(axis=0)
        nearest = int(np.argmin(((cells - centroid) ** 2).sum(axis=1)))
        goal = (int(cells[nearest, 0]), int(cells[nearest, 1]))
        frontiers.append(Frontier(cells, goal, (float(centroid[0]), float(centroid[1]))))
    # Size then goal order makes the list independent of label numbering.
    frontiers.sort(key=lambda f: (-f.size, f.goal))
    return frontiers


def reachable_goal(frontier: Frontier, reachable: np.ndarray) -> tuple[int, int] | None:
    """Return the reachable member cell nearest the centroid, or None if no member is reachable.

    `reachable` is a bool ``[H, W]`` mask. The cluster's own goal is kept when reachable; a
    goal inside the inflated obstacle margin would otherwise hide a frontier whose other cells
    the robot can reach.
    """
    if reachable[frontier.goal]:
        return frontier.goal
    cells = frontier.cells[reachable[frontier.cells[:, 0], frontier.cells[:, 1]]]
    if cells.shape[0] == 0:
        return None
    d2 = ((cells - np.asarray(frontier.centroid)) ** 2).sum(axis=1)
    best = cells[int(np.argmin(d2))]
    return int(best[0]), int(best[1])


def frontier_labels(frontiers: list[Frontier], shape: tuple[int, int]) -> np.ndarray:
    """Return an int32 ``[H, W]`` label image: k + 1 on the cells of ``frontiers[k]``, else 0.

    For logging overlays; labels follow the list order, so they match candidate indices.
    """
    labels = np.zeros(shape, dtype=np.int32)
    for k, frontier in enumerate(frontiers):
        labels[frontier.cells[:, 0], frontier.cells[:, 1]] = k + 1
    return labels
