"""Exploration planner of 4CNet-E (paper Section IV.C): frontiers, Eq. 15-17 utility,
energy-optimal grid paths, elastic-band control and the per-robot decentralized policy.

Works on numpy arrays only (no MuJoCo), so it runs on a real robot's maps.
"""

from planner.config import WEIGHT_PRESETS, PlannerConfig
from planner.elastic_band import ElasticBand, deform_band, resample_path, wrap_angle
from planner.frontiers import (
    Frontier,
    find_frontiers,
    frontier_labels,
    frontier_mask,
    reachable_goal,
)
from planner.policy import ExplorationPolicy
from planner.utility import (
    Belief,
    Candidate,
    CostField,
    cost_field,
    evaluate_frontiers,
    evaluate_goal,
    information_gain,
)
from testbed.core.grid import (
    GridPath,
    astar,
    build_graph,
    costs_from,
    grid_path,
    inflate_obstacles,
    path_to,
)

__all__ = [
    "WEIGHT_PRESETS",
    "Belief",
    "Candidate",
    "CostField",
    "ElasticBand",
    "ExplorationPolicy",
    "Frontier",
    "GridPath",
    "PlannerConfig",
    "astar",
    "build_graph",
    "cost_field",
    "costs_from",
    "deform_band",
    "evaluate_frontiers",
    "evaluate_goal",
    "find_frontiers",
    "frontier_labels",
    "frontier_mask",
    "grid_path",
    "inflate_obstacles",
    "information_gain",
    "path_to",
    "reachable_goal",
    "resample_path",
    "wrap_angle",
]
