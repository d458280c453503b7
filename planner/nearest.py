"""Nearest-frontier exploration (Yamauchi 1997, what ``explore_lite`` users know): the
``nearest-frontier`` planner.

Every planning cycle the robot heads for the nearest reachable frontier: of every frontier
cluster of at least `min_frontier_size` cells, the member cell cheapest to reach on the
cycle's cost field (the Eq. 1 energy of the A* path on the belief: its length times
`distance_cost` on flat ground), and of those the cheapest. Nothing else of the prediction is
used: not its confidence, not what lies beyond the frontier, not the teammates' trajectories
or territories. The budget does not prune goals (the robot drives until its energy runs out).
A held goal is kept while it is still a frontier cell and the new nearest is not closer by
`replan_improvement` of its energy.
"""

from __future__ import annotations

import numpy as np

from planner.belief import Belief, CostField
from planner.config import PlannerConfig
from planner.frontiers import Frontier, frontier_mask
from planner.goals import Candidate, allowed_goals, candidate, goal_path


class NearestFrontier:
    """Goal: the reachable frontier cell nearest the robot by path energy."""

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config

    def limit(self, energy_left: float | None) -> float | None:
        """Return None: every reachable frontier is a candidate."""
        return None

    def cycle(self, belief: Belief, field: CostField, energy_left: float | None) -> NearestCycle:
        """Return the scorer of one planning cycle."""
        return NearestCycle(self.config, belief, field)


class NearestCycle:
    """Nearest frontier on one belief: utility = minus the path energy to the goal."""

    def __init__(self, config: PlannerConfig, belief: Belief, field: CostField) -> None:
        self.config, self.belief, self.field = config, belief, field

    def score(self, goal: tuple[int, int], frontier_size: int = 0) -> Candidate | None:
        """Return the `Candidate` of `goal` (info 1, utility minus its path energy), or None
        if unreached."""
        goal = (int(goal[0]), int(goal[1]))
        found = goal_path(self.belief, self.field, goal, self.config)
        if found is None:
            return None
        cells, path = found
        return candidate(self.belief, cells, path, 1.0, -path.cost, frontier_size)

    def candidates(
        self, frontiers: list[Frontier], skip_near: np.ndarray | None = None
    ) -> list[Candidate]:
        """Return one candidate per frontier cluster, its reachable member cheapest to reach
        (clear of `skip_near`), nearest first."""
        allowed = allowed_goals(self.belief, self.field, self.config, skip_near)
        options = []
        for frontier in frontiers:
            cells = frontier.cells[allowed[frontier.cells[:, 0], frontier.cells[:, 1]]]
            if cells.shape[0] == 0:
                continue
            costs = self.field.cost[cells[:, 0], cells[:, 1]]
            k = int(np.argmin(costs))
            goal = (int(cells[k, 0]), int(cells[k, 1]))
            options.append((float(costs[k]), -frontier.size, goal, frontier.size))
        options.sort()
        out = [self.score(goal, size) for _, _, goal, size in options]
        out = [c for c in out if c is not None]
        out.sort(key=lambda c: -c.utility)
        return out

    def held(self, goal: Candidate) -> Candidate | None:
        """Return the held goal re-scored while it is a reachable frontier cell, else None."""
        observed = np.asarray(self.belief.observed, dtype=bool)
        if not frontier_mask(observed, self.belief.obstacles)[goal.goal]:
            return None
        return self.score(goal.goal, goal.frontier_size)
