"""Per-robot decentralized exploration policy: goal choice, goal keeping, path following.

Each robot owns one `ExplorationPolicy`, the `planner.base.Planner` of every core planner;
what tells the planners apart is its `Utility` (`planner.goals`). Every planning cycle `plan`
detects frontiers on the robot's belief, prices every cell with one Dijkstra run and picks
the best candidate of the utility; every control tick `control` follows the chosen path with
the elastic band.

A held goal is kept (its path refreshed from the robot's current cell on the new belief)
unless it is reached, becomes unreachable or unaffordable, or the best new candidate beats
its fresh utility by `replan_improvement`; the hysteresis stops a robot dithering between
two frontiers of near-equal utility. Reached goals are remembered and never chosen again,
since a frontier that survives a visit (for example one facing an obstacle's unseen
interior) would otherwise trap the robot.
"""

from __future__ import annotations

import math

import numpy as np

from planner.belief import Belief, cost_field
from planner.config import PlannerConfig
from planner.elastic_band import _BACKOFF_SPEED, ElasticBand, body_frame
from planner.frontiers import find_frontiers
from planner.goals import Candidate, Utility
from testbed.core.grid import inflate_obstacles
from testbed.core.maps import GridMap

_PROGRESS_WINDOW = 30  # path points searched ahead of the last progress index per tick
_PROGRESS_STEP = 0.2  # m closer to the goal that counts as progress for the stuck timer
_GIVE_UP_RADIUS = 0.3  # m a robot must move from its anchor to reset the give-up timer
_BACKOFF_HOLD = 0.5  # s a stall guard's straight back-off lasts (7.5 cm at 0.15 m/s)
# `stall_guard`: a tick stalls when the robot commanded at least _STALL_MIN_V forward and the
# body advanced less than _STALL_SHARE of it, with a scan point within robot_radius +
# _STALL_MARGIN; _STALL_TICKS stalled ticks in a row back it off. Accelerating from rest or out
# of a turn gives single stalled ticks; pushing against a trunk beside the lane gives runs of
# 2-10 at 0.2-0.3 m/s before the wheel climbs it.
_STALL_MIN_V = 0.5
_STALL_SHARE = 0.4
_STALL_MARGIN = 0.1
_STALL_TICKS = 2


_BODY_POINTS = 12  # points on the circle that stands for a teammate's body


def teammate_points(hits_xy: np.ndarray, radius: float) -> np.ndarray:
    """Return ``[J * 12, 2]`` world points: for each teammate return in `hits_xy` ``[J, 2]``
    (metres), 12 points on the circle of `radius` m around it; the returns themselves
    when `radius` is 0."""
    hits = np.asarray(hits_xy, dtype=np.float64).reshape(-1, 2)
    if radius <= 0.0 or hits.shape[0] == 0:
        return hits
    angles = np.linspace(0.0, 2.0 * math.pi, _BODY_POINTS, endpoint=False)
    ring = radius * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    return (hits[:, None, :] + ring[None, :, :]).reshape(-1, 2)


_REAR_EXTENT = 0.30  # m, centre to rear bumper (the Jackal is symmetric; cf. the front's)
_REAR_MARGIN = 0.08  # m behind the rear bumper within which a point ends a held back-off
_REAR_HALF_WIDTH = 0.30  # m, half of the lane behind the body a held back-off keeps clear


def _rear_blocked(pose: tuple[float, float, float], obstacle_xy: np.ndarray) -> bool:
    """Return whether an obstacle point lies in the lane just behind the body."""
    points = np.asarray(obstacle_xy, dtype=np.float64).reshape(-1, 2)
    if points.size == 0:
        return False
    forward, lateral = body_frame(points, pose[0], pose[1], pose[2])
    behind = -forward
    lane = (behind > 0.0) & (np.abs(lateral) <= _REAR_HALF_WIDTH)
    return bool(lane.any() and behind[lane].min() <= _REAR_EXTENT + _REAR_MARGIN)


