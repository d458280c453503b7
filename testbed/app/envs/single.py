"""``fourcnet/ExploreSingle-v0``: one controlled robot as a Gymnasium env.

Robot 0 is the agent; its teammates, if any, run a registered planner
(`EnvConfig.teammates`, default the trial's). Spaces, reward and decisions are those of
`testbed.app.envs.explore.ExploreEnv` for robot 0; the episode ends when robot 0 is out of
energy or the team has nothing left to explore (terminated) or at ``max_time`` (truncated).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import gymnasium as gym
from gymnasium.vector import AutoresetMode

from testbed.app.envs.explore import EnvConfig, ExploreEnv
from testbed.app.trial import TrialConfig

AGENT = "robot_0"


class ExploreSingleEnv(gym.Env):
    """One robot's decisions over a trial; see `ExploreEnv` for the arguments."""

    metadata = {
        "render_modes": [],
        "autoreset_mode": AutoresetMode.NEXT_STEP,
        "name": "fourcnet/ExploreSingle-v0",
    }

    def __init__(
        self,
        config: TrialConfig | Mapping[str, Any] | None = None,
        env: EnvConfig | Mapping[str, Any] | None = None,
        render_mode: str | None = None,
        **env_fields: Any,
    ) -> None:
        self.multi = ExploreEnv(config, env, controlled=(0,), render_mode=render_mode,
                                **env_fields)
        self.observation_space = self.multi.observation_space(AGENT)
        self.action_space = self.multi.action_space(AGENT)
        self.render_mode = None

    @property
    def summary(self) -> dict[str, Any] | None:
        """The trial's summary.json content once the episode ended, else None."""
        return self.multi.summary

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        """Start a trial (`ExploreEnv.reset`); return ``(observation, info)``."""
        super().reset(seed=seed)
        obs, infos = self.multi.reset(seed=seed, options=options)
        return obs[AGENT], infos[AGENT]

    def step(self, action: Any):
        """Take robot 0's decision for one planning period (`ExploreEnv.step`)."""
        obs, rew, term, trunc, infos = self.multi.step({AGENT: action})
        return obs[AGENT], rew[AGENT], term[AGENT], trunc[AGENT], infos[AGENT]

    def close(self) -> None:
        """Release the simulator."""
        self.multi.close()
