"""Factories of the core planners, registered as ``fourcnet.planners`` entry points.

Each takes a `testbed.core.plugins.Context` whose ``config`` is the trial's `PlannerConfig`
(None: the defaults) and returns one robot's `planner.policy.ExplorationPolicy` with the
planner's utility. Cheap to import: the planner modules load when a factory runs.
"""

from __future__ import annotations

from typing import Any

from planner.config import PlannerConfig
from testbed.core.config import ConfigError
from testbed.core.plugins import Context, component


def _config(ctx: Context) -> PlannerConfig:
    """Return the `PlannerConfig` of `ctx` (the defaults when it has none)."""
    if ctx.config is None:
        return PlannerConfig()
    if not isinstance(ctx.config, PlannerConfig):
        raise ConfigError(
            f"a core planner's config is a PlannerConfig, got {type(ctx.config).__name__}"
        )
    return ctx.config


@component(
    tier="core",
    summary="gain the LiDAR would newly see per unit of energy, on frontier, deep and lane "
    "goals (default)",
)
def visibility(ctx: Context) -> Any:
    """Visibility utility (planner.visibility)."""
    from planner.policy import ExplorationPolicy
    from planner.visibility import VisibilityUtility

    cfg = _config(ctx)
    return ExplorationPolicy(cfg, VisibilityUtility(cfg))


@component(tier="core", summary="the paper's Eq. 15-17 utility, alpha I + beta T + gamma D")
def paper(ctx: Context) -> Any:
    """Eq. 15-17 utility (planner.paper)."""
    from planner.paper import PaperUtility
    from planner.policy import ExplorationPolicy

    cfg = _config(ctx)
    return ExplorationPolicy(cfg, PaperUtility(cfg))


@component(tier="core", summary="Yamauchi's nearest reachable frontier by path energy")
def nearest_frontier(ctx: Context) -> Any:
    """Nearest frontier (planner.nearest)."""
    from planner.nearest import NearestFrontier
    from planner.policy import ExplorationPolicy

    cfg = _config(ctx)
    return ExplorationPolicy(cfg, NearestFrontier(cfg))


@component(
    tier="experimental",
    summary="explores nothing itself: drives to goals set from outside (fourcnet robot "
    "--planner external, /robotK/goal_pose)",
)
def external(ctx: Context) -> Any:
    """Goals from outside (planner.external)."""
    from planner.external import ExternalGoals

    return ExternalGoals(_config(ctx))
