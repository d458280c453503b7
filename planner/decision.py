"""A planner whose goal choice is made outside it: the decision level of the RL environments.

`DecisionPolicy` is an `ExplorationPolicy` split at the goal choice. ``propose(belief, pose,
energy_left)`` runs everything a planning cycle does up to the choice (reached goals, the
cost field, frontiers, the utility's candidates and the held goal re-scored) and returns it
as a `Proposal`; ``commit(choice)`` then holds the chosen candidate (or none) exactly as
``plan`` would. ``commit(proposal.default)`` is ``plan``: the same state, goal and path, so
a run that always commits the default reproduces the planner's own trial.

``plan`` still works (it proposes and commits the default), so a `DecisionPolicy` is a
`planner.base.Planner` and survives `copy.deepcopy`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from planner.belief import Belief, CostField
from planner.config import PlannerConfig
from planner.goals import Candidate, Cycle, Utility
from planner.policy import ExplorationPolicy


@dataclass(frozen=True)
class Proposal:
    """What one planning cycle offers before the choice.

    candidates: the utility's candidates on this belief, best first.
    held: the held goal re-scored on this belief, or None (no goal, or no longer worth it).
    default: the planner's own choice (`ExplorationPolicy._choose`: the best candidate unless
        the held goal is within `replan_improvement` of it), or None when there is none.
    cycle: the utility's scorer of this cycle (`Cycle.score` prices any goal cell, when the
        utility has one).
    field: this cycle's cost field from the robot's cell.
    belief: the belief the cycle planned on.
    """

    candidates: list[Candidate]
    held: Candidate | None
    default: Candidate | None
    cycle: Cycle
    field: CostField
    belief: Belief


class _Stop(Exception):
    """Raised inside `plan` at the goal choice while proposing."""


class _Watched:
    """A utility that remembers the last cycle (and its cost field) it handed out."""

    def __init__(self, utility: Utility) -> None:
        self.utility = utility
        self.last: tuple[Cycle, CostField] | None = None

    def limit(self, energy_left: float | None) -> float | None:
        """Return the wrapped utility's limit."""
        return self.utility.limit(energy_left)

    def cycle(self, belief: Belief, field: CostField, energy_left: float | None) -> Cycle:
        """Return the wrapped utility's cycle, remembered with `field`."""
        cycle = self.utility.cycle(belief, field, energy_left)
        self.last = (cycle, field)
        return cycle


class DecisionPolicy(ExplorationPolicy):
    """An exploration policy whose goal is chosen between `propose` and `commit`."""

    def __init__(self, config: PlannerConfig | None = None, utility: Utility | None = None) -> None:
        super().__init__(config, utility)
        self.utility = _Watched(self.utility)
        self._proposing = False
        self._proposal: Proposal | None = None
        self._belief: Belief | None = None

    @classmethod
    def of(cls, policy: ExplorationPolicy) -> DecisionPolicy:
        """Return a fresh `DecisionPolicy` with `policy`'s config and utility."""
        if not isinstance(policy, ExplorationPolicy):
            raise TypeError(
                f"a decision-level planner wraps an ExplorationPolicy, got {type(policy).__name__}"
            )
        return cls(policy.config, policy.utility)

    def propose(
        self,
        belief: Belief,
        pose_xy_yaw: tuple[float, float, float],
        energy_left: float | None = None,
    ) -> Proposal | None:
        """Run a planning cycle up to the goal choice; return its `Proposal`, or None when the
        robot gave up (it then plans nothing more). Follow with `commit`."""
        self._proposal, self._belief = None, belief
        self._proposing = True
        try:
            super().plan(belief, pose_xy_yaw, energy_left)
        except _Stop:
            pass
        finally:
            self._proposing = False
        return self._proposal

    def commit(self, choice: Candidate | None) -> Candidate | None:
        """Hold `choice` (a candidate of the last proposal, its held goal, a goal the cycle
        scored, or None for no goal) as `plan` would; return it."""
        if self._proposal is None or self._belief is None:
            raise RuntimeError("DecisionPolicy.commit without a proposal; call propose first")
        belief, self._proposal = self._belief, None
        self._done = choice is None  # no goal: done until a later cycle finds one
        if choice is None:
            self._clear_goal()
        else:
            self._set_goal(choice, belief)
        return choice

    def plan(
        self,
        belief: Belief,
        pose_xy_yaw: tuple[float, float, float],
        energy_left: float | None = None,
    ) -> Candidate | None:
        """Propose and commit the planner's own choice (`ExplorationPolicy.plan`)."""
        proposal = self.propose(belief, pose_xy_yaw, energy_left)
        if proposal is None:
            return None
        return self.commit(proposal.default)

    def _choose(self, held: Candidate | None, candidates: list[Candidate]) -> Candidate | None:
        default = super()._choose(held, candidates)
        if not self._proposing:
            return default
        assert self.utility.last is not None and self._belief is not None
        cycle, field = self.utility.last
        self._proposal = Proposal(list(candidates), held, default, cycle, field, self._belief)
        raise _Stop


def nearest_cell(field: CostField, cell: tuple[int, int]) -> tuple[int, int] | None:
    """Return the cell the cost field reaches that lies nearest `cell` (grid distance), or
    None when it reaches none."""
    reach = np.isfinite(field.cost)
    if reach[cell]:
        return cell
    rows, cols = np.nonzero(reach)
    if rows.size == 0:
        return None
    k = int(np.argmin((rows - cell[0]) ** 2 + (cols - cell[1]) ** 2))
    return int(rows[k]), int(cols[k])
