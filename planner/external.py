"""A planner that explores nothing itself: it drives to goals given from outside.

`ExternalGoals` is the `planner.base.Planner` of ``fourcnet robot --planner external``: an
outside explorer (a frontier explorer, RViz's "2D Goal Pose", a script) chooses where the
robot goes with `set_goal`, and the testbed's own navigation drives there: every planning
cycle the minimum-energy path to the goal on the robot's belief (`planner.belief.cost_field`,
the Dijkstra run the exploring planners use, on the same inflated obstacles), every control
tick `planner.policy.ExplorationPolicy`'s path following and elastic band with its stuck
timer, stall guard and give-up timer.

Each goal ends once, with one of `TERMINAL`: ``reached`` (within `goal_tolerance`),
``unreachable`` (outside the map, on a blocked cell, or no path on the belief),
``stuck`` (the stuck timer or the give-up timer fired), ``replaced`` (a newer goal came) or
``cancelled``. The planner records these as `GoalEvent` s, with ``active`` when a goal is
taken; the caller takes them with `pop_events`. Without a goal the robot stands still and
the planner is never `done`: it waits for the next goal.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from planner.belief import Belief, cost_field
from planner.config import PlannerConfig
from planner.goals import candidate, goal_path
from planner.policy import ExplorationPolicy

TERMINAL = ("reached", "unreachable", "stuck", "replaced", "cancelled")
"""How a goal ends."""


@dataclass(frozen=True)
class GoalEvent:
    """A goal's change of status."""

    goal_id: int
    xy: tuple[float, float]
    """The goal in world metres."""
    status: str
    """``active`` or one of `TERMINAL`."""
    detail: str = ""
    """Why, in words (empty for ``active`` and ``reached``)."""


