"""Trial configs from user input over a world preset.

A preset (``sparse``, ...; `testbed.world.presets`) is a TOML table of the same fields as a
trial config (usually ``[terrain]`` and ``[terrain.obstacles]``). `trial_config` merges the
preset named by the ``world`` key beneath the caller's values, so explicit fields always win,
and records the preset's name in ``TrialConfig.world``. Every entry point that builds a trial
from user input (the CLI, study files) goes through `trial_config`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from testbed.app.trial import TrialConfig
from testbed.core.config import ConfigError, from_dict, merge
from testbed.world.presets import WORLDS_DIR, load_world, world_names
from testbed.world.terrain import TerrainConfig
from testbed.world.terrain_file import check_file_matches, load_terrain_file

__all__ = ["DEFAULT_WORLD", "WORLDS_DIR", "load_world", "trial_config", "world_names"]

DEFAULT_WORLD = "sparse"


def trial_config(data: Mapping[str, Any] | None = None) -> TrialConfig:
    """Return the TrialConfig of `data` (nested fields) over its world preset's fields."""
    data = dict(data or {})
    name = data.get("world", DEFAULT_WORLD)
    if not isinstance(name, str):
        raise ConfigError(f"TrialConfig.world: expected a preset name, got {name!r}")
    resolved = merge(load_world(name), data)
    resolved["world"] = name
    return from_dict(TrialConfig, _with_file_fields(resolved, data))


def _with_file_fields(resolved: dict[str, Any], given: Mapping[str, Any]) -> dict[str, Any]:
    """Return `resolved` with terrain size, resolution and obstacle fraction from terrain.file.

    A world file fixes them; values the caller gave (`given`) that the file contradicts are
    a ConfigError naming both, a preset's values give way to the file.
    """
    terrain = resolved.get("terrain")
    if not isinstance(terrain, Mapping) or terrain.get("file") is None:
        return resolved
    cfg = from_dict(TerrainConfig, terrain, prefix="TrialConfig.terrain.")
    assert cfg.file is not None
    tf = load_terrain_file(cfg.file, cfg.resolution, cfg.z_max)
    mine = given.get("terrain") if isinstance(given.get("terrain"), Mapping) else {}
    mine_ob = mine.get("obstacles") if isinstance(mine.get("obstacles"), Mapping) else {}
    check_file_matches(
        tf,
        cfg.size if "size" in mine else tf.size,
        cfg.resolution if "resolution" in mine else tf.resolution,
        cfg.obstacles.fraction if "fraction" in mine_ob else tf.fraction,
    )
    obstacles = dict(terrain.get("obstacles") or {}, fraction=tf.fraction)
    filled = dict(terrain, size=list(tf.size), resolution=tf.resolution, obstacles=obstacles)
    return dict(resolved, terrain=filled)
