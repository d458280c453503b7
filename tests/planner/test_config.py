"""PlannerConfig defaults, weight presets, the grouping by concern and field validation."""

from __future__ import annotations

import dataclasses
import inspect
import re

import pytest

from planner.config import (
    WEIGHT_PRESETS,
    NavigationConfig,
    PlannerConfig,
    TerritoryConfig,
    UtilityConfig,
)
from testbed.core.config import ConfigError, from_dict, to_dict
from tests.planner.helpers import config

CONFIGS = (PlannerConfig, UtilityConfig, TerritoryConfig, NavigationConfig)


def test_defaults_follow_the_paper():
    cfg = PlannerConfig()
    assert (cfg.distance_cost, cfg.climb_cost) == (1.0, 2.0)  # Eq. 1 w = 1, k = 2
    assert cfg.utility.weights == (0.33, -0.33, -0.33)
    assert UtilityConfig(weight_preset="paper-tuned").weights == (4.0, -1.0, -5.0)
    assert set(WEIGHT_PRESETS) == {"paper-exploration", "paper-tuned"}
    assert cfg.utility.sensing_radius == 1.5 and cfg.territory.mode == "balanced"


def test_custom_weights_override_the_preset():
    cfg = UtilityConfig(weight_preset="not-a-preset", custom_weights=(1.0, -2.0, -3.0))
    assert cfg.weights == (1.0, -2.0, -3.0)
    with pytest.raises(ValueError, match="custom_weights"):
        UtilityConfig(custom_weights=(1.0, 2.0))


@pytest.mark.parametrize(
    ("field", "value", "owner"),
    [
        ("robot_radius", -0.1, "NavigationConfig"),
        ("distance_cost", 0.0, "PlannerConfig"),
        ("climb_cost", -1.0, "PlannerConfig"),
        ("weight_preset", "paper", "UtilityConfig"),
        ("info_radius", 0.0, "UtilityConfig"),
        ("min_frontier_size", 0, "UtilityConfig"),
        ("min_frontier_size", 2.5, "UtilityConfig"),
        ("max_candidates", 0, "UtilityConfig"),
        ("goal_tolerance", 0.0, "NavigationConfig"),
        ("max_speed", 2.5, "NavigationConfig"),
        ("max_yaw_rate", 0.0, "NavigationConfig"),
        ("band_spacing", 0.0, "NavigationConfig"),
        ("band_horizon", 0.1, "NavigationConfig"),
        ("band_tension", 1.5, "NavigationConfig"),
        ("band_repulsion", -0.1, "NavigationConfig"),
        ("band_influence", 0.0, "NavigationConfig"),
        ("band_iterations", -1, "NavigationConfig"),
        ("lookahead", 0.0, "NavigationConfig"),
        ("lookahead_observed", 0.3, "NavigationConfig"),  # under the default lookahead 0.5
        ("lookahead_observed", 11.0, "NavigationConfig"),
        ("replan_improvement", -0.1, "UtilityConfig"),
        ("territory_weight", 1.5, "TerritoryConfig"),
        ("robot_radius", float("nan"), "NavigationConfig"),
    ],
)
def test_out_of_range_values_name_the_config_and_field(field, value, owner):
    name = {"territory_weight": "weight"}.get(field, field)
    with pytest.raises(ValueError, match=rf"{owner}\.{name}"):
        config(**{field: value})


def test_every_field_has_a_docstring_without_history():
    for cls in CONFIGS:
        source = inspect.getsource(cls)
        for f in dataclasses.fields(cls):
            head = source.split(f"    {f.name}:", 1)[1]
            doc = head.split("\n", 2)[1].strip()
            assert doc.startswith('"""'), (cls.__name__, f.name)
        assert not re.search(r"session|since|used to|before session|default up to", source), cls


def test_a_trial_config_dict_round_trips_and_unknown_or_deleted_keys_are_named():
    cfg = config(robot_radius=0.2, territory="starts", lanes=False, custom_weights=(1, -1, -1))
    data = to_dict(cfg)
    assert set(data) == {"distance_cost", "climb_cost", "utility", "territory", "navigation",
                         "belief"}
    assert from_dict(PlannerConfig, data) == cfg
    for gone in ("roll_guard", "potential_weight", "sliver_weight", "predicted_reach"):
        group = "navigation" if gone == "roll_guard" else "utility"
        with pytest.raises(ConfigError, match=f"unknown config key .*{gone}"):
            from_dict(PlannerConfig, {group: {gone: 1}})
    # The planner is chosen by name (TrialConfig.planner), not by a utility field.
    with pytest.raises(ConfigError, match="PlannerConfig.utility: expected a table"):
        from_dict(PlannerConfig, {"utility": "paper"})


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        NavigationConfig().max_speed = 1.5  # type: ignore[misc]
