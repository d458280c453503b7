"""World presets: named TOML tables of trial fields, shipped in the package data's
``worlds/`` folder (`testbed.core.resources`).

A preset (``sparse``, ``hilly-garden``, ...) holds the fields of a trial config that make a
world, usually ``[terrain]`` and ``[terrain.obstacles]``. This module only finds and reads
them; `testbed.app.worlds.trial_config` merges one beneath a caller's fields.
"""

from __future__ import annotations

from typing import Any

from testbed.core.config import ConfigError, load_toml
from testbed.core.resources import assets_dir

WORLDS_DIR = assets_dir() / "worlds"
"""The folder of the world presets, ``<name>.toml`` each."""


def world_names() -> tuple[str, ...]:
    """Return the names of the world presets in `WORLDS_DIR`, sorted."""
    return tuple(sorted(p.stem for p in WORLDS_DIR.glob("*.toml")))


def load_world(name: str) -> dict[str, Any]:
    """Return the nested TrialConfig overrides of world preset `name`."""
    path = WORLDS_DIR / f"{name}.toml"
    if not path.is_file():
        raise ConfigError(
            f"TrialConfig.world = {name!r}: no preset {path}; choose one of "
            f"{', '.join(world_names())}"
        )
    data = load_toml(path, "world preset")
    if "world" in data:
        raise ConfigError(f"world preset {path} must not set 'world' itself")
    return data
