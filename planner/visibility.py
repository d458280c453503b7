"""The ``visibility`` utility: what the LiDAR would newly see per unit of Eq. 1 energy.

A candidate path is scored by the gain of the cells its viewpoints see (ray-cast through the
belief, `planner.lineofsight`), counted along the part of the path the energy left pays for::

    U = gain (m^2) / (min(path energy, energy left) + rate_offset)

A cell's weight is Eq. 16's integrand (unobserved x traversability x uncertainty), discounted
to `teammate_weight` within `teammate_radius` of a received teammate trajectory point and to
the territory weight outside the robot's own territory. Candidates are frontier goals (one per
`goal_spacing` along each cluster), deep goals inside unobserved space the belief calls
reachable, and lane sweeps (`planner.lanes`). The Dijkstra run is not stopped at the budget: a
goal beyond it still pays for the part of its path the budget covers.
"""

from __future__ import annotations

import math

import numpy as np

from planner.belief import Belief, CostField
from planner.config import PlannerConfig, UtilityConfig
from planner.frontiers import Frontier
from planner.goals import Candidate, allowed_goals, candidate, goal_path
from planner.lanes import lane_path, lane_runs
from planner.lineofsight import SweepGain, viewpoints
from testbed.core.grid import GridPath, dilate_disc


def sweep_gain(belief: Belief, config: PlannerConfig) -> SweepGain:
    """Return the `SweepGain` of `belief`: weights, occluders and the sensing radius.

    Weight of a cell = Eq. 16's integrand (unobserved x traversability x uncertainty), times
    `teammate_weight` within `teammate_radius` of a received teammate trajectory point, times
    `TerritoryConfig.weight` outside the robot's own territory (`Belief.territory`).
    """
    cfg = config.utility
    radius = cfg.sensing_radius / belief.resolution
    weights = belief.info_density()
    if belief.trajectories is not None and cfg.teammate_weight < 1.0:
        points = np.asarray(belief.trajectories) > 0
        if points.any():
            reach = cfg.teammate_radius / belief.resolution
            covered = dilate_disc(points, reach)
            weights[covered] *= cfg.teammate_weight
    if belief.territory is not None and config.territory.mode != "none":
        own = np.asarray(belief.territory, dtype=bool)
        weights[~own] *= float(config.territory.weight)
    return SweepGain(weights, belief.obstacles, radius, belief.resolution**2)


class VisibilityUtility:
    """Gain of what the LiDAR would see per unit of energy, on frontier, deep and lane goals."""

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config

    def limit(self, energy_left: float | None) -> float | None:
        """Return None: every reachable cell is priced, affordable or not."""
        return None

    def cycle(
        self, belief: Belief, field: CostField, energy_left: float | None
    ) -> VisibilityCycle:
        """Return the scorer of one planning cycle (its `SweepGain` made once)."""
        return VisibilityCycle(self.config, belief, field, energy_left)


