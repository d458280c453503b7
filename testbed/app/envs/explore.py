"""``fourcnet/Explore-v0``: the trial as a PettingZoo parallel environment, one agent per robot.

One `step` is one planning cycle. Each agent's action picks the goal its robot drives to
until the next cycle: one of the K candidate goals its planner's frontier stage proposes
(`planner.decision.Proposal`, best first by the planner's utility) or, at index K, the goal
it holds. Between decisions the trial's own code runs unchanged (`testbed.app.trial.Trial`:
world, LiDAR mapping, comms, Eq. 1 energy, the predictor call, A* and the elastic band), so
committing the planner's own choice every step is ``fourcnet run`` on the same config.
docs/envs.md documents the spaces, the reward and the versions.
"""

from __future__ import annotations

import dataclasses
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from planner.decision import DecisionPolicy, Proposal, nearest_cell
from planner.goals import Candidate
from testbed.app.trial import Trial, TrialConfig, make_planner
from testbed.app.worlds import trial_config
from testbed.core.config import ConfigError, check_choice, check_range

MAP_CHANNELS = ("observed", "observed_mask", "predicted", "confidence", "trajectories", "self")
"""The channels of the ``map`` observation, in order."""
FEATURES = (
    "valid", "info", "t_norm", "d_norm", "utility", "distance", "energy", "dx", "dy",
    "frontier_size", "default",
)
"""The columns of the ``candidates`` observation, in order (docs/envs.md)."""
BOUND = 1e6
"""Bound of the candidate features' space (utilities and gains are unbounded in principle)."""
WALL_CLOCK = ("wall_time", "real_time_factor", "timers")
"""The summary entries that measure this machine; `ExploreEnv.summary` keeps them, the
episode's last infos leave them out."""
ACTIONS = ("discrete", "goal")
REWARDS = ("team", "own")
INVALID = ("raise", "planner")


