"""The RL environments: PettingZoo and Gymnasium API checks, determinism, the utility baseline
reproducing `fourcnet run --planner paper`, and the errors bad input gets. Small worlds."""

from __future__ import annotations

import dataclasses

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env
from pettingzoo.test import parallel_api_test, parallel_seed_test

from testbed.app.envs import PARALLEL_ID, SINGLE_ID, make
from testbed.app.envs.explore import FEATURES, MAP_CHANNELS, ExploreEnv
from testbed.app.envs.policies import NearestPolicy, RandomPolicy, UtilityPolicy, baseline
from testbed.app.trial import Trial
from testbed.core.config import ConfigError

SMALL = {"world": "sparse", "terrain": {"size": [6, 6]}, "robots": 2, "max_time": 10.0,
         "predictor": "npe", "seed": 1}


def _play(env: ExploreEnv, policy, seed: int):
    """Run one episode; return the observations and rewards of every step."""
    obs, _ = env.reset(seed=seed)
    trace = [obs]
    rewards = []
    while env.agents:
        obs, rew, *_ = env.step({a: policy(obs[a]) for a in env.agents})
        trace.append(obs)
        rewards.append(rew)
    return trace, rewards


def test_parallel_env_passes_the_pettingzoo_api_test() -> None:
    env = make(PARALLEL_ID, config=SMALL)
    parallel_api_test(env, num_cycles=20)
    obs, _ = env.reset(seed=2)
    space = env.observation_space("robot_0")
    assert space.contains(obs["robot_0"])
    assert obs["robot_0"]["map"].shape == (len(MAP_CHANNELS), 64, 64)
    assert obs["robot_0"]["candidates"].shape == (9, len(FEATURES))
    assert env.state_space.contains(env.state())


def test_parallel_env_passes_the_pettingzoo_seed_test() -> None:
    # The seed test samples actions without the mask: masked ones take the planner's choice.
    parallel_seed_test(lambda: ExploreEnv(SMALL, invalid_action="planner"), num_cycles=5)


def test_single_env_passes_the_gymnasium_checker() -> None:
    env = gymnasium.make(SINGLE_ID, config=SMALL, invalid_action="planner")
    check_env(env.unwrapped, skip_render_check=True)
    env.close()


def test_make_vec_runs_two_async_envs_through_an_autoreset() -> None:
    vec = gymnasium.make_vec(SINGLE_ID, num_envs=2, vectorization_mode="async",
                             vector_kwargs={"context": "spawn"},
                             config=dict(SMALL, max_time=4.0))
    assert vec.metadata["autoreset_mode"] == gymnasium.vector.AutoresetMode.NEXT_STEP
    obs, _ = vec.reset(seed=[3, 4])
    ended = np.zeros(2, dtype=bool)
    for _ in range(4):
        acts = [UtilityPolicy()({k: v[j] for k, v in obs.items()}) for j in range(2)]
        obs, rew, term, trunc, _ = vec.step(np.asarray(acts))
        if ended.any():  # the step after an episode's end resets that env (reward 0)
            assert np.all(rew[ended] == 0.0) and not np.any((term | trunc)[ended])
            break
        ended = term | trunc
    else:
        pytest.fail("no episode ended within 4 steps of a 4 s trial")
    assert vec.single_observation_space.contains({k: v[0] for k, v in obs.items()})
    vec.close()


def test_same_seed_and_actions_give_the_same_observations_and_rewards() -> None:
    a, b = ExploreEnv(SMALL), ExploreEnv(SMALL)
    trace_a, rew_a = _play(a, RandomPolicy(7), seed=5)
    trace_b, rew_b = _play(b, RandomPolicy(7), seed=5)
    assert rew_a == rew_b and len(trace_a) == len(trace_b) > 1
    for oa, ob in zip(trace_a, trace_b, strict=True):
        for agent in oa:
            for key in oa[agent]:
                np.testing.assert_array_equal(oa[agent][key], ob[agent][key])
    assert a.summary["team_coverage"] == b.summary["team_coverage"]


def test_utility_policy_reproduces_the_paper_planners_trial(tmp_path) -> None:
    env = ExploreEnv(dict(SMALL, max_time=600.0))
    _, rewards = _play(env, UtilityPolicy(env.trial_config.planning), seed=3)
    summary = Trial(dataclasses.replace(env.trial_config, seed=3), tmp_path).run()
    assert env.summary["team_coverage"] == summary["team_coverage"]
    assert env.summary["robots"] == summary["robots"]
    # The shared reward is the team's new coverage in m^2, summing to the trial's gain.
    gained = sum(r["robot_0"] for r in rewards)
    area = 36.0
    assert gained == pytest.approx(
        area * (summary["team_coverage"] - summary["initial_coverage"]) / 100.0)