class ExternalGoals(ExplorationPolicy):
    """Drives to the goal of the latest `set_goal` and reports how each goal ended."""

    def __init__(self, config: PlannerConfig | None = None) -> None:
        super().__init__(config)
        self._target: tuple[int, np.ndarray] | None = None
        self._next_id = 1
        self._events: list[GoalEvent] = []
        self._counts = {status: 0 for status in TERMINAL}
        self._received = 0

    # ------------------------------------------------------------------ goals
    @property
    def goal_id(self) -> int | None:
        """Return the id of the goal being driven to, or None."""
        return None if self._target is None else self._target[0]

    def set_goal(self, xy: tuple[float, float], goal_id: int | None = None) -> int:
        """Drive to world point `xy` (m) from the next planning cycle on, replacing any held
        goal; return its id (`goal_id`, or the next of this planner's own). Raise ValueError
        when `xy` is not two finite numbers."""
        point = np.asarray(xy, dtype=np.float64).reshape(-1)
        if point.shape != (2,) or not np.isfinite(point).all():
            raise ValueError(f"a goal is two finite world coordinates (m), got {xy!r}")
        if self._target is not None:
            self._finish("replaced", "a newer goal arrived")
        gid = self._next_id if goal_id is None else int(goal_id)
        self._next_id = max(self._next_id, gid) + 1
        self._target = (gid, point)
        self._received += 1
        self._events.append(GoalEvent(gid, (float(point[0]), float(point[1])), "active"))
        return gid

    def cancel(self, detail: str = "cancelled") -> None:
        """Stop driving to the held goal (it ends ``cancelled``); no-op without one."""
        if self._target is not None:
            self._finish("cancelled", detail)

    def pop_events(self) -> list[GoalEvent]:
        """Return the goal events since the last call, oldest first, and forget them."""
        events, self._events = self._events, []
        return events

    def _finish(self, status: str, detail: str = "") -> None:
        assert self._target is not None
        gid, point = self._target
        self._events.append(GoalEvent(gid, (float(point[0]), float(point[1])), status, detail))
        self._counts[status] += 1
        self._target = None
        self._clear_goal()
        self._best_gap, self._stalled = math.inf, 0.0
        self._anchor, self._still = None, 0.0

    # ------------------------------------------------------------------ Planner protocol
    @property
    def done(self) -> bool:
        """Return False: the planner waits for goals, it never runs out of them."""
        return False

    def plan(
        self,
        belief: Belief,
        pose_xy_yaw: tuple[float, float, float],
        energy_left: float | None = None,
    ) -> object | None:
        """Plan the minimum-energy path to the held goal on `belief`; return the goal's world
        ``(x, y)``, or None without a goal or when it ended in this cycle (reached, or
        unreachable on this belief)."""
        self._last_energy = None if energy_left is None else float(energy_left)
        if self._target is None:
            return None
        cfg = self.config
        point = self._target[1]
        robot_xy = np.asarray(pose_xy_yaw[:2], dtype=np.float64)
        if self._within(robot_xy, point):
            self._finish("reached")
            return None
        grid = belief.grid
        rows, cols = belief.shape
        low = np.asarray(grid.origin, dtype=np.float64)
        high = low + belief.resolution * np.array([cols, rows])
        if not bool(((point >= low) & (point < high)).all()):
            self._finish("unreachable", "outside the map")
            return None
        cell = grid.world_to_cell(point)
        goal = (int(min(cell[0], rows - 1)), int(min(cell[1], cols - 1)))
        start = grid.world_to_cell(robot_xy)
        start = (int(np.clip(start[0], 0, rows - 1)), int(np.clip(start[1], 0, cols - 1)))
        field = cost_field(belief, start, cfg)
        if field.blocked[goal]:
            self._finish(
                "unreachable",
                "on a blocked cell of the belief (an obstacle inflated by robot_radius, or the "
                "world's edge)",
            )
            return None
        route = goal_path(belief, field, goal, cfg) if math.isfinite(field.cost[goal]) else None
        if route is None:
            self._finish("unreachable", "no path on the belief")
            return None
        cells, path = route
        self._set_goal(candidate(belief, cells, path, 0.0, -path.cost), belief)
        self._goal_xy = point.copy()  # the requested point, not its cell's centre
        return point.copy()

    def control(
        self,
        pose: tuple[float, float, float],
        obstacle_xy: np.ndarray,
        dt: float = 0.1,
        teammate_xy: np.ndarray | None = None,
        tilt: float | None = None,
    ) -> tuple[float, float]:
        """Return ``(v, omega)`` along the held path (`ExplorationPolicy.control`); (0, 0)
        without a goal. A goal within `goal_tolerance` ends ``reached``; one the stuck or
        give-up timer drops ends ``stuck``."""
        if self._target is None:
            return 0.0, 0.0
        if self._within(np.asarray(pose[:2], dtype=np.float64), self._target[1]):
            self._finish("reached")
            return 0.0, 0.0
        abandoned = self._abandoned
        v, omega = super().control(pose, obstacle_xy, dt, teammate_xy, tilt)
        nav = self.nav
        if self._gave_up:
            self._gave_up = False  # waits for the next goal instead of retiring
            self._finish("stuck", f"held in place for give_up_time ({nav.give_up_time:g} s)")
        elif self._abandoned != abandoned:
            self._reached.pop()  # an abandoned goal is not remembered: goals come from outside
            self._finish("stuck", f"no progress for stuck_timeout ({nav.stuck_timeout:g} s)")
        return v, omega

    def stats(self) -> dict[str, int | float | bool]:
        """Return the goal counts: received, and how many ended each way (`TERMINAL`);
        ``goals_reached`` and ``goals_abandoned`` (stuck) as summary.json reads them."""
        return {
            "goals_received": self._received,
            **{f"goals_{status}": n for status, n in self._counts.items()},
            "goals_abandoned": self._counts["stuck"],
            "stall_backoffs": self._stall_backoffs,
            "energy_abandoned_goals": 0.0,
            "gave_up": False,
        }