def _near_segment(points: np.ndarray, a: np.ndarray, b: np.ndarray, radius: float) -> bool:
    """Return True when a point of `points` ``[M, 2]`` lies within `radius` of segment a-b."""
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    if pts.shape[0] == 0:
        return False
    ab = b - a
    denom = float(ab @ ab)
    t = np.zeros(pts.shape[0]) if denom <= 0.0 else np.clip((pts - a) @ ab / denom, 0.0, 1.0)
    closest = a[None, :] + t[:, None] * ab[None, :]
    gap = pts - closest
    return bool((np.einsum("ij,ij->i", gap, gap) < radius * radius).any())


def clear_observed(belief: Belief, radius: float) -> np.ndarray:
    """Return bool ``[H, W]``: observed cells farther than `radius` metres from every
    observed obstacle. Predicted cells never count, so the mask is the same whatever the
    predictor filled in (`NavigationConfig.lookahead_observed`)."""
    observed = np.asarray(belief.observed, dtype=bool)
    seen_obstacles = observed & belief.obstacles
    return observed & ~inflate_obstacles(seen_obstacles, radius / belief.resolution)


class ExplorationPolicy:
    """One robot's exploration policy: goal selection by `utility` and elastic-band control.

    `utility` scores the goals (`planner.paper.PaperUtility`, `planner.visibility
    .VisibilityUtility`, `planner.nearest.NearestFrontier`); None is the visibility utility.
    """

    def __init__(self, config: PlannerConfig | None = None, utility: Utility | None = None) -> None:
        self.config = config or PlannerConfig()
        if utility is None:
            from planner.visibility import VisibilityUtility

            utility = VisibilityUtility(self.config)
        self.utility = utility
        self.nav = self.config.navigation
        self.band = ElasticBand(self.nav)
        self._goal: Candidate | None = None
        self._goal_xy: np.ndarray | None = None
        self._path_xy = np.zeros((0, 2))
        self._band_xy = np.zeros((0, 2))
        self._progress = 0
        self._via_index: int | None = None  # path index of a lane sweep's entry, not passed
        self._backoff = 0.0  # s left of a held back-off
        self._backoff_cmd = (0.0, 0.0)
        self._last_v = 0.0
        self._last_pose: tuple[float, float, float] | None = None
        self._stall_ticks = 0
        self._stall_backoffs = 0
        self._best_gap = math.inf
        self._stalled = 0.0
        self._abandoned = 0
        self._reached: list[np.ndarray] = []
        self._done = False
        self._goal_energy: float | None = None  # energy left when the held goal was chosen
        self._last_energy: float | None = None
        self._pending_abandon: float | None = None
        self._energy_abandoned = 0.0
        self._anchor: np.ndarray | None = None  # where the give-up timer started
        self._still = 0.0  # seconds holding a goal within _GIVE_UP_RADIUS of the anchor
        self._gave_up = False
        # Observed cells clear of observed obstacles at the last plan, and that plan's grid
        # (its frame): where `lookahead_observed` may steer further (None while it is off).
        self._clear_seen: np.ndarray | None = None
        self._clear_grid: GridMap | None = None

    @property
    def goal(self) -> Candidate | None:
        """Return the held goal candidate, or None."""
        return self._goal

    @property
    def goal_xy(self) -> np.ndarray | None:
        """Return the held goal's world ``(x, y)`` in metres, or None."""
        return None if self._goal_xy is None else self._goal_xy.copy()

    @property
    def path_xy(self) -> np.ndarray:
        """Return the held global path ``[N, 2]`` in world metres (empty without a goal)."""
        return self._path_xy.copy()

    @property
    def band_xy(self) -> np.ndarray:
        """Return the last elastic band ``[N, 2]`` in world metres (empty before `control`)."""
        return self._band_xy.copy()

    @property
    def reached_xy(self) -> np.ndarray:
        """Return ``[K, 2]`` world metres of goals reached so far."""
        return np.asarray(self._reached, dtype=np.float64).reshape(-1, 2)

    @property
    def abandoned(self) -> int:
        """Return how many goals were given up as unreachable in practice (stuck)."""
        return self._abandoned

    @property
    def energy_abandoned(self) -> float:
        """Return the Eq. 1 energy spent pursuing goals that were later abandoned (stuck)."""
        return self._energy_abandoned

    @property
    def gave_up(self) -> bool:
        """Return True once the robot gave up (`NavigationConfig.give_up_time`); it stays
        done and plans nothing more."""
        return self._gave_up

    @property
    def done(self) -> bool:
        """Return True once a planning cycle found no candidate goal, or the robot gave up
        (`gave_up`)."""
        return self._done or self._gave_up

    @property
    def stall_backoffs(self) -> int:
        """Return how many times the stall guard backed the robot off (`stall_guard`)."""
        return self._stall_backoffs

    def stats(self) -> dict[str, int | float | bool]:
        """Return the counts the trial summary reports per robot: goals reached and
        abandoned, the energy spent on abandoned goals, stall back-offs, whether it gave up."""
        return {
            "energy_abandoned_goals": self._energy_abandoned,
            "goals_reached": len(self._reached) - self._abandoned,
            "goals_abandoned": self._abandoned,
            "stall_backoffs": self._stall_backoffs,
            "gave_up": self._gave_up,
        }

    def plan(
        self,
        belief: Belief,
        pose_xy_yaw: tuple[float, float, float],
        energy_left: float | None = None,
    ) -> Candidate | None:
        """Return the goal to pursue after this planning cycle, or None when none is affordable.

        `pose_xy_yaw` is ``(x, y, yaw)`` in metres and radians; `energy_left` is the remaining
        Eq. 1 budget (energy units), None for unlimited.
        """
        cfg = self.config
        if self._gave_up:
            return None
        belief = belief.gated(cfg.belief.min_confidence)
        robot_xy = np.asarray(pose_xy_yaw[:2], dtype=np.float64)
        if self._pending_abandon is not None and energy_left is not None:
            self._energy_abandoned += max(0.0, self._pending_abandon - float(energy_left))
        self._pending_abandon = None
        self._last_energy = None if energy_left is None else float(energy_left)
        if self._goal_xy is not None and self._within(robot_xy, self._goal_xy):
            self._reached.append(self._goal_xy.copy())
            self._clear_goal()
        rows, cols = belief.shape
        start = belief.grid.world_to_cell(robot_xy)
        start = (int(np.clip(start[0], 0, rows - 1)), int(np.clip(start[1], 0, cols - 1)))
        field = cost_field(belief, start, cfg, self.utility.limit(energy_left))
        if self.nav.lookahead_observed is not None:
            self._clear_seen = clear_observed(belief, self.nav.robot_radius)
            self._clear_grid = belief.grid
        cycle = self.utility.cycle(belief, field, energy_left)
        frontiers = find_frontiers(
            belief.observed, belief.obstacles, cfg.utility.min_frontier_size
        )
        skip = np.concatenate([self.reached_xy, robot_xy[None, :]])
        candidates = cycle.candidates(frontiers, skip)
        held = None if self._goal is None else cycle.held(self._goal)
        choice = self._choose(held, candidates)
        if choice is None:
            self._clear_goal()
            self._done = True
            return None
        self._done = False
        self._set_goal(choice, belief)
        return choice

    def control(
        self,
        pose: tuple[float, float, float],
        obstacle_xy: np.ndarray,
        dt: float = 0.1,
        teammate_xy: np.ndarray | None = None,
        tilt: float | None = None,
    ) -> tuple[float, float]:
        """Return ``(v in m/s, omega in rad/s)`` toward the held goal; (0, 0) without one.

        `obstacle_xy` ``[M, 2]`` are the latest scan's obstacle points in the world frame;
        `dt` is the control period in seconds (for the stuck timer). `teammate_xy` ``[J, 2]``
        are the scan's returns from teammates, each standing for a body of radius
        `teammate_body` (`teammate_points`); None when the scan does not say. A goal
        approached by less than 0.2 m within `stuck_timeout` is abandoned: it is remembered
        like a reached goal so it is not chosen again, and the next planning cycle picks
        another. `tilt` is the body's tilt from upright in radians (IMU or odometry
        orientation), None when unknown; this policy does not read it.
        """
        v, omega = self._control(pose, obstacle_xy, dt, teammate_xy)
        self._last_v = v
        self._last_pose = (float(pose[0]), float(pose[1]), float(pose[2]))
        return v, omega

    def _stalled_tick(
        self, pose: tuple[float, float, float], obstacle_xy: np.ndarray, dt: float
    ) -> bool:
        """Count `stall_guard`'s stalled ticks; return True when a run reaches _STALL_TICKS."""
        last = self._last_pose
        if last is None or self._last_v < _STALL_MIN_V or dt <= 0.0:
            self._stall_ticks = 0
            return False
        advance = (
            (pose[0] - last[0]) * math.cos(last[2]) + (pose[1] - last[1]) * math.sin(last[2])
        ) / dt
        points = np.asarray(obstacle_xy, dtype=np.float64).reshape(-1, 2)
        near = points.shape[0] > 0 and float(
            np.min(np.hypot(points[:, 0] - pose[0], points[:, 1] - pose[1]))
        ) < self.nav.robot_radius + _STALL_MARGIN
        if near and advance < _STALL_SHARE * self._last_v:
            self._stall_ticks += 1
        else:
            self._stall_ticks = 0
        if self._stall_ticks >= _STALL_TICKS:
            self._stall_ticks = 0
            return True
        return False

    def _control(
        self,
        pose: tuple[float, float, float],
        obstacle_xy: np.ndarray,
        dt: float,
        teammate_xy: np.ndarray | None,
    ) -> tuple[float, float]:
        if self._goal_xy is None or self._path_xy.shape[0] == 0:
            self._band_xy = np.zeros((0, 2))
            return 0.0, 0.0
        if teammate_xy is not None:
            obstacle_xy = np.concatenate(
                [
                    np.asarray(obstacle_xy, dtype=np.float64).reshape(-1, 2),
                    teammate_points(teammate_xy, self.nav.teammate_body),
                ]
            )
        robot_xy = np.asarray(pose[:2], dtype=np.float64)
        if self._held_in_place(robot_xy, dt):
            self._gave_up = True
            self._clear_goal()
            self._band_xy = np.zeros((0, 2))
            return 0.0, 0.0
        if self._via_index is not None and self._progress >= self._via_index:
            self._via_index, self._best_gap = None, math.inf  # on the lane: now the goal
        aim = self._goal_xy if self._via_index is None else self._path_xy[self._via_index]
        gap = math.hypot(*(robot_xy - aim))
        if gap < self._best_gap - _PROGRESS_STEP:
            self._best_gap, self._stalled = gap, 0.0
        else:
            self._stalled += dt
        if self._stalled > self.nav.stuck_timeout:
            self._reached.append(self._goal_xy.copy())
            self._abandoned += 1
            self._pending_abandon = self._goal_energy
            self._clear_goal()
            self._band_xy = np.zeros((0, 2))
            return 0.0, 0.0
        if self._within(robot_xy, self._goal_xy):
            self._band_xy = robot_xy[None, :].copy()
            return 0.0, 0.0
        # Only a window ahead is searched so a path looping back near itself is not skipped.
        lo = self._progress
        hi = min(self._path_xy.shape[0], lo + _PROGRESS_WINDOW)
        window = self._path_xy[lo:hi]
        self._progress = lo + int(np.argmin(np.hypot(*(window - robot_xy).T)))
        remaining = self._path_xy[self._progress + 1 :]
        if remaining.shape[0] == 0:
            remaining = self._path_xy[-1:]
        self._band_xy = self.band.update(remaining, pose, obstacle_xy)
        if self.nav.stall_guard and self._backoff <= 0.0 and self._stalled_tick(
            pose, obstacle_xy, dt
        ):
            self._stall_backoffs += 1
            self._backoff, self._backoff_cmd = _BACKOFF_HOLD, (-_BACKOFF_SPEED, 0.0)
        if self._backoff > 0.0 and _rear_blocked(pose, obstacle_xy):
            self._backoff = 0.0  # never back into what lies behind
        if self._backoff > 0.0:
            self._backoff -= dt
            return self._backoff_cmd
        reach = self._lookahead(pose, obstacle_xy)
        return self.band.command(pose, self._band_xy, obstacle_xy, reach)

    def _lookahead(
        self, pose: tuple[float, float, float], obstacle_xy: np.ndarray | None = None
    ) -> float | None:
        """Return `lookahead_observed` when the straight line to the band point that far
        ahead crosses only clear observed cells (`clear_observed`) and passes every point of
        `obstacle_xy` ``[M, 2]`` (the latest scan's, m) by more than `robot_radius`, else None
        (the config's `lookahead`). The scan catches obstacles the last plan's map had not
        seen."""
        far = self.nav.lookahead_observed
        grid = self._clear_grid
        if far is None or self._clear_seen is None or grid is None or self._band_xy.shape[0] < 2:
            return None
        robot = np.asarray(pose[:2], dtype=np.float64)
        dist = np.hypot(*(self._band_xy - robot).T)
        ahead = np.nonzero(dist >= far)[0]
        if ahead.size == 0:
            return None  # the band ends nearer: the default steers to its end anyway
        target = self._band_xy[ahead[0]]
        steps = max(2, int(math.ceil(float(dist[ahead[0]]) / (0.5 * grid.resolution))) + 1)
        line = robot[None, :] + np.linspace(0.0, 1.0, steps)[:, None] * (target - robot)
        cells = grid.world_to_cell(line)
        if not bool(grid.in_bounds(cells).all()):
            return None
        if not bool(self._clear_seen[cells[:, 0], cells[:, 1]].all()):
            return None
        if obstacle_xy is not None and _near_segment(
            obstacle_xy, robot, target, self.nav.robot_radius
        ):
            return None
        return far

    def _held_in_place(self, robot_xy: np.ndarray, dt: float) -> bool:
        """Advance the give-up timer; return True once it passes `give_up_time`."""
        limit = self.nav.give_up_time
        if limit is None:
            return False
        if self._anchor is None or math.hypot(*(robot_xy - self._anchor)) > _GIVE_UP_RADIUS:
            self._anchor, self._still = robot_xy.copy(), 0.0
        else:
            self._still += dt
        return self._still > limit

    def _choose(self, held: Candidate | None, candidates: list[Candidate]) -> Candidate | None:
        """Return the held goal unless a candidate beats it by `replan_improvement`."""
        best = candidates[0] if candidates else None
        if held is None:
            return best
        if best is None:
            return held
        margin = self.config.utility.replan_improvement * abs(held.utility)
        return best if best.utility > held.utility + margin else held

    def _set_goal(self, candidate: Candidate, belief: Belief) -> None:
        """Hold `candidate` and its path in world coordinates, restarting path progress."""
        grid = belief.grid
        if self._goal is None or tuple(self._goal.goal) != tuple(candidate.goal):
            self._best_gap, self._stalled = math.inf, 0.0
            self._goal_energy = self._last_energy
        self._goal = candidate
        self._goal_xy = grid.cell_to_world(np.asarray(candidate.goal, dtype=np.float64))
        self._path_xy = grid.cell_to_world(candidate.path.cells)
        self._progress = 0
        # A lane sweep's path first heads for its lane's entry, maybe away from the goal:
        # until the robot passes the entry, progress is measured towards the entry.
        self._via_index = None
        if candidate.via is not None:
            hits = np.flatnonzero((candidate.path.cells == np.asarray(candidate.via)).all(axis=1))
            if hits.size and hits[0] > 0:
                self._via_index = int(hits[0])

    def _clear_goal(self) -> None:
        """Drop the held goal and its path."""
        self._goal = None
        self._goal_xy = None
        self._path_xy = np.zeros((0, 2))
        self._progress = 0
        self._via_index = None

    def _within(self, a: np.ndarray, b: np.ndarray) -> bool:
        """Return whether world points `a` and `b` are within `goal_tolerance` metres."""
        return bool(math.hypot(*(np.asarray(a) - np.asarray(b))) <= self.nav.goal_tolerance)
