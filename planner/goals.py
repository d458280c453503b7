"""Goal candidates and the utility interface the exploration policy scores them with.

A `Utility` is what tells the planners apart (`planner.paper`, `planner.visibility`,
`planner.nearest`): once per planning cycle `ExplorationPolicy` prices every cell with one
Dijkstra run (`planner.belief.cost_field`, stopped at `Utility.limit`), then asks the
utility's `Cycle` for the candidates on this belief, best first, and for the fresh value of
the goal it holds. Everything else (goal keeping, path following, the elastic band) is shared.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from planner.belief import Belief, CostField
from planner.config import PlannerConfig
from planner.frontiers import Frontier
from testbed.core.grid import GridPath, grid_path


@dataclass(frozen=True)
class Candidate:
    """A goal with the terms of its utility.

    goal: ``(row, col)`` of the goal cell.
    info: the utility's information term: I of Eq. 16 in [0, 1] (``paper``), the gain in
        m^2 (``visibility``: weighted cells seen along the affordable part of the path and
        at the goal), 1 for a goal on the frontier (``nearest-frontier``).
    traversability: T of Eq. 17, sum of path-cell heights in metres.
    distance: D, path length in metres.
    t_norm, d_norm: the normalised T and D of Eq. 15 (`planner.paper`).
    cost: Eq. 1 energy of the path (energy units, same as the budget).
    utility: the value the policy ranks by (U of Eq. 15, gain / energy, or -energy).
    path: the minimum-energy grid path from the robot to `goal`.
    frontier_size: cells in the goal's frontier cluster (0 when not from a cluster).
    lane: ``(axis, index)`` of the lane a lane sweep drives (`planner.lanes`), or None for a
        goal reached by the minimum-energy path.
    via: ``(row, col)`` where a lane sweep's path enters its lane (None without a lane).
    """

    goal: tuple[int, int]
    info: float
    traversability: float
    distance: float
    t_norm: float
    d_norm: float
    cost: float
    utility: float
    path: GridPath
    frontier_size: int = 0
    lane: tuple[int, int] | None = None
    via: tuple[int, int] | None = None


class Cycle(Protocol):
    """A utility's view of one planning cycle (one belief, one cost field, one budget)."""

    def candidates(
        self, frontiers: list[Frontier], skip_near: np.ndarray | None = None
    ) -> list[Candidate]:
        """Return the goals worth pursuing, best first; none within `goal_tolerance` of a
        world point of `skip_near` ``[K, 2]`` (m: reached goals and the robot)."""
        ...

    def held(self, goal: Candidate) -> Candidate | None:
        """Return the held `goal` re-scored on this cycle's belief, or None when it is no
        longer worth holding (unreachable, unaffordable, nothing left to see)."""
        ...


class Utility(Protocol):
    """How one planner offers and scores goals."""

    def limit(self, energy_left: float | None) -> float | None:
        """Return the Eq. 1 energy the cycle's Dijkstra run stops at (None: no limit)."""
        ...

    def cycle(self, belief: Belief, field: CostField, energy_left: float | None) -> Cycle:
        """Return the scorer of one planning cycle on `belief` from `field`."""
        ...


def path_terms(belief: Belief, cells: np.ndarray, path: GridPath) -> tuple[float, float, float]:
    """Return Eq. 17's ``(T in m, T_norm, D_norm)`` of the path through `cells`.

    With ``L = hypot(H, W)`` the map diagonal in cells, ``T_norm = T / (z_max * L)`` and
    ``D_norm = D / (resolution * L)`` (see `planner.paper`).
    """
    diagonal = math.hypot(*belief.shape)
    trav = float(belief.heights[cells[:, 0], cells[:, 1]].astype(np.float64).sum())
    return trav, trav / (belief.z_max * diagonal), path.length_m / (belief.resolution * diagonal)


def goal_path(
    belief: Belief, field: CostField, goal: tuple[int, int], config: PlannerConfig
) -> tuple[np.ndarray, GridPath] | None:
    """Return ``(cells [N, 2], GridPath)`` of the minimum-energy path to `goal` on `field`,
    or None when the field does not reach it."""
    cells = field.path_to(goal)
    if cells is None:
        return None
    path = grid_path(
        cells, belief.heights, belief.resolution, config.distance_cost, config.climb_cost
    )
    return cells, path


def candidate(
    belief: Belief,
    cells: np.ndarray,
    path: GridPath,
    info: float,
    utility: float,
    frontier_size: int = 0,
    lane: tuple[int, int] | None = None,
    via: tuple[int, int] | None = None,
) -> Candidate:
    """Return the `Candidate` of driving `cells` (goal: the last one) scored ``(info,
    utility)``, with the path's Eq. 17 terms."""
    trav, t_norm, d_norm = path_terms(belief, cells, path)
    goal = (int(cells[-1, 0]), int(cells[-1, 1]))
    return Candidate(
        goal,
        info,
        trav,
        path.length_m,
        t_norm,
        d_norm,
        path.cost,
        utility,
        path,
        frontier_size,
        lane=lane,
        via=via,
    )


def allowed_goals(
    belief: Belief,
    field: CostField,
    config: PlannerConfig,
    skip_near: np.ndarray | None = None,
    budget: float = math.inf,
) -> np.ndarray:
    """Return bool ``[H, W]``: cells the field reaches within `budget` (energy units) that
    lie farther than `goal_tolerance` from every world point of `skip_near` ``[K, 2]``."""
    allowed = np.isfinite(field.cost)
    if budget < math.inf:
        allowed &= field.cost <= budget
    if skip_near is not None:
        allowed &= ~near_mask(belief, skip_near, config.navigation.goal_tolerance)
    return allowed


def near_mask(belief: Belief, points_xy: np.ndarray, radius: float) -> np.ndarray:
    """Return a bool ``[H, W]`` mask of cells whose centre is within `radius` m of a point."""
    rows, cols = belief.shape
    mask = np.zeros((rows, cols), dtype=bool)
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if points.size == 0:
        return mask
    reach = int(math.ceil(radius / belief.resolution)) + 1
    for xy, rc in zip(points, belief.grid.world_to_cell(points), strict=True):
        r0, c0 = max(0, rc[0] - reach), max(0, rc[1] - reach)
        r1, c1 = min(rows, rc[0] + reach + 1), min(cols, rc[1] + reach + 1)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        centres = belief.grid.cell_to_world(np.stack([rr, cc], axis=-1))
        mask[r0:r1, c0:c1] |= np.hypot(*(centres - xy).transpose(2, 0, 1)) <= radius
    return mask
