"""Shared helpers of the planner tests: configs from flat field names, one cycle's candidates."""

from __future__ import annotations

import dataclasses

import numpy as np

from planner.belief import Belief, CostField, cost_field
from planner.config import NavigationConfig, PlannerConfig, TerritoryConfig, UtilityConfig
from planner.frontiers import Frontier
from planner.goals import Candidate
from planner.nearest import NearestFrontier
from planner.paper import PaperUtility
from planner.visibility import VisibilityUtility

_GROUPS = {
    **{f.name: ("utility", f.name) for f in dataclasses.fields(UtilityConfig)},
    **{f.name: ("navigation", f.name) for f in dataclasses.fields(NavigationConfig)},
    "territory": ("territory", "mode"),
    "territory_weight": ("territory", "weight"),
}
UTILITIES = {"paper": PaperUtility, "visibility": VisibilityUtility, "nearest": NearestFrontier}


def config(**flat) -> PlannerConfig:
    """Return a `PlannerConfig` from flat field names (``robot_radius=0``, ``territory=...``)."""
    top: dict = {}
    groups: dict[str, dict] = {"utility": {}, "navigation": {}, "territory": {}}
    for key, value in flat.items():
        if key in ("distance_cost", "climb_cost"):
            top[key] = value
        else:
            group, name = _GROUPS[key]
            groups[group][name] = value
    return PlannerConfig(
        **top,
        utility=UtilityConfig(**groups["utility"]),
        navigation=NavigationConfig(**groups["navigation"]),
        territory=TerritoryConfig(**groups["territory"]),
    )


def cycle(
    kind: str,
    belief: Belief,
    start: tuple[int, int],
    cfg: PlannerConfig,
    energy_left: float | None = None,
    field: CostField | None = None,
):
    """Return the `kind` utility's cycle on `belief` from `start` (one Dijkstra run)."""
    utility = UTILITIES[kind](cfg)
    if field is None:
        field = cost_field(belief, start, cfg, utility.limit(energy_left))
    return utility.cycle(belief, field, energy_left)


def candidates(
    kind: str,
    belief: Belief,
    frontiers: list[Frontier],
    start: tuple[int, int],
    cfg: PlannerConfig,
    energy_left: float | None = None,
    field: CostField | None = None,
    **kwargs,
) -> list[Candidate]:
    """Return the `kind` utility's candidates on `belief` from `start`, best first."""
    return cycle(kind, belief, start, cfg, energy_left, field).candidates(frontiers, **kwargs)


def open_belief(shape: tuple[int, int], observed: np.ndarray, res: float) -> Belief:
    """Return a flat, obstacle-free belief with `observed` cells seen."""
    return Belief(np.zeros(shape, np.float32), observed, res)
