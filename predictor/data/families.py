"""World generator families for map-trajectory datasets: what the terrains of D_MT look like.

A family replaces the terrain fields of a `DataPreset` (relief and obstacles) and keeps its
grid, sample count and robots, so datasets of several families train and evaluate the same
networks (``fourcnet data generate --family NAME``; mix them with ``fourcnet train ...
--mix``). The three:

- ``sparse``: the preset's own terrain (Diamond-Square, persistence 0.55; bushes, trunk
  clusters and bent beds on 9 % of the area) — the D_MT every shipped network trained on.
- ``garden``: the exploration study's ``garden`` world (``runs/worlds/garden.toml``, a test
  keeps the two equal): hedges, flower-bed combs, groves, bushes and trunks on 20 % of the
  area, three in ten grown onto another; 60 % of the relief in smooth hills.
- ``rocky``: a family held out from training to measure generalisation: angular boulders and
  bent ridges of overlapping boulders (obstacle kinds no other family uses) on 15 % of the
  area, on rough Diamond-Square ground (persistence 0.7) with 60 % of the relief in ridged
  noise (sharp crests instead of round hills).
"""

from __future__ import annotations

import dataclasses

from predictor.data.presets import DataPreset
from testbed.core.config import ConfigError
from testbed.world.obstacles import ObstacleConfig

FAMILIES: dict[str, dict] = {
    "sparse": {"roughness": 0.55, "hills": 0.0, "hill_radius": 2.5, "ridges": 0.0,
               "obstacles": ObstacleConfig()},
    "garden": {
        "roughness": 0.5, "hills": 0.6, "hill_radius": 2.5, "ridges": 0.0,
        "obstacles": ObstacleConfig(
            fraction=0.20, min_gap=0.7, border=0.7, join=0.3,
            kinds=("grove", "hedge", "plot", "bed", "bush", "trees"),
            shares=(1.0, 4.0, 3.0, 0.5, 1.5, 0.5),
        ),
    },
    "rocky": {
        "roughness": 0.7, "hills": 0.0, "hill_radius": 2.5, "ridges": 0.6,
        "obstacles": ObstacleConfig(
            fraction=0.15, min_gap=0.7, border=0.7, join=0.2,
            kinds=("outcrop", "rock"), shares=(2.0, 1.0),
        ),
    },
}
"""Family name -> the DataPreset terrain fields it sets."""


def with_family(preset: DataPreset, family: str) -> DataPreset:
    """Return ``preset`` with the terrain of generator family ``family``.

    Raise ConfigError naming the families when ``family`` is not one.
    """
    if family not in FAMILIES:
        raise ConfigError(
            f"unknown data family {family!r}; choose one of {', '.join(FAMILIES)}"
        )
    return dataclasses.replace(preset, family=family, **FAMILIES[family])
