"""The planner registry: the core planners by name, built from the trial's config."""

from __future__ import annotations

import pytest

from planner.base import Planner
from planner.config import PlannerConfig
from planner.nearest import NearestFrontier
from planner.paper import PaperUtility
from planner.policy import ExplorationPolicy
from planner.registry import DEFAULT, PLANNERS
from planner.visibility import VisibilityUtility
from testbed.core.config import ConfigError
from testbed.core.plugins import Context


def test_three_core_planners_each_an_exploration_policy_with_its_utility():
    assert PLANNERS.names("core") == ["nearest-frontier", "paper", "visibility"]
    assert DEFAULT == "visibility"
    cfg = PlannerConfig()
    kinds = {"visibility": VisibilityUtility, "paper": PaperUtility,
             "nearest-frontier": NearestFrontier}  # fmt: skip
    for name, utility in kinds.items():
        entry = PLANNERS.get(name)
        assert entry.tier == "core" and entry.distribution == "fourcnet" and entry.summary
        planner = PLANNERS.make(name, Context(config=cfg, seed=3, resolution=0.1))
        assert isinstance(planner, ExplorationPolicy) and isinstance(planner, Planner)
        assert type(planner.utility) is utility and planner.config is cfg
    assert PLANNERS.make("paper").config == PlannerConfig()  # no config: the defaults


def test_an_unknown_planner_is_a_config_error_listing_the_names():
    with pytest.raises(ConfigError) as err:
        PLANNERS.make("greedy")
    message = str(err.value)
    assert "unknown planner 'greedy'" in message
    assert "core: nearest-frontier, paper, visibility" in message
    with pytest.raises(ConfigError, match="PlannerConfig"):
        PLANNERS.make("paper", config={"utility": {}})


def test_an_in_process_planner_is_found_by_name():
    PLANNERS.register("test-still", lambda ctx: ExplorationPolicy(ctx.config))
    try:
        assert "test-still" in PLANNERS.names("plugin")
        assert isinstance(PLANNERS.make("test-still", config=PlannerConfig()), Planner)
    finally:
        PLANNERS.unregister("test-still")
    assert "test-still" not in PLANNERS.names()