class VisibilityCycle:
    """The visibility utility on one belief: the cycle's `SweepGain` caches what each
    viewpoint sees, so paths sharing cells cast their rays once."""

    def __init__(
        self, config: PlannerConfig, belief: Belief, field: CostField, energy_left: float | None
    ) -> None:
        self.config, self.belief, self.field = config, belief, field
        self.energy_left = energy_left
        self.sweep = sweep_gain(belief, config)

    def rate(
        self, cells: np.ndarray, spent: np.ndarray, path: GridPath, bar: float = -math.inf
    ) -> tuple[float, float] | None:
        """Return ``(gain in m^2, gain / (energy + rate_offset))`` of driving `cells`, or None
        when even `SweepGain.upper_bound` of the gain gives a utility below `bar` (no ray cast).

        `spent` ``[N]`` is the energy from the start to each cell of the path; only the cells
        the energy left pays for are seen.
        """
        budget = math.inf if self.energy_left is None else float(self.energy_left)
        paid = cells[spent <= budget]
        if paid.shape[0] == 0:
            paid = cells[:1]
        views = viewpoints(paid, self.config.utility.view_step / self.belief.resolution)
        denominator = min(path.cost, budget) + self.config.utility.rate_offset + 1e-9
        if bar > -math.inf and self.sweep.upper_bound(views) / denominator < bar:
            return None
        info = self.sweep.gain(views)
        return info, info / denominator

    def score(
        self, goal: tuple[int, int], frontier_size: int = 0, bar: float = -math.inf
    ) -> Candidate | None:
        """Return the `Candidate` of the minimum-energy path to `goal`, or None if unreached
        (or its utility provably falls below `bar`)."""
        goal = (int(goal[0]), int(goal[1]))
        found = goal_path(self.belief, self.field, goal, self.config)
        if found is None:
            return None
        cells, path = found
        spent = self.field.cost[cells[:, 0], cells[:, 1]]
        scored = self.rate(cells, spent, path, bar)
        if scored is None:
            return None
        return candidate(self.belief, cells, path, *scored, frontier_size)

    def lane(
        self, lane: tuple[int, int], entry: int, end: int, bar: float = -math.inf
    ) -> Candidate | None:
        """Return the `Candidate` of sweeping `lane` from `entry` to `end` (`lane_path`), or
        None when its entry is unreachable or its utility provably falls below `bar`."""
        found = lane_path(self.belief, self.field, lane, entry, end, self.config)
        if found is None:
            return None
        cells, path, spent, via = found
        scored = self.rate(cells, spent, path, bar)
        if scored is None:
            return None
        axis, index = lane
        return candidate(self.belief, cells, path, *scored, 0, (int(axis), int(index)), via)

    def candidates(
        self,
        frontiers: list[Frontier],
        skip_near: np.ndarray | None = None,
        best_only: bool = True,
    ) -> list[Candidate]:
        """Return the candidates that see something, best first.

        Frontier goals (`spread_goals` of each cluster, clear of `skip_near`), the
        `max_candidates` cheapest in path energy (larger cluster first on ties), then deep
        goals and lane sweeps. With `best_only`, a candidate whose gain bound
        (`SweepGain.upper_bound`) cannot beat the best one scored before it is dropped
        without ray casting: the first candidate returned is the same as without it (the
        policy uses only that one); the rest of the list is a subset.
        """
        cfg = self.config.utility
        allowed = allowed_goals(self.belief, self.field, self.config, skip_near)
        options = []
        spacing = cfg.goal_spacing / self.belief.resolution
        for frontier in frontiers:
            for goal in spread_goals(frontier, allowed, spacing):
                cost = float(self.field.cost[goal])
                options.append((cost, -frontier.size, goal, frontier.size))
        options.sort()
        chosen = options[: cfg.max_candidates]
        if cfg.deep_goals:
            chosen += [(0.0, 0, g, 0) for g in deep_goals(self.belief, self.field, allowed, cfg)]
        bar = -math.inf  # a later candidate must beat the best so far to come first
        out = []
        for _, _, goal, size in chosen:
            scored = self.score(goal, size, bar)
            if scored is not None and scored.info > 0:
                out.append(scored)
                if best_only:
                    bar = max(bar, scored.utility)
        if cfg.lanes:
            for axis, index, entry, end in lane_runs(self.belief, self.field, allowed, self.config):
                scored = self.lane((axis, index), entry, end, bar)
                if scored is not None and scored.info > 0:
                    out.append(scored)
                    if best_only:
                        bar = max(bar, scored.utility)
        out.sort(key=lambda c: -c.utility)
        return out

    def held(self, goal: Candidate) -> Candidate | None:
        """Return the held goal re-scored: a lane sweep along the same lane to the same end
        (None when the lane is cut short of it), else the path to the goal while it still
        sees something."""
        if goal.lane is not None:
            along = 1 - goal.lane[0]
            scored = self.lane(goal.lane, int(goal.via[along]), int(goal.goal[along]))
            if scored is not None and tuple(scored.goal) != tuple(goal.goal):
                return None  # the lane is cut short of the held goal: choose afresh
            return scored
        scored = self.score(goal.goal, goal.frontier_size)
        if scored is None or scored.info <= 0:
            return None
        return scored


def deep_goals(
    belief: Belief, field: CostField, allowed: np.ndarray, config: UtilityConfig
) -> list[tuple[int, int]]:
    """Return goals in unobserved space the belief says are reachable: one per sector x ring.

    Around the robot, 16 sectors times rings at path energies of 1 .. `deep_rings` sensing
    ranges: in each, the allowed unobserved cell whose path energy is nearest the ring's. A
    robot whose belief is right (a good prediction) can so plan a sweep through open unknown
    ground; a wrong belief sends it into walls it has not seen.
    """
    cost = field.cost
    cand = allowed & ~np.asarray(belief.observed, dtype=bool) & ~field.blocked
    rings = config.sensing_radius * np.arange(1, config.deep_rings + 1)
    cand &= cost <= rings[-1] * 1.25
    rr, cc = np.nonzero(cand)
    if rr.size == 0:
        return []
    sectors = 16
    ang = np.arctan2(rr - field.start[0], cc - field.start[1])
    sector = ((ang + np.pi) / (2 * np.pi) * sectors).astype(np.int64) % sectors
    c = cost[rr, cc]
    goals = set()
    for ring in rings:
        gap = np.abs(c - ring)
        ok = gap <= 0.25 * ring
        if not ok.any():
            continue
        idx = np.flatnonzero(ok)
        # Per sector, the cell nearest the ring (lexsort: sector, then gap).
        order = idx[np.lexsort((gap[idx], sector[idx]))]
        first = np.unique(sector[order], return_index=True)[1]
        goals.update((int(rr[k]), int(cc[k])) for k in order[first])
    return sorted(goals)


def spread_goals(
    frontier: Frontier, allowed: np.ndarray, spacing_cells: float
) -> list[tuple[int, int]]:
    """Return reachable member cells of `frontier` about `spacing_cells` apart (at least one).

    Members are bucketed on a square grid of `spacing_cells`; each bucket offers the allowed
    member nearest its bucket's mean, so a long frontier offers goals along its length.
    """
    cells = frontier.cells[allowed[frontier.cells[:, 0], frontier.cells[:, 1]]]
    if cells.shape[0] == 0:
        return []
    k = max(1.0, float(spacing_cells))
    keys = np.floor(cells / k).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    goals = []
    for b in range(int(inverse.max()) + 1):
        members = cells[inverse == b]
        centre = members.mean(axis=0)
        best = members[int(np.argmin(((members - centre) ** 2).sum(axis=1)))]
        goals.append((int(best[0]), int(best[1])))
    return sorted(goals)
