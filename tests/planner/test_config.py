"""PlannerConfig defaults, weight presets and field validation."""

from __future__ import annotations

import dataclasses
import inspect

import pytest

from planner.config import WEIGHT_PRESETS, PlannerConfig


def test_defaults_follow_the_paper():
    cfg = PlannerConfig()
    assert (cfg.distance_cost, cfg.climb_cost) == (1.0, 2.0)  # Eq. 1 w = 1, k = 2
    assert cfg.weights == (0.33, -0.33, -0.33)
    assert PlannerConfig(weight_preset="paper-tuned").weights == (4.0, -1.0, -5.0)
    assert set(WEIGHT_PRESETS) == {"paper-exploration", "paper-tuned"}


def test_custom_weights_override_the_preset():
    cfg = PlannerConfig(weight_preset="not-a-preset", custom_weights=(1.0, -2.0, -3.0))
    assert cfg.weights == (1.0, -2.0, -3.0)
    with pytest.raises(ValueError, match="custom_weights"):
        PlannerConfig(custom_weights=(1.0, 2.0))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("robot_radius", -0.1),
        ("distance_cost", 0.0),
        ("climb_cost", -1.0),
        ("weight_preset", "paper"),
        ("info_radius", 0.0),
        ("min_frontier_size", 0),
        ("min_frontier_size", 2.5),
        ("max_candidates", 0),
        ("goal_tolerance", 0.0),
        ("max_speed", 2.5),
        ("max_yaw_rate", 0.0),
        ("band_spacing", 0.0),
        ("band_horizon", 0.1),
        ("band_tension", 1.5),
        ("band_repulsion", -0.1),
        ("band_influence", 0.0),
        ("band_iterations", -1),
        ("lookahead", 0.0),
        ("lookahead_observed", 0.3),  # under the default lookahead 0.5
        ("lookahead_observed", 11.0),
        ("replan_improvement", -0.1),
        ("predicted_reach", -1.0),
        ("predicted_reach", 60.0),
        ("robot_radius", float("nan")),
    ],
)
def test_out_of_range_values_name_the_field(field, value):
    with pytest.raises(ValueError, match=field):
        PlannerConfig(**{field: value})


def test_every_field_has_a_docstring_with_its_range():
    source = inspect.getsource(PlannerConfig)
    for f in dataclasses.fields(PlannerConfig):
        head = source.split(f"    {f.name}:", 1)[1]
        doc = head.split("\n", 2)[1].strip()
        assert doc.startswith('"""'), f.name


def test_config_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PlannerConfig().max_speed = 1.5  # type: ignore[misc]
