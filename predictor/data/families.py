"""World generator families for map-trajectory datasets: what the terrains of D_MT look like.

A family replaces the terrain fields of a `DataPreset` (relief and obstacles) and keeps its
grid, sample count and robots, so datasets of several families train and evaluate the same
networks (``fourcnet data generate --family NAME``; mix them with ``fourcnet train ...
--mix``). The three:

- ``sparse``: the preset's own terrain (Diamond-Square, persistence 0.55; bushes, trunk
  clusters and bent beds on 9 % of the area) — the D_MT every shipped network trained on.
- ``garden``: the exploration study's ``garden`` world (``assets/worlds/garden.toml``, a test
  keeps the two equal): hedges, flower-bed combs, groves, bushes and trunks on 20 % of the
  area, three in ten grown onto another; 60 % of the relief in smooth hills.
- ``rocky``: a family held out from training to measure generalisation: angular boulders and
  bent ridges of overlapping boulders (obstacle kinds no other family uses) on 15 % of the
  area, on rough Diamond-Square ground (persistence 0.7) with 60 % of the relief in ridged
  noise (sharp crests instead of round hills).
- ``mixed``: randomised generator parameters, drawn per map from the map's terrain seed
  (`terrain_config`): roughness, hills, hill radius, ridges, obstacle density, gap, joins,
  a random subset of the six garden/sparse obstacle kinds with random shares, and thicket
  patches on a third of the maps (`MIXED` lists the ranges). It never draws the rocky
  family's kinds, so ``rocky`` stays held out from a network trained on ``mixed``.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from predictor.data.presets import DataPreset
from testbed.core.config import ConfigError
from testbed.world.obstacles import ObstacleConfig
from testbed.world.terrain import Terrain, TerrainConfig, generate_terrain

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

MIXED: dict[str, tuple[float, float]] = {
    "roughness": (0.45, 0.72),
    "hills": (0.0, 0.7),
    "hill_radius": (1.5, 4.0),
    "ridges": (0.0, 0.5),
    "fraction": (0.06, 0.18),
    "min_gap": (0.6, 0.9),
    "join": (0.2, 0.45),
    "patches": (0.2, 0.4),  # on PATCHED_SHARE of the maps; the rest have none
    "patch_radius": (1.0, 3.0),
    "clustered": (0.5, 0.9),
}
"""The ``mixed`` family's ranges: each parameter is uniform in (low, high) per map."""
MIXED_KINDS = ("grove", "hedge", "plot", "bed", "trees")
"""Obstacle kinds the ``mixed`` family draws a subset of, big kinds first (never rock or
outcrop); every map also has bushes, placed last to fill the gaps."""
MIXED_TRIES = 8
"""Parameter draws per map before `family_terrain` gives up (a draw whose obstacles cannot be
placed at its density is replaced by the next)."""
PATCHED_SHARE = 1.0 / 3.0
RANDOMISED = ("mixed",)
"""Families whose terrain fields are drawn per map (`terrain_config`)."""
FAMILIES["mixed"] = {"roughness": 0.55, "hills": 0.0, "hill_radius": 2.5, "ridges": 0.0,
                     "obstacles": ObstacleConfig()}  # placeholders: drawn per map


def with_family(preset: DataPreset, family: str) -> DataPreset:
    """Return ``preset`` with the terrain of generator family ``family``.

    Raise ConfigError naming the families when ``family`` is not one.
    """
    if family not in FAMILIES:
        raise ConfigError(
            f"unknown data family {family!r}; choose one of {', '.join(FAMILIES)}"
        )
    return dataclasses.replace(preset, family=family, **FAMILIES[family])


def family_spec(family: str) -> dict | None:
    """Return what a randomised family draws from (ranges, kinds, shares; for manifests and
    generation keys), or None for a fixed family (its fields are in the preset itself)."""
    if family not in RANDOMISED:
        return None
    return {
        "parameters": {k: list(v) for k, v in MIXED.items()},
        "kinds": [*MIXED_KINDS, "bush"],
        "patched_share": PATCHED_SHARE,
        "tries": MIXED_TRIES,
        "note": "drawn per map from the terrain seed; the preset's terrain fields are unused",
    }


def terrain_config(preset: DataPreset, terrain_seed: int, attempt: int = 0) -> TerrainConfig:
    """Return the TerrainConfig of map ``terrain_seed`` of ``preset``.

    A fixed family's maps share ``preset.terrain_config()``. A randomised family (``mixed``)
    draws its parameters from a generator seeded by the terrain seed (and ``attempt``, see
    `family_terrain`), so map k of any dataset of that family is the same world, and
    generation stays resumable shard by shard.
    """
    base = preset.terrain_config()
    if preset.family not in RANDOMISED:
        return base
    rng = np.random.default_rng(np.random.SeedSequence([terrain_seed, 0x31A3ED, attempt]))

    def draw(name: str) -> float:
        lo, hi = MIXED[name]
        return float(rng.uniform(lo, hi))

    relief = {k: draw(k) for k in ("roughness", "hills", "hill_radius", "ridges")}
    picked = rng.random(len(MIXED_KINDS)) < 0.5
    kinds = (*(k for k, p in zip(MIXED_KINDS, picked, strict=True) if p), "bush")
    shares = tuple(float(w) for w in rng.dirichlet(np.ones(len(kinds))))
    fraction, min_gap, join = draw("fraction"), draw("min_gap"), draw("join")
    patched = bool(rng.random() < PATCHED_SHARE)
    patches, patch_radius, clustered = draw("patches"), draw("patch_radius"), draw("clustered")
    obstacles = ObstacleConfig(
        fraction=fraction,
        min_gap=min_gap,
        border=0.7,
        join=join,
        kinds=kinds,
        shares=shares,
        patches=patches if patched else 0.0,
        patch_radius=patch_radius,
        clustered=clustered,
    )
    return dataclasses.replace(base, obstacles=obstacles, **relief)


def family_terrain(preset: DataPreset, terrain_seed: int) -> Terrain:
    """Return map ``terrain_seed`` of ``preset``'s family, generated.

    For ``mixed``, a parameter draw whose obstacle density cannot be placed (placement's
    ConfigError) is replaced by the next draw of the same seed, up to `MIXED_TRIES`; the
    last error is raised if none fits.
    """
    if preset.family not in RANDOMISED:
        return generate_terrain(preset.terrain_config(), terrain_seed)
    error: ConfigError | None = None
    for attempt in range(MIXED_TRIES):
        try:
            return generate_terrain(terrain_config(preset, terrain_seed, attempt), terrain_seed)
        except ConfigError as exc:
            error = exc
    raise ConfigError(
        f"family {preset.family!r}, terrain seed {terrain_seed}: no parameter draw of "
        f"{MIXED_TRIES} placed its obstacles; last: {error}"
    )
