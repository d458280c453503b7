"""PPO on ``fourcnet/ExploreSingle-v0`` (CleanRL style, one file): train, then evaluate.

    python examples/rl/ppo_explore.py train --total-decisions 4000
    python examples/rl/ppo_explore.py eval --seeds 20

The agent is robot 0 of a 2-robot team on a 10 x 10 m ``sparse`` world with the ``npe``
predictor; its teammate runs the ``paper`` planner. Each decision picks one of K candidate
goals (or keeps the held one). The policy scores each candidate row of the observation
(`testbed.app.envs.explore.FEATURES`) with one shared MLP, plus the robot's energy and pose,
and masks what ``action_mask`` forbids; the critic reads the mean of the row embeddings.
Training episodes draw seeds from 1000 on; evaluation runs the first N held-out seeds from 0
(seeds whose world cannot be built are skipped, in both) and
compares the learned policy with the random, nearest-frontier and utility baselines
(team coverage, mean +- std, Wilcoxon signed-rank test paired by seed). Training writes
``train_log.csv``, ``train_curve.png`` and the checkpoint ``ppo_explore.pt`` beside this file.
"""

from __future__ import annotations

import csv
import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import gymnasium
import numpy as np
import torch
import torch.nn as nn
import tyro
from torch.distributions import Categorical

import testbed.app.envs  # noqa: F401  (registers fourcnet/ExploreSingle-v0)
from testbed.app.envs.policies import baseline

HERE = Path(__file__).resolve().parent


@dataclass
class Args:
    mode: tyro.conf.Positional[Literal["train", "eval"]] = "train"
    """train: PPO from the checkpoint if one exists; eval: the held-out comparison."""
    size: float = 10.0
    """World side (m)."""
    robots: int = 2
    """Team size (robot 0 is the agent)."""
    predictor: str = "npe"
    """Map predictor."""
    seed: int = 1
    """Torch and sampling seed."""
    total_decisions: int = 4000
    """Decisions to train on (environment steps)."""
    num_steps: int = 64
    """Decisions per rollout."""
    learning_rate: float = 3e-4
    gamma: float = 0.99
    gae_lambda: float = 0.95
    update_epochs: int = 4
    minibatch_size: int = 16
    clip_coef: float = 0.2
    ent_coef: float = 0.01
    vf_coef: float = 0.5
    max_grad_norm: float = 0.5
    reward_scale: float = 0.1
    """Rewards (m^2 of new team coverage) are multiplied by this for training."""
    time_limit_min: float = 19.0
    """Stop training after this many wall-clock minutes (a checkpoint is kept)."""
    seeds: int = 20
    """eval: held-out seeds 0..seeds-1."""
    out: Path = HERE
    """Folder of the checkpoint, log, curve and evaluation JSON."""


def env_config(args: Args) -> dict:
    """Return the trial fields of the example's env."""
    return {"world": "sparse", "terrain": {"size": [args.size, args.size]},
            "robots": args.robots, "predictor": args.predictor, "planner": "paper"}


