"""RL environment speed: agent-decisions per second, and the env's overhead over a trial.

    python -m benchmarks.env_speed [--reps 3] [--out benchmarks/out/env_speed.json]

On the 15 x 15 m ``sparse`` world with 3 robots, medium budget, the ``paper`` planner and
each of ``npe`` and ``4cnet``:

- agent-decisions per CPU second of ``fourcnet/Explore-v0`` (3 agents, in-process), and per
  wall second of ``fourcnet/ExploreSingle-v0`` as 1 env and as 2 async envs
  (``gymnasium.make_vec``, 1 agent each, teammates on the planner), every agent taking the
  utility baseline's action;
- the overhead of the env driven by the utility policy (same seed, hence the same trial)
  over ``Trial.run`` of the same config without a recording, as ``fourcnet run --no-record``
  runs it, and over the trial's own steps without the metrics log that writes (``bare``):
  this process's CPU time (all its threads; other load on the shared machine barely moves
  it, unlike wall time), the least of `--reps` interleaved runs of each, world building
  included; and ``steps``, the env's steps over ``Trial.run`` once the world is built
  (world building varies by tenths of a second between builds of the same world).
"""

from __future__ import annotations

import argparse
import dataclasses
import gc
import tempfile
import time
from pathlib import Path

import gymnasium
import numpy as np

from testbed.app.envs import SINGLE_ID
from testbed.app.envs.explore import ExploreEnv
from testbed.app.envs.policies import UtilityPolicy
from testbed.app.trial import Trial
from testbed.core.runio import write_json_atomic

SEED = 0


def config(predictor: str) -> dict:
    """Return the benchmark's trial fields."""
    return {"world": "sparse", "terrain": {"size": [15, 15]}, "robots": 3,
            "predictor": predictor, "planner": "paper", "seed": SEED}


def env_episode(
    env: ExploreEnv, policy: UtilityPolicy, seed: int
) -> tuple[float, float, int, float]:
    """Return (CPU s including reset, CPU s of the steps, agent-decisions, team coverage) of
    one episode."""
    env.close()  # the last episode's world goes outside the timing, as a trial's does
    gc.collect()
    t0 = time.process_time()
    obs, _ = env.reset(seed=seed)
    t1 = time.process_time()
    decisions = 0
    while env.agents:
        decisions += len(env.agents)
        obs, *_ = env.step({a: policy(obs[a]) for a in env.agents})
    t2 = time.process_time()
    return t2 - t0, t2 - t1, decisions, env.summary["team_coverage"]


def trial_run(env: ExploreEnv, seed: int, folder: Path) -> tuple[float, float, float]:
    """Return (CPU s including construction, CPU s of `Trial.run`, team coverage) of the same
    trial."""
    cfg = dataclasses.replace(env.trial_config, seed=seed)
    gc.collect()
    t0 = time.process_time()
    trial = Trial(cfg, folder)
    t1 = time.process_time()
    summary = trial.run(overwrite=True)
    t2 = time.process_time()
    return t2 - t0, t2 - t1, summary["team_coverage"]


def bare_loop(env: ExploreEnv, seed: int) -> float:
    """Return the CPU s of the trial's own steps (construction, plan, drive) without the
    metrics log and run folder that `Trial.run` writes: the env's work minus its own."""
    cfg = dataclasses.replace(env.trial_config, seed=seed)
    gc.collect()
    t0 = time.process_time()
    trial = Trial(cfg)
    tick = 0
    while tick < trial.max_ticks:
        trial._plan()
        if trial.finished():
            break
        tick = trial.drive(tick)
    trial.sim.close()
    return time.process_time() - t0


def vector_rate(predictor: str, num_envs: int, steps: int) -> float:
    """Return decisions/s of `num_envs` ExploreSingle-v0 envs (async when more than one)."""
    mode = "async" if num_envs > 1 else "sync"
    # spawn: a forked worker of a process whose torch threads already ran can deadlock.
    kwargs = {"vector_kwargs": {"context": "spawn"}} if num_envs > 1 else {}
    vec = gymnasium.make_vec(SINGLE_ID, num_envs=num_envs, vectorization_mode=mode,
                             config=config(predictor), **kwargs)
    policy = UtilityPolicy()
    obs, _ = vec.reset(seed=list(range(num_envs)))
    t0 = time.perf_counter()
    for _ in range(steps):
        acts = [policy({k: v[j] for k, v in obs.items()}) for j in range(num_envs)]
        obs, *_ = vec.step(np.asarray(acts))
    rate = num_envs * steps / (time.perf_counter() - t0)
    vec.close()
    return rate