def test_own_reward_counts_each_robots_new_cells_and_baselines_act_in_the_mask() -> None:
    env = ExploreEnv(SMALL, reward="own", reward_unit="percent")
    obs, _ = env.reset(seed=1)
    start = {a: env._info(env._index[a])["coverage"] for a in env.agents}
    total = dict.fromkeys(env.agents, 0.0)
    policy = NearestPolicy()
    while env.agents:
        acts = {a: policy(obs[a]) for a in env.agents}
        for a, act in acts.items():
            assert obs[a]["action_mask"][act] == 1
        obs, rew, _, _, infos = env.step(acts)
        for a in rew:
            total[a] += rew[a]
            last = infos[a]["coverage"]
            assert total[a] == pytest.approx(last - start[a])
    assert "summary" in infos["robot_0"] and infos["robot_0"]["summary"]["planner"] == "paper"


def test_goal_action_space_drives_to_a_point() -> None:
    env = ExploreEnv(SMALL, action="goal")
    assert env.action_space("robot_0").shape == (2,)
    env.reset(seed=1)
    obs, _, _, _, infos = env.step({a: np.array([0.5, 0.5], np.float32) for a in env.agents})
    assert any(info["goal_xy"] is not None for info in infos.values()) or not env.agents
    with pytest.raises(ValueError, match=r"not a point in \[-1, 1\]\^2"):
        env.reset(seed=1)
        env.step({a: np.array([2.0, 0.0]) for a in env.agents})


def test_bad_actions_agents_and_steps_get_clear_errors() -> None:
    env = ExploreEnv(SMALL)
    obs, _ = env.reset(seed=1)
    mask = obs["robot_0"]["action_mask"]
    masked = int(np.flatnonzero(mask == 0)[0])
    ok = {a: UtilityPolicy()(obs[a]) for a in env.agents}
    with pytest.raises(ValueError, match=rf"robot_0: {masked} is masked; allowed now"):
        env.step({**ok, "robot_0": masked})
    with pytest.raises(ValueError, match=r"outside Discrete\(9\)"):
        env.step({**ok, "robot_0": 9})
    with pytest.raises(ValueError, match="outside Discrete"):
        env.step({**ok, "robot_0": "first"})
    with pytest.raises(KeyError, match="'robot_7', which is unknown"):
        env.step({**ok, "robot_7": 0})
    with pytest.raises(KeyError, match=r"no action for \['robot_1'\]"):
        env.step({"robot_0": ok["robot_0"]})
    with pytest.raises(KeyError, match="unknown agent"):
        env.observation_space("robot_9")
    _play(env, baseline("utility"), seed=1)
    with pytest.raises(RuntimeError, match="step after every agent is done"):
        env.step({"robot_0": 0})


@pytest.mark.parametrize("kwargs,match", [
    ({"config": dict(SMALL, world="nowhere")}, "TrialConfig.world"),
    ({"config": dict(SMALL, robots=0)}, "TrialConfig.robots"),
    ({"config": dict(SMALL, speed=2)}, "speed"),
    ({"config": SMALL, "candidates": 0}, "EnvConfig.candidates"),
    ({"config": SMALL, "action": "joystick"}, "EnvConfig.action"),
    ({"config": SMALL, "controlled": [5]}, r"controlled = \[5\]"),
    ({"config": SMALL, "render_mode": "human"}, "render_mode"),
])
def test_a_config_the_env_cannot_build_is_a_config_error(kwargs, match) -> None:
    with pytest.raises(ConfigError, match=match):
        ExploreEnv(**kwargs)
    with pytest.raises(ConfigError, match="unknown env"):
        make("fourcnet/Explore-v9")


def test_single_env_teammates_run_the_named_planner() -> None:
    from planner.nearest import NearestFrontier
    from planner.paper import PaperUtility
    from testbed.app.envs.single import ExploreSingleEnv

    env = ExploreSingleEnv(SMALL, teammates="nearest-frontier")
    assert env.multi.possible_agents == ["robot_0"]
    obs, _ = env.reset(seed=2)
    planners = env.multi.trial.planners
    assert isinstance(planners[0].utility.utility, PaperUtility)
    assert isinstance(planners[1].utility, NearestFrontier)
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(UtilityPolicy()(obs))
        done = term or trunc
    assert info["summary"]["team_coverage"] == env.summary["team_coverage"] > 0
