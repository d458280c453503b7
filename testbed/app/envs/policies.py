"""Baseline policies over the decision-level observation (`testbed.app.envs.explore`).

Each is a callable ``policy(observation) -> action`` for one agent of ``fourcnet/Explore-v0``
or for ``fourcnet/ExploreSingle-v0`` (discrete actions):

- `RandomPolicy`: a uniformly random allowed action (seeded).
- `NearestPolicy`: the shown candidate cheapest to reach (Eq. 1 energy), keep when none.
- `UtilityPolicy`: the paper's Eq. 15 utility ``alpha I + beta T_norm + gamma D_norm`` from
  the candidates' features, argmax, keeping the held goal unless the best beats it by
  `replan_improvement` (the ``paper`` planner's rule). On a ``paper`` env it takes the
  planner's own choice, so its episode is ``fourcnet run --planner paper`` on that seed.
"""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from planner.config import PlannerConfig
from testbed.app.envs.explore import FEATURES

_COL = {name: j for j, name in enumerate(FEATURES)}


def _valid(obs: Mapping[str, np.ndarray]) -> tuple[np.ndarray, np.ndarray, int]:
    """Return (candidate rows, mask, K) of an observation."""
    mask = np.asarray(obs["action_mask"], dtype=bool)
    return np.asarray(obs["candidates"]), mask, mask.size - 1


class RandomPolicy:
    """A uniformly random allowed action."""

    def __init__(self, seed: int = 0) -> None:
        self.rng = np.random.default_rng(seed)

    def __call__(self, obs: Mapping[str, np.ndarray]) -> int:
        """Return an allowed action drawn uniformly."""
        _, mask, _ = _valid(obs)
        return int(self.rng.choice(np.flatnonzero(mask)))


class NearestPolicy:
    """The allowed candidate with the least energy to reach; keep when there is none."""

    def __call__(self, obs: Mapping[str, np.ndarray]) -> int:
        """Return the nearest candidate's index, or K (keep)."""
        rows, mask, k = _valid(obs)
        shown = np.flatnonzero(mask[:k])
        if shown.size == 0:
            return k
        return int(shown[np.argmin(rows[shown, _COL["energy"]])])


class UtilityPolicy:
    """Argmax of the Eq. 15 utility over the candidates, with the held goal's hysteresis."""

    def __init__(self, planning: PlannerConfig | None = None) -> None:
        utility = (planning or PlannerConfig()).utility
        self.weights = tuple(float(w) for w in utility.weights)
        self.replan_improvement = float(utility.replan_improvement)

    def utility(self, rows: np.ndarray) -> np.ndarray:
        """Return U of Eq. 15 for feature rows ``[N, F]`` (float64, as the planner sums it)."""
        alpha, beta, gamma = self.weights
        i, t, d = rows[:, _COL["info"]], rows[:, _COL["t_norm"]], rows[:, _COL["d_norm"]]
        return alpha * i + beta * t + gamma * d

    def __call__(self, obs: Mapping[str, np.ndarray]) -> int:
        """Return the best candidate unless the held goal is within `replan_improvement`."""
        rows, mask, k = _valid(obs)
        shown = np.flatnonzero(mask[:k])
        if shown.size == 0:
            return k
        u = self.utility(rows)
        best = int(shown[np.argmax(u[shown])])
        if not mask[k] or rows[k, _COL["valid"]] == 0:
            return best
        held = u[k]
        return best if u[best] > held + self.replan_improvement * abs(held) else k


BASELINES = ("random", "nearest", "utility")


def baseline(name: str, planning: PlannerConfig | None = None, seed: int = 0):
    """Return the baseline policy `name` (one of `BASELINES`)."""
    if name == "random":
        return RandomPolicy(seed)
    if name == "nearest":
        return NearestPolicy()
    if name == "utility":
        return UtilityPolicy(planning)
    from testbed.core.config import ConfigError

    raise ConfigError(f"baseline {name!r}; choose one of {', '.join(BASELINES)}")