def measure(predictor: str, reps: int, steps: int) -> dict[str, float]:
    """Return the figures of one predictor."""
    env = ExploreEnv(config(predictor))
    policy = UtilityPolicy(env.trial_config.planning)
    env_episode(env, policy, SEED)  # warm caches (terrain, weights) for both sides
    env_cpus, trial_cpus, bare_cpus, env_steps, trial_steps, decisions = [], [], [], [], [], 0
    with tempfile.TemporaryDirectory() as tmp:
        for _ in range(reps):
            w, stepping, decisions, cov_env = env_episode(env, policy, SEED)
            env_cpus.append(w)
            env_steps.append(stepping)
            w, stepping, cov_trial = trial_run(env, SEED, Path(tmp))
            trial_cpus.append(w)
            trial_steps.append(stepping)
            bare_cpus.append(bare_loop(env, SEED))
            if cov_env != cov_trial:
                raise SystemExit(f"{predictor}: env coverage {cov_env} != trial {cov_trial}")
    env.close()
    # The least of the reps: other load on the machine only ever adds time.
    env_cpu, trial_cpu, bare_cpu = (float(np.min(w)) for w in (env_cpus, trial_cpus,
                                                                   bare_cpus))
    return {
        "parallel_decisions_per_cpu_s": decisions / env_cpu,
        "single_1env_decisions_per_s": vector_rate(predictor, 1, steps),
        "single_2async_decisions_per_s": vector_rate(predictor, 2, steps),
        "env_cpu_s": env_cpu,
        "trial_cpu_s": trial_cpu,
        "bare_cpu_s": bare_cpu,
        "overhead_pct": 100.0 * (env_cpu / trial_cpu - 1.0),
        "overhead_vs_bare_pct": 100.0 * (env_cpu / bare_cpu - 1.0),
        "env_steps_cpu_s": min(env_steps),
        "trial_steps_cpu_s": min(trial_steps),
        "overhead_steps_pct": 100.0 * (min(env_steps) / min(trial_steps) - 1.0),
        "team_coverage": cov_env,
        "agent_decisions_per_episode": decisions,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--reps", type=int, default=3)
    ap.add_argument("--steps", type=int, default=8, help="vector steps per rate")
    ap.add_argument("--predictors", nargs="+", default=["npe", "4cnet"])
    ap.add_argument("--threads", type=int, default=1, help="torch threads of this process")
    ap.add_argument("--out", default="benchmarks/out/env_speed.json")
    args = ap.parse_args()
    import torch

    torch.set_num_threads(args.threads)
    results = {"reps": args.reps, "threads": args.threads, "world": config("npe"), "methods": {}}
    print(f"{'method':>8} {'par dec/s':>10} {'1 env':>7} {'2 async':>8} {'env cpu':>7} "
          f"{'trial':>8} {'overhead':>9} {'bare':>7} {'vs bare':>8} {'steps':>7} {'coverage':>9}")
    for pred in args.predictors:
        r = measure(pred, args.reps, args.steps)
        results["methods"][pred] = r
        print(f"{pred:>8} {r['parallel_decisions_per_cpu_s']:>10.2f} "
              f"{r['single_1env_decisions_per_s']:>7.2f} "
              f"{r['single_2async_decisions_per_s']:>8.2f} {r['env_cpu_s']:>7.2f} "
              f"{r['trial_cpu_s']:>8.2f} {r['overhead_pct']:>8.1f}% {r['bare_cpu_s']:>7.2f} "
              f"{r['overhead_vs_bare_pct']:>7.1f}% {r['overhead_steps_pct']:>6.1f}% "
              f"{r['team_coverage']:>8.2f}%",
              flush=True)
    out = Path(args.out)
    write_json_atomic(out, results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
