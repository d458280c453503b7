"""The paper's frontier utility (Eq. 15-17) on a robot's belief: the ``paper`` planner.

For a frontier goal ``g`` reached by the minimum-energy path ``tau`` from the robot::

    I(g) = (1 / |A_dr|) * sum_{A_dr, unobserved} traversability * uncertainty      (Eq. 16)
    T(g) = sum_{cells of tau} m(x, y)          (heights in metres)                   (Eq. 17)
    D(g) = length of tau in metres
    U(g) = alpha * I + beta * T_norm + gamma * D_norm                                (Eq. 15)

``A_dr`` is the disc of radius ``d_r`` around ``g``; ``|A_dr|`` counts *all* its cells (as in
Eq. 16), so observed cells and cells beyond the map contribute zero rather than shrinking the
denominator: a goal whose surroundings are mostly known is worth less. Traversability is
``1 - obstacle`` of the predicted map (or ``1 - obstacle probability`` when the predictor gives
one), uncertainty is ``1 - confidence``, and 1 everywhere for predictors without a confidence
network (the paper's uniform uncertainty score).

Normalisation, so that one set of weights works on any map: with ``L = hypot(H, W)`` the map
diagonal in cells, ``T_norm = T / (z_max * L)`` and ``D_norm = D / (resolution * L)``. Both are
map-constant rescalings of Eq. 17 and of D (a path's sum of heights still grows with its
length, as in the paper), are independent of map size and resolution, and lie in [0, 1] for
any path no longer than the diagonal. I is already in [0, 1]. The signs come from the weights
(`UtilityConfig.weights`): reward I, penalise T and D.

Each frontier cluster offers one goal, its reachable member nearest the centroid; the Dijkstra
run stops at the energy left, so every candidate is affordable.
"""

from __future__ import annotations

import math

import numpy as np

from planner.belief import Belief, CostField
from planner.config import PlannerConfig
from planner.frontiers import Frontier, reachable_goal
from planner.goals import Candidate, allowed_goals, goal_path, path_terms
from testbed.core.grid import disc_offsets_mask, disc_window


def information_gain(density: np.ndarray, goal: tuple[int, int], radius_cells: float) -> float:
    """Return I of Eq. 16 (in [0, 1]): `density` summed over the disc at `goal` / disc cells."""
    window, sub = disc_window(density.shape, goal, radius_cells)
    area = int(disc_offsets_mask(radius_cells).sum())  # |A_dr|: the whole disc, in-map or not
    return float(density[window][sub].sum() / area)


class PaperUtility:
    """Eq. 15-17 on frontier goals the energy left can pay for."""

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config

    def limit(self, energy_left: float | None) -> float | None:
        """Return `energy_left`: goals beyond the budget are never candidates."""
        return energy_left

    def cycle(self, belief: Belief, field: CostField, energy_left: float | None) -> PaperCycle:
        """Return the Eq. 15-17 scorer of one planning cycle."""
        return PaperCycle(self.config, belief, field, energy_left)


class PaperCycle:
    """Eq. 15-17 on one belief: Eq. 16's integrand computed once, each goal's path walked."""

    def __init__(
        self, config: PlannerConfig, belief: Belief, field: CostField, energy_left: float | None
    ) -> None:
        self.config, self.belief, self.field = config, belief, field
        self.budget = math.inf if energy_left is None else float(energy_left)
        self.density = belief.info_density()

    def score(self, goal: tuple[int, int], frontier_size: int = 0) -> Candidate | None:
        """Return the `Candidate` of `goal` with its Eq. 15 utility, or None if unreached."""
        goal = (int(goal[0]), int(goal[1]))
        found = goal_path(self.belief, self.field, goal, self.config)
        if found is None:
            return None
        cells, path = found
        trav, t_norm, d_norm = path_terms(self.belief, cells, path)
        cfg = self.config.utility
        info = information_gain(self.density, goal, cfg.info_radius / self.belief.resolution)
        alpha, beta, gamma = cfg.weights
        utility = alpha * info + beta * t_norm + gamma * d_norm
        return Candidate(
            goal, info, trav, path.length_m, t_norm, d_norm, path.cost, utility, path, frontier_size
        )

    def candidates(
        self, frontiers: list[Frontier], skip_near: np.ndarray | None = None
    ) -> list[Candidate]:
        """Return affordable frontier candidates by Eq. 15 utility, best first.

        Each frontier's goal is its member cell nearest the centroid among those reachable
        within the budget and clear of `skip_near`; of those, the `max_candidates` cheapest
        in path energy (larger cluster first on ties) are scored.
        """
        allowed = allowed_goals(self.belief, self.field, self.config, skip_near, self.budget)
        options = []
        for frontier in frontiers:
            goal = reachable_goal(frontier, allowed)
            if goal is not None:
                cost = float(self.field.cost[goal])
                options.append((cost, -frontier.size, goal, frontier.size))
        options.sort()
        out = []
        for _, _, goal, size in options[: self.config.utility.max_candidates]:
            scored = self.score(goal, size)
            if scored is not None and scored.cost <= self.budget:
                out.append(scored)
        out.sort(key=lambda c: -c.utility)
        return out

    def held(self, goal: Candidate) -> Candidate | None:
        """Return the held goal re-scored, or None when unreached or over the budget."""
        scored = self.score(goal.goal, goal.frontier_size)
        if scored is None or scored.cost > self.budget:
            return None
        return scored
