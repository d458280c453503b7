"""The planner protocol: what a trial and the robot stack ask of one robot's planner.

One planner object per robot, built by its registered factory (`planner.registry.PLANNERS`,
``factory(ctx: testbed.core.plugins.Context)`` with the trial's `PlannerConfig` as
``ctx.config``). The caller drives it with two calls:

- every planning period, ``plan(belief, pose, energy_left)``: the robot's `Belief` (its
  predicted map, what it observed, the predictor's confidence and obstacle probability, the
  teammate trajectories it received and its territory), its pose and its Eq. 1 energy left;
- every control tick, ``control(pose, obstacle_xy, dt, teammate_xy, tilt) -> (v, omega)``.

The trial stops a robot once it is `done` or out of energy, reads `goal_xy` and `path_xy`
for the recording, and writes `stats` into the robot's row of summary.json. The robot stack
on the bridge may plan on a deep copy beside the control loop and swap it in afterwards, so a
planner must survive `copy.deepcopy`.
"""

from __future__ import annotations

from typing import Any, Protocol, runtime_checkable

import numpy as np

from planner.belief import Belief

STATS = {
    "energy_abandoned_goals": 0.0,
    "goals_reached": 0,
    "goals_abandoned": 0,
    "stall_backoffs": 0,
    "gave_up": False,
}
"""The per-robot keys of summary.json that `Planner.stats` fills, each with the value written
when a planner does not report it: Eq. 1 energy spent on goals later abandoned, goals
reached and abandoned, back-offs of the stall guard, and whether the robot gave up exploring."""


@runtime_checkable
class Planner(Protocol):
    """One robot's exploration planner: goal and path from the belief, then (v, omega)."""

    def plan(
        self,
        belief: Belief,
        pose_xy_yaw: tuple[float, float, float],
        energy_left: float | None = None,
    ) -> object | None:
        """Choose the goal and path to follow from `belief`; return the goal, or None when
        there is none (the planner is then `done` until a later plan finds one).

        `pose_xy_yaw` is ``(x, y, yaw)`` in metres and radians in the belief's world frame;
        `energy_left` is the remaining Eq. 1 budget (energy units), None for unlimited.
        """
        ...

    def control(
        self,
        pose: tuple[float, float, float],
        obstacle_xy: np.ndarray,
        dt: float = 0.1,
        teammate_xy: np.ndarray | None = None,
        tilt: float | None = None,
    ) -> tuple[float, float]:
        """Return ``(v in m/s, omega in rad/s)`` for this control tick; (0, 0) without a goal.

        `pose` is ``(x, y, yaw)``; `obstacle_xy` ``[M, 2]`` the latest scan's obstacle points
        in the world frame (m); `dt` the control period (s); `teammate_xy` ``[J, 2]`` the scan's
        returns from teammates (None when the scan does not say); `tilt` the body's tilt from
        upright (rad), None when unknown.
        """
        ...

    @property
    def done(self) -> bool:
        """Return True while the planner has nothing left to explore."""
        ...

    @property
    def goal_xy(self) -> np.ndarray | None:
        """Return the held goal's world ``(x, y)`` in metres, or None."""
        ...

    @property
    def path_xy(self) -> np.ndarray:
        """Return the held path ``[N, 2]`` in world metres (empty without a goal)."""
        ...

    def stats(self) -> dict[str, Any]:
        """Return the robot's counts for summary.json: the keys of `STATS` it tracks (the
        others are written with their `STATS` value), plus any of its own."""
        ...