@dataclass(frozen=True)
class EnvConfig:
    """The decision level on top of a trial config."""

    candidates: int = 8
    """K: candidate goals offered per decision; action K keeps the held goal."""
    map_size: int = 64
    """Side of the square grid (cells) the map observation is resampled to."""
    action: Literal["discrete", "goal"] = "discrete"
    """discrete: Discrete(K + 1) over the candidates and keep; goal: a point (-1..1)^2 of
    the map, driven to via the reachable cell nearest it."""
    reward: Literal["team", "own"] = "team"
    """team: new team coverage, shared; own: the new cells of the agent's own map."""
    reward_unit: Literal["m2", "percent"] = "m2"
    """Coverage reward in square metres or in percent of the world."""
    invalid_action: Literal["raise", "planner"] = "raise"
    """A discrete action the mask forbids: raise ValueError, or take the planner's choice."""
    teammates: str | None = None
    """Planner of the robots no agent controls (single-agent env); None: the trial's."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "candidates", self.candidates, 1, 64)
        check_range(n, "map_size", self.map_size, 8, 512)
        check_choice(n, "action", self.action, ACTIONS)
        check_choice(n, "reward", self.reward, REWARDS)
        check_choice(n, "reward_unit", self.reward_unit, ("m2", "percent"))
        check_choice(n, "invalid_action", self.invalid_action, INVALID)


def env_trial_config(config: TrialConfig | Mapping[str, Any] | None) -> TrialConfig:
    """Return the trial config of an env: `config` as is, or a mapping of `TrialConfig`
    fields merged over its world preset (`testbed.app.worlds.trial_config`, as ``fourcnet
    run`` does), with the ``paper`` planner unless it names one; never recorded."""
    if config is None:
        config = {}
    if isinstance(config, Mapping):
        config = trial_config({"planner": "paper", **config})
    if not isinstance(config, TrialConfig):
        raise ConfigError(
            f"env config: expected a TrialConfig or a mapping of its fields, got "
            f"{type(config).__name__}"
        )
    return dataclasses.replace(config, record=False)


def _env_config(env: EnvConfig | Mapping[str, Any] | None, **fields: Any) -> EnvConfig:
    if isinstance(env, EnvConfig):
        return dataclasses.replace(env, **fields) if fields else env
    from testbed.core.config import from_dict

    return from_dict(EnvConfig, {**dict(env or {}), **fields}, prefix="EnvConfig.")


class ExploreEnv(ParallelEnv):
    """``fourcnet/Explore-v0``: decentralized exploration, one agent per robot.

    ``config`` is a `TrialConfig` or a mapping of its fields (world preset, terrain size,
    robots, budget, predictor, planner, seed, ...); ``env`` an `EnvConfig` or mapping, or
    its fields as keywords. ``controlled`` lists the robots agents drive (default all); the
    others run the `EnvConfig.teammates` planner.
    """

    metadata = {"name": "fourcnet/Explore-v0", "render_modes": [], "is_parallelizable": True}

    def __init__(
        self,
        config: TrialConfig | Mapping[str, Any] | None = None,
        env: EnvConfig | Mapping[str, Any] | None = None,
        controlled: Sequence[int] | None = None,
        render_mode: str | None = None,
        **env_fields: Any,
    ) -> None:
        if render_mode is not None:
            raise ConfigError(f"render_mode = {render_mode!r}; this env renders nothing (None)")
        self.trial_config = env_trial_config(config)
        self.config = _env_config(env, **env_fields)
        cfg, n = self.trial_config, self.trial_config.robots
        self.controlled = tuple(range(n)) if controlled is None else tuple(controlled)
        if not self.controlled or any(not 0 <= i < n for i in self.controlled):
            raise ConfigError(f"controlled = {list(self.controlled)}; robots are 0..{n - 1}")
        cfg.terrain.check_resources(n)
        self._check_planner(cfg)
        self.possible_agents = [f"robot_{i}" for i in self.controlled]
        self._index = {a: i for a, i in zip(self.possible_agents, self.controlled, strict=True)}
        self.agents: list[str] = []
        self._obs_spaces: dict[str, spaces.Dict] = {}
        self._act_spaces: dict[str, spaces.Space] = {}
        self.trial: Trial | None = None
        self._seeds: np.random.Generator | None = None
        self._proposals: dict[int, Proposal | None] = {}
        self._masks: dict[int, np.ndarray] = {}
        self._tick = 0
        self._wall0 = 0.0
        self.summary: dict[str, Any] | None = None
        """The trial's summary.json content once the episode ended, else None."""
        size_x, size_y = cfg.terrain.size
        self._area = float(size_x * size_y)
        self._size = (float(size_x), float(size_y))

    def _check_planner(self, cfg: TrialConfig) -> None:
        """Refuse a planner the decision level cannot split (not an ExplorationPolicy), or a
        goal action on a utility that cannot score an arbitrary goal."""
        probe = make_planner(cfg, cfg.terrain.resolution)
        try:
            policy = DecisionPolicy.of(probe)
        except TypeError as e:
            raise ConfigError(f"TrialConfig.planner = {cfg.planner!r}: {e}") from None
        if self.config.action == "goal" and not hasattr(policy.utility.utility, "cycle"):
            raise ConfigError(f"EnvConfig.action = 'goal' needs a planner that scores goals; "
                              f"{cfg.planner!r} does not")

    # -- spaces ------------------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Dict:
        """Return the observation space of `agent` (the same object on every call)."""
        self._robot(agent)
        if agent not in self._obs_spaces:
            self._obs_spaces[agent] = self._observation_space()
        return self._obs_spaces[agent]

    def action_space(self, agent: str) -> spaces.Space:
        """Return the action space of `agent` (the same object on every call)."""
        self._robot(agent)
        if agent not in self._act_spaces:
            k = self.config.candidates
            goal = self.config.action == "goal"
            self._act_spaces[agent] = (
                spaces.Box(-1.0, 1.0, (2,), np.float32) if goal else spaces.Discrete(k + 1)
            )
        return self._act_spaces[agent]

    def _observation_space(self) -> spaces.Dict:
        k, s = self.config.candidates, self.config.map_size
        return spaces.Dict(
            {
                "map": spaces.Box(0.0, 1.0, (len(MAP_CHANNELS), s, s), np.float32),
                "candidates": spaces.Box(-BOUND, BOUND, (k + 1, len(FEATURES)), np.float64),
                "pose": spaces.Box(-2.0, 2.0, (4,), np.float32),
                "energy": spaces.Box(0.0, 1.0, (1,), np.float32),
                "action_mask": spaces.Box(0, 1, (k + 1,), np.int8),
            }
        )

    @property
    def state_space(self) -> spaces.Box:
        """Return the space of `state`: team observed mask, team observed map, then one
        channel per robot holding its energy left (0..1) on its cells."""
        s = self.config.map_size
        return spaces.Box(0.0, 1.0, (2 + self.trial_config.robots, s, s), np.float32)

    def _robot(self, agent: str) -> int:
        if agent not in self._index:
            raise KeyError(f"unknown agent {agent!r}; the agents are {self.possible_agents}")
        return self._index[agent]

    # -- episode -----------------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        """Start a trial: `seed` is its `TrialConfig.seed`; without one the first episode
        takes the config's seed and each later one a seed drawn from the last seeded one."""
        if seed is not None:
            check_range("reset", "seed", seed, 0, 2**32 - 1)
            self._seeds = np.random.default_rng(seed)
        elif self._seeds is None:
            seed = self.trial_config.seed
            self._seeds = np.random.default_rng(seed)
        else:
            seed = int(self._seeds.integers(0, 2**31 - 1))
        self.close()
        cfg = dataclasses.replace(self.trial_config, seed=int(seed))
        trial = Trial(cfg)
        res = trial.terrain.grid.resolution
        for i in range(cfg.robots):
            if i in self.controlled:
                trial.planners[i] = DecisionPolicy.of(trial.planners[i])
            elif self.config.teammates is not None:
                mates = dataclasses.replace(cfg, planner=self.config.teammates)
                trial.planners[i] = make_planner(mates, res, i)
        self.trial, self.summary = trial, None
        self._tick, self._wall0 = 0, time.perf_counter()
        self.agents = list(self.possible_agents)
        g = trial.terrain.grid
        s = self.config.map_size
        rows, cols = g.heights.shape
        self._rows = np.minimum(((np.arange(s) + 0.5) * rows / s).astype(int), rows - 1)
        self._cols = np.minimum(((np.arange(s) + 0.5) * cols / s).astype(int), cols - 1)
        self._propose()
        obs = {a: self._observe(self._index[a]) for a in self.agents}
        return obs, {a: self._info(self._index[a]) for a in self.agents}

    def _propose(self) -> None:
        """Run a planning cycle up to the goal choice: one batched prediction, then each
        controlled robot's proposal and each other robot's own plan."""
        trial = self.trial
        assert trial is not None
        self._proposals = {}
        beliefs = trial.beliefs()
        t0 = time.perf_counter()
        for i, belief in beliefs:
            pose, left = trial.pose_xy_yaw(i), trial.sim.energy[i].left
            planner = trial.planners[i]
            if i in self.controlled:
                self._proposals[i] = planner.propose(belief, pose, left)
            else:
                planner.plan(belief, pose, left)
        trial.sim.timers.add("planning", time.perf_counter() - t0)
        self._cycle = bool(beliefs)
        self._masks = {i: self._mask(self._proposals.get(i)) for i in self.controlled}

    def _mask(self, proposal: Proposal | None) -> np.ndarray:
        """Return the action mask: shown candidates, and keep when a goal is held or when
        there is nothing else (keep without a goal leaves the robot idle)."""
        k = self.config.candidates
        mask = np.zeros(k + 1, dtype=np.int8)
        shown = 0 if proposal is None else min(k, len(proposal.candidates))
        mask[:shown] = 1
        mask[k] = int(shown == 0 or proposal.held is not None)
        return mask

    def step(self, actions: Mapping[str, Any]) -> tuple[dict, dict, dict, dict, dict]:
        """Commit each agent's goal, simulate one planning period, and return ``(obs,
        rewards, terminations, truncations, infos)`` of the agents that acted."""
        trial = self.trial
        if trial is None or not self.agents:
            raise RuntimeError("step after every agent is done (or before reset); call reset()")
        for agent in actions:
            if agent not in self.agents:
                why = "is done" if agent in self._index else "is unknown"
                raise KeyError(f"action for agent {agent!r}, which {why}; the agents acting "
                               f"are {self.agents}")
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise KeyError(f"no action for {missing}; every agent in env.agents acts each step")
        choices = {self._index[a]: self._choice(a, actions[a]) for a in self.agents}
        acting = list(self.agents)
        sim = trial.sim
        team0 = sim.team_coverage()
        own0 = {i: sim.maps[i].coverage() for i in choices}
        t0 = time.perf_counter()
        for i, choice in choices.items():
            if self._proposals.get(i) is not None:
                trial.planners[i].commit(choice)
        sim.timers.add("planning", time.perf_counter() - t0)
        if self._cycle:
            trial.plan_calls += 1
        finished = trial.finished()
        if not finished:
            self._tick = trial.drive(self._tick)
        truncated = not finished and self._tick >= trial.max_ticks
        ends = finished or truncated
        if not ends:
            self._propose()
        unit = self._area if self.config.reward_unit == "m2" else 100.0
        rewards, terms, truncs = {}, {}, {}
        for a in acting:
            i = self._index[a]
            if self.config.reward == "team":
                gain = sim.team_coverage() - team0
            else:
                gain = sim.maps[i].coverage() - own0[i]
            rewards[a] = float(unit * gain)
            terms[a] = bool(finished or sim.energy[i].exhausted)
            truncs[a] = bool(truncated and not terms[a])
        self.agents = [a for a in acting if not (terms[a] or truncs[a])]
        obs = {a: self._observe(self._index[a]) for a in acting}
        infos = {a: self._info(self._index[a]) for a in acting}
        if not self.agents:
            self.summary = trial.summary(time.perf_counter() - self._wall0)
            # Wall-clock entries would make two equal episodes' infos differ.
            same = {k: v for k, v in self.summary.items() if k not in WALL_CLOCK}
            for a in acting:
                infos[a]["summary"] = same
        return obs, rewards, terms, truncs, infos

    def _choice(self, agent: str, action: Any) -> Candidate | None:
        """Return the candidate `action` picks for `agent`; ValueError when it is outside the
        action space, or (`invalid_action` raise) outside the mask."""
        i = self._index[agent]
        proposal = self._proposals.get(i)
        k = self.config.candidates
        if self.config.action == "goal":
            point = np.asarray(action, dtype=np.float64)
            if point.shape != (2,) or not np.all(np.isfinite(point)) or np.abs(point).max() > 1:
                raise ValueError(f"action for {agent}: {action!r} is not a point in [-1, 1]^2")
            return None if proposal is None else self._goal_at(proposal, point)
        try:
            a = int(action)
        except (TypeError, ValueError):
            a = -1
        if a != action or not 0 <= a <= k:
            raise ValueError(f"action for {agent}: {action!r} is outside Discrete({k + 1}) "
                             f"(0..{k - 1} a candidate, {k} keep)")
        if not self._masks[i][a]:
            if self.config.invalid_action == "raise":
                allowed = np.flatnonzero(self._masks[i]).tolist()
                raise ValueError(f"action for {agent}: {a} is masked; allowed now {allowed} "
                                 f"(observation['action_mask'])")
            return None if proposal is None else proposal.default
        if proposal is None:
            return None
        return proposal.held if a == k else proposal.candidates[a]

    def _goal_at(self, proposal: Proposal, point: np.ndarray) -> Candidate | None:
        """Return the cycle's candidate at the reachable cell nearest `point` (map
        coordinates in [-1, 1]), or the held goal when none is reachable."""
        grid = proposal.belief.grid
        xy = np.asarray(grid.origin) + (point + 1.0) / 2.0 * np.asarray(self._size)
        rows, cols = proposal.belief.shape
        rc = grid.world_to_cell(xy)
        cell = nearest_cell(proposal.field, (int(np.clip(rc[0], 0, rows - 1)),
                                             int(np.clip(rc[1], 0, cols - 1))))
        scored = None if cell is None else proposal.cycle.score(cell)
        return proposal.held if scored is None else scored

    # -- observations --------------------------------------------------------------------
    def _resample(self, image: np.ndarray) -> np.ndarray:
        return np.asarray(image, dtype=np.float32)[np.ix_(self._rows, self._cols)]

    def _blob(self, robot: int, value: float = 1.0) -> np.ndarray:
        """Return the [S, S] channel with `value` on the 3 x 3 cells around `robot`."""
        trial = self.trial
        s = self.config.map_size
        out = np.zeros((s, s), dtype=np.float32)
        x, y = trial.pose_xy_yaw(robot)[:2]
        ox, oy = trial.terrain.grid.origin
        r = int(np.clip((y - oy) / self._size[1] * s, 0, s - 1))
        c = int(np.clip((x - ox) / self._size[0] * s, 0, s - 1))
        out[max(0, r - 1) : r + 2, max(0, c - 1) : c + 2] = value
        return out

    def _observe(self, robot: int) -> dict[str, np.ndarray]:
        trial = self.trial
        sim = trial.sim
        m = sim.maps[robot]
        pred = trial.last_prediction[robot]
        observed = m.image()
        predicted, confidence = (observed, m.observed) if pred is None else pred
        channels = [observed, m.observed, predicted, confidence, sim.comms.images[robot]]
        grid = np.stack([np.clip(self._resample(c), 0.0, 1.0) for c in channels]
                        + [self._blob(robot)])
        x, y, yaw = trial.pose_xy_yaw(robot)
        ox, oy = trial.terrain.grid.origin
        pose = np.array([(x - ox) / self._size[0], (y - oy) / self._size[1],
                         np.cos(yaw), np.sin(yaw)], dtype=np.float32)
        e = sim.energy[robot]
        energy = np.array([e.left / e.budget if e.budget > 0 else 0.0], dtype=np.float32)
        return {
            "map": grid,
            "candidates": self._features(robot, (x, y)),
            "pose": np.clip(pose, -2.0, 2.0),
            "energy": np.clip(energy, 0.0, 1.0),
            "action_mask": self._masks.get(robot, self._mask(None)).copy(),
        }

    def _features(self, robot: int, xy: tuple[float, float]) -> np.ndarray:
        """Return float64 [K + 1, F] of `FEATURES`: row k the k-th candidate, row K the held
        goal; zeros where none."""
        k = self.config.candidates
        out = np.zeros((k + 1, len(FEATURES)), dtype=np.float64)
        proposal = self._proposals.get(robot)
        if proposal is None:
            return out
        rows = list(enumerate(proposal.candidates[:k]))
        if proposal.held is not None:
            rows.append((k, proposal.held))
        grid = proposal.belief.grid
        diagonal = float(np.hypot(*self._size))
        budget = max(self.trial.sim.energy[robot].budget, 1e-9)
        scale = float(max(proposal.belief.shape))
        for j, c in rows:
            gx, gy = grid.cell_to_world(np.asarray(c.goal, dtype=np.float64))
            out[j] = np.clip((1.0, c.info, c.t_norm, c.d_norm, c.utility, c.distance / diagonal,
                      c.cost / budget, (gx - xy[0]) / self._size[0], (gy - xy[1]) / self._size[1],
                      c.frontier_size / scale, float(c is proposal.default)), -BOUND, BOUND)
        return out

    def _info(self, robot: int) -> dict[str, Any]:
        sim = self.trial.sim
        e = sim.energy[robot]
        goal = self.trial.planners[robot].goal_xy
        return {
            "team_coverage": 100.0 * sim.team_coverage(),
            "coverage": 100.0 * sim.maps[robot].coverage(),
            "energy_used": e.used,
            "energy_left": e.left,
            "sim_time": sim.time,
            "goal_xy": None if goal is None else tuple(float(v) for v in goal),
        }

    def state(self) -> np.ndarray:
        """Return the global state for centralised critics (`state_space`)."""
        trial = self.trial
        if trial is None:
            raise RuntimeError("state() before reset()")
        sim = trial.sim
        seen = np.any(np.stack([m.observed for m in sim.maps]), axis=0)
        image = np.max(np.stack([np.where(m.observed, m.image(), 0.0) for m in sim.maps]), axis=0)
        chans = [self._resample(seen), np.clip(self._resample(image), 0.0, 1.0)]
        for i in range(sim.n):
            e = sim.energy[i]
            chans.append(self._blob(i, e.left / e.budget if e.budget > 0 else 0.0))
        return np.stack(chans).astype(np.float32)

    def close(self) -> None:
        """Release the running trial's simulator."""
        if self.trial is not None:
            self.trial.sim.close()
            self.trial = None
