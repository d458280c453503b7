"""Reinforcement-learning environments over the trial, at the decision level (docs/envs.md).

- ``fourcnet/Explore-v0``: PettingZoo parallel env, one agent per robot
  (`testbed.app.envs.explore.ExploreEnv`; ``make("fourcnet/Explore-v0", ...)``).
- ``fourcnet/ExploreSingle-v0``: Gymnasium env of robot 0, registered with
  ``gymnasium.register`` on import (``gymnasium.make("fourcnet/ExploreSingle-v0", ...)``, or
  ``"testbed.app.envs:fourcnet/ExploreSingle-v0"`` without importing first).

The ID's version goes up whenever observation, reward or dynamics change.
"""

from __future__ import annotations

from typing import Any

from testbed.core.config import ConfigError

try:
    import gymnasium
    import pettingzoo  # noqa: F401
except ImportError as e:  # pragma: no cover - depends on the install
    raise ConfigError(
        f"the RL environments need gymnasium and pettingzoo ({e.name} is missing); "
        "install them with: pip install 'fourcnet[rl]'"
    ) from None

PARALLEL_ID = "fourcnet/Explore-v0"
SINGLE_ID = "fourcnet/ExploreSingle-v0"

if SINGLE_ID not in gymnasium.registry:
    gymnasium.register(id=SINGLE_ID, entry_point="testbed.app.envs.single:ExploreSingleEnv")


def make(env_id: str, **kwargs: Any) -> Any:
    """Return the env of `env_id` built with `kwargs` (`ExploreEnv` / `ExploreSingleEnv`)."""
    if env_id == PARALLEL_ID:
        from testbed.app.envs.explore import ExploreEnv

        return ExploreEnv(**kwargs)
    if env_id == SINGLE_ID:
        return gymnasium.make(SINGLE_ID, **kwargs)
    raise ConfigError(f"unknown env {env_id!r}; the envs are {PARALLEL_ID}, {SINGLE_ID}")


def parallel_env(**kwargs: Any) -> Any:
    """Return ``fourcnet/Explore-v0`` (PettingZoo's ``parallel_env`` convention)."""
    return make(PARALLEL_ID, **kwargs)