class Agent(nn.Module):
    """Scores each candidate row; the critic reads the rows' mean embedding."""

    def __init__(self, features: int, hidden: int = 64) -> None:
        super().__init__()
        extra = 5  # energy left and pose (x, y, cos, sin), appended to every row
        self.embed = nn.Sequential(nn.Linear(features + extra, hidden), nn.Tanh(),
                                   nn.Linear(hidden, hidden), nn.Tanh())
        self.score = nn.Linear(hidden, 1)
        self.value = nn.Sequential(nn.Linear(hidden + extra, hidden), nn.Tanh(),
                                   nn.Linear(hidden, 1))

    def _rows(self, obs: dict[str, torch.Tensor]) -> tuple[torch.Tensor, torch.Tensor]:
        rows = obs["candidates"].float()
        glob = torch.cat([obs["energy"], obs["pose"]], dim=-1).float()
        expanded = glob[:, None, :].expand(-1, rows.shape[1], -1)
        return self.embed(torch.cat([rows, expanded], dim=-1)), glob

    def get_value(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        h, glob = self._rows(obs)
        return self.value(torch.cat([h.mean(dim=1), glob], dim=-1)).squeeze(-1)

    def get_action_and_value(self, obs: dict[str, torch.Tensor], action=None):
        h, glob = self._rows(obs)
        logits = self.score(h).squeeze(-1)
        logits = logits.masked_fill(obs["action_mask"] == 0, -1e9)
        dist = Categorical(logits=logits)
        if action is None:
            action = dist.sample()
        value = self.value(torch.cat([h.mean(dim=1), glob], dim=-1)).squeeze(-1)
        return action, dist.log_prob(action), dist.entropy(), value


def reset(env, seed: int) -> tuple[dict, int]:
    """Reset `env` on the first seed from `seed` whose world can be built; return the
    observation and the seed after it."""
    from testbed.core.config import ConfigError

    while True:
        try:
            obs, _ = env.reset(seed=seed)
            return obs, seed + 1
        except ConfigError as e:  # e.g. obstacles that do not fit this seed's world
            print(f"seed {seed} skipped: {e}", flush=True)
            seed += 1


def to_torch(obs: dict[str, np.ndarray]) -> dict[str, torch.Tensor]:
    keys = ("candidates", "energy", "pose", "action_mask")
    return {k: torch.as_tensor(np.asarray(obs[k]))[None] for k in keys}


def stack(batch: list[dict[str, torch.Tensor]]) -> dict[str, torch.Tensor]:
    return {k: torch.cat([b[k] for b in batch]) for k in batch[0]}


def train(args: Args) -> None:
    torch.set_num_threads(1)
    torch.manual_seed(args.seed)
    env = gymnasium.make("fourcnet/ExploreSingle-v0", config=env_config(args))
    features = env.observation_space["candidates"].shape[1]
    agent = Agent(features)
    optimizer = torch.optim.Adam(agent.parameters(), lr=args.learning_rate, eps=1e-5)
    ckpt = args.out / "ppo_explore.pt"
    done_decisions, episodes, elapsed, next_seed = 0, 0, 0.0, 1000
    if ckpt.exists():
        state = torch.load(ckpt)
        agent.load_state_dict(state["agent"])
        optimizer.load_state_dict(state["optimizer"])
        done_decisions, episodes, elapsed = state["decisions"], state["episodes"], state["wall"]
        next_seed = state.get("next_seed", 1000 + episodes)
    log_path = args.out / "train_log.csv"
    new_log = not log_path.exists() or done_decisions == 0
    log = open(log_path, "w" if new_log else "a", newline="")
    writer = csv.writer(log)
    if new_log:
        writer.writerow(["decisions", "episodes", "wall_s", "episode_coverage", "mean_return",
                         "policy_loss", "value_loss", "entropy"])
    obs, next_seed = reset(env, next_seed)
    t0 = time.perf_counter() - elapsed
    ep_return, returns, coverages = 0.0, [], []
    while done_decisions < args.total_decisions:
        batch, acts, logps, rews, dones, vals = [], [], [], [], [], []
        for _ in range(args.num_steps):
            o = to_torch(obs)
            with torch.no_grad():
                a, logp, _, v = agent.get_action_and_value(o)
            obs, r, term, trunc, info = env.step(int(a))
            batch.append(o), acts.append(a), logps.append(logp), vals.append(v)
            rews.append(r * args.reward_scale), dones.append(float(term or trunc))
            ep_return += r
            done_decisions += 1
            if term or trunc:
                episodes += 1
                returns.append(ep_return)
                coverages.append(info["team_coverage"])
                ep_return = 0.0
                obs, next_seed = reset(env, next_seed)
        with torch.no_grad():
            next_value = agent.get_value(to_torch(obs))
        values = torch.cat(vals)
        rewards = torch.tensor(rews)
        done_t = torch.tensor(dones)
        adv = torch.zeros_like(rewards)
        last = 0.0
        for t in reversed(range(args.num_steps)):
            nv = next_value[0] if t == args.num_steps - 1 else values[t + 1]
            nonterminal = 1.0 - done_t[t]
            delta = rewards[t] + args.gamma * nv * nonterminal - values[t]
            last = delta + args.gamma * args.gae_lambda * nonterminal * last
            adv[t] = last
        ret = adv + values
        b_obs, b_act, b_logp = stack(batch), torch.cat(acts), torch.cat(logps)
        idx = np.arange(args.num_steps)
        for _ in range(args.update_epochs):
            np.random.default_rng(done_decisions).shuffle(idx)
            for s in range(0, args.num_steps, args.minibatch_size):
                mb = torch.as_tensor(idx[s : s + args.minibatch_size])
                _, newlogp, ent, newv = agent.get_action_and_value(
                    {k: v[mb] for k, v in b_obs.items()}, b_act[mb])
                ratio = (newlogp - b_logp[mb]).exp()
                mb_adv = adv[mb]
                mb_adv = (mb_adv - mb_adv.mean()) / (mb_adv.std() + 1e-8)
                pg = torch.max(-mb_adv * ratio,
                               -mb_adv * ratio.clamp(1 - args.clip_coef, 1 + args.clip_coef)).mean()
                vloss = 0.5 * ((newv - ret[mb]) ** 2).mean()
                loss = pg - args.ent_coef * ent.mean() + args.vf_coef * vloss
                optimizer.zero_grad()
                loss.backward()
                nn.utils.clip_grad_norm_(agent.parameters(), args.max_grad_norm)
                optimizer.step()
        wall = time.perf_counter() - t0
        writer.writerow([done_decisions, episodes, round(wall, 1),
                         round(float(np.mean(coverages[-10:])), 3) if coverages else "",
                         round(float(np.mean(returns[-10:])), 3) if returns else "",
                         round(pg.item(), 4), round(vloss.item(), 4), round(ent.mean().item(), 4)])
        log.flush()
        torch.save({"agent": agent.state_dict(), "optimizer": optimizer.state_dict(),
                    "decisions": done_decisions, "episodes": episodes, "wall": wall,
                    "next_seed": next_seed,
                    "args": {k: str(v) for k, v in vars(args).items()}}, ckpt)
        print(f"decisions {done_decisions} episodes {episodes} wall {wall:.0f}s "
              f"coverage(last 10) {np.mean(coverages[-10:]) if coverages else float('nan'):.2f}",
              flush=True)
        if wall > 60 * args.time_limit_min:
            break
    log.close()
    env.close()
    plot(log_path, args.out / "train_curve.png")


def plot(log_path: Path, png: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    rows = [r for r in csv.DictReader(open(log_path)) if r["episode_coverage"]]
    x = [int(r["decisions"]) for r in rows]
    fig, ax = plt.subplots(figsize=(5, 3))
    ax.plot(x, [float(r["episode_coverage"]) for r in rows])
    ax.set_xlabel("decisions")
    ax.set_ylabel("team coverage, last 10 episodes (%)")
    fig.tight_layout()
    fig.savefig(png, dpi=100)


def evaluate(args: Args) -> None:
    from scipy.stats import wilcoxon

    torch.set_num_threads(1)
    env = gymnasium.make("fourcnet/ExploreSingle-v0", config=env_config(args))
    agent = Agent(env.observation_space["candidates"].shape[1])
    agent.load_state_dict(torch.load(args.out / "ppo_explore.pt")["agent"])
    planning = env.unwrapped.multi.trial_config.planning

    def ppo(obs):
        with torch.no_grad():
            h, _ = agent._rows(to_torch(obs))
            logits = agent.score(h).squeeze(-1)
            logits = logits.masked_fill(to_torch(obs)["action_mask"] == 0, -1e9)
        return int(logits.argmax())

    seeds, seed = [], 0
    while len(seeds) < args.seeds:  # held-out seeds whose world can be built
        seed = reset(env, seed)[1]
        seeds.append(seed - 1)
    results: dict[str, list[float]] = {}
    for name in ("random", "nearest", "utility", "ppo"):
        cov = []
        for seed in seeds:
            policy = ppo if name == "ppo" else baseline(name, planning, seed)
            obs, _ = env.reset(seed=seed)
            done = False
            while not done:
                obs, _, term, trunc, _ = env.step(policy(obs))
                done = term or trunc
            cov.append(env.unwrapped.summary["team_coverage"])
        results[name] = cov
        print(f"{name:>8}: {np.mean(cov):.2f} +- {np.std(cov):.2f} % team coverage", flush=True)
    report = {"seeds": seeds, "coverage": results, "summary": {}}
    for name, cov in results.items():
        row = {"mean": float(np.mean(cov)), "std": float(np.std(cov))}
        if name != "ppo":
            diff = np.asarray(results["ppo"]) - np.asarray(cov)
            row["wilcoxon_p_ppo_vs"] = (float(wilcoxon(results["ppo"], cov).pvalue)
                                        if np.any(diff != 0) else 1.0)
            print(f"ppo vs {name}: mean diff {diff.mean():+.2f}, Wilcoxon p = "
                  f"{row['wilcoxon_p_ppo_vs']:.3g}")
        report["summary"][name] = row
    (args.out / "eval.json").write_text(json.dumps(report, indent=1))
    env.close()


if __name__ == "__main__":
    a = tyro.cli(Args)
    train(a) if a.mode == "train" else evaluate(a)
