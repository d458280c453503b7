"""Configuration of the exploration planners, grouped by concern.

`PlannerConfig` holds the Eq. 1 energy model and three groups: `UtilityConfig` (how goals are
offered and scored), `TerritoryConfig` (how a team splits the world before radio contact) and
`NavigationConfig` (A* on the belief, the elastic band, path tracking and the guards of the
local controller). Which planner reads the config is `TrialConfig.planner`; each planner reads
the fields its docstring names.

Every field has a docstring with its unit; each config's ``__post_init__`` rejects values out
of range with a ConfigError (a ValueError) that names the config and the field, so a study
file with a typo fails loudly. Fields with fixed choices are ``Literal`` types: TOML files and
``--help`` list them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal, get_args

from testbed.core.config import ConfigError, check_choice, check_range

# Signed (alpha, beta, gamma) of Eq. 15, applied to I, T_norm and D_norm (see planner/paper.py).
# The paper states [4, -1, -5] in its frontier-selection paragraph (expert search) and
# alpha = beta = gamma = 0.33 "for all experiments"; with equal magnitudes, T and D can only be
# costs, so the 0.33 preset carries the same signs as [4, -1, -5].
WEIGHT_PRESETS: dict[str, tuple[float, float, float]] = {
    "paper-exploration": (0.33, -0.33, -0.33),
    "paper-tuned": (4.0, -1.0, -5.0),
}

TerritoryMode = Literal["none", "starts", "balanced"]
TERRITORY_MODES: tuple[str, ...] = get_args(TerritoryMode)
PredictedObstacles = Literal["block", "occlude"]
PREDICTED_OBSTACLES: tuple[str, ...] = get_args(PredictedObstacles)
DEFAULT_SENSOR_RANGE = 1.5  # m, the paper's simulated LiDAR range

JACKAL_MAX_SPEED = 2.0  # m/s, Clearpath Jackal top speed
JACKAL_MAX_YAW_RATE = 4.0  # rad/s, generous bound on a skid-steer Jackal's turn rate


def _checker(cfg: object):
    """Return ``check(name, lo, hi, lo_open=False, integer=False)`` for the fields of `cfg`."""
    n = type(cfg).__name__

    def check(
        name: str, lo: float, hi: float | None, *, lo_open: bool = False, integer: bool = False
    ) -> None:
        check_range(n, name, getattr(cfg, name), lo, hi, lo_open=lo_open, integer=integer)

    return check


@dataclass(frozen=True)
class UtilityConfig:
    """Which goals a planning cycle offers and how they are scored.

    The ``paper`` planner scores frontier goals with Eq. 15-17 (`weight_preset` or
    `custom_weights`, `info_radius`); the ``visibility`` planner with the gain its LiDAR
    would see per unit of Eq. 1 energy (`sensor_range` to `lanes`); ``nearest-frontier``
    reads only `min_frontier_size` and `replan_improvement`.
    """

    weight_preset: Literal["paper-exploration", "paper-tuned"] = "paper-exploration"
    """Signed Eq. 15 weights (alpha, beta, gamma) on (I, T_norm, D_norm) of the ``paper``
    planner.

    ``"paper-exploration"``: (0.33, -0.33, -0.33), the paper's "for all experiments" values;
    ``"paper-tuned"``: (4, -1, -5), the paper's expert-searched values. A positive weight is a
    reward, a negative one a cost: U = alpha * I + beta * T_norm + gamma * D_norm. Ignored when
    `custom_weights` is set.
    """

    custom_weights: tuple[float, float, float] | None = None
    """Explicit signed (alpha, beta, gamma) overriding `weight_preset`; None to use the preset."""

    info_radius: float = 1.0
    """Eq. 16 radius ``d_r`` in metres of the disc around a frontier goal (``paper``);
    > 0 and <= 10."""

    sensor_range: float | None = None
    """Sensing radius in metres the visibility gain ray-casts to; None = the LiDAR's
    ``range_max`` (a trial and the robot stack fill it in; standalone, the paper's simulated
    1.5 m); > 0 and <= 20."""

    view_step: float = 0.5
    """Spacing in metres of the viewpoints sampled along a candidate path (``visibility``);
    > 0 and <= 5."""

    teammate_weight: float = 0.2
    """Weight kept by unobserved cells within `teammate_radius` of a received teammate
    trajectory point (``visibility``): 1 ignores teammates, 0 treats what they passed as
    seen; in [0, 1]."""

    teammate_radius: float = 3.0
    """Radius in metres around each received teammate trajectory point within which
    unobserved cells keep only `teammate_weight` (``visibility``): the teammate saw about its
    sensing range around where it drove, and explores on near where it was last heard;
    > 0 and <= 20."""

    rate_offset: float = 0.0
    """Energy units added to a candidate's path energy in the ``visibility`` utility's
    gain / (energy + rate_offset); larger values favour far goals with large gains over near
    ones; >= 0 and <= 100."""

    goal_spacing: float = 1.0
    """Spacing in metres of the goals a frontier cluster offers under ``visibility`` (one per
    bucket of this size along the frontier; ``paper`` and ``nearest-frontier`` offer one goal
    per cluster); also the shortest lane run swept (`lanes`); > 0 and <= 20."""

    deep_goals: bool = True
    """``visibility``: also score goals inside unobserved space that the belief says are
    reachable (16 directions x path energies of 1 .. `deep_rings` sensing ranges), so a robot
    with a good map can plan a sweep through open unknown ground rather than only to
    frontiers."""

    deep_rings: int = 3
    """Rings of deep goals at path energies of 1 .. this many sensing ranges; 1 to 20."""

    lanes: bool = True
    """``visibility``: offer lane sweeps, a lawnmower's moves, beside the frontier and deep
    goals. The world is cut into parallel lanes along its longer side, as many as a swath of
    2 x the sensing radius needs to cover it (3 m apart for 1.5 m on 15 or 30 m, the first
    1.5 m from the edge), and every run of unobserved, reachable cells at least
    `goal_spacing` long on a lane's centre line offers two candidates: enter it at one end by
    the minimum-energy path, then drive the lane to the other end."""

    min_frontier_size: int = 5
    """Frontier clusters with fewer cells are dropped; 1 to 10000 cells."""

    max_candidates: int = 40
    """Frontier goals scored per planning cycle, cheapest path energy first (``paper``,
    ``visibility``); 1 to 1000."""

    replan_improvement: float = 0.3
    """A new goal replaces the held one only if its utility beats the held goal's by this
    fraction of the held utility's magnitude (dimensionless); 0 to 10."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check = _checker(self)
        if self.custom_weights is None:
            check_choice(n, "weight_preset", self.weight_preset, tuple(WEIGHT_PRESETS))
        else:
            w = tuple(self.custom_weights)
            if len(w) != 3 or not all(
                isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)
                for x in w
            ):
                raise ConfigError(
                    f"{n}.custom_weights = {self.custom_weights!r}; give three finite numbers "
                    "(alpha, beta, gamma)"
                )
        check("info_radius", 0.0, 10.0, lo_open=True)
        if self.sensor_range is not None:
            check("sensor_range", 0.0, 20.0, lo_open=True)
        check("view_step", 0.0, 5.0, lo_open=True)
        check("teammate_weight", 0.0, 1.0)
        check("teammate_radius", 0.0, 20.0, lo_open=True)
        check("rate_offset", 0.0, 100.0)
        check("goal_spacing", 0.0, 20.0, lo_open=True)
        check("deep_rings", 1, 20, integer=True)
        check("min_frontier_size", 1, 10000, integer=True)
        check("max_candidates", 1, 1000, integer=True)
        check("replan_improvement", 0.0, 10.0)

    @property
    def sensing_radius(self) -> float:
        """Return the visibility gain's sensing radius in metres (`sensor_range` or 1.5)."""
        return DEFAULT_SENSOR_RANGE if self.sensor_range is None else float(self.sensor_range)

    @property
    def weights(self) -> tuple[float, float, float]:
        """Return the signed Eq. 15 weights (alpha, beta, gamma) on (I, T_norm, D_norm)."""
        if self.custom_weights is not None:
            a, b, g = (float(x) for x in self.custom_weights)
            return a, b, g
        return WEIGHT_PRESETS[self.weight_preset]


@dataclass(frozen=True)
class TerritoryConfig:
    """How a team splits the world before any radio contact (read by ``visibility``)."""

    mode: TerritoryMode = "balanced"
    """``"balanced"``: every robot knows the team's start positions (the deployment plan, as a
    team is set down) and splits the world into territories of equal area, an additively
    weighted Voronoi diagram of the starts whose weights give every robot 1/N of the world
    (`planner.territory.balanced_weights`), so starts set down close together or at an edge
    do not leave one robot a sliver. ``"starts"``: the plain Voronoi diagram of the starts
    (each cell to the nearest start). ``"none"``: a robot knows of its teammates only through
    the trajectories it received. A robot weights the unobserved cells of its teammates'
    territories by `weight`, so robots that have not met yet do not sweep the same ground.
    Needs no radio; a robot alone, or one without the plan (the robot stack on the bridge),
    plans as with ``"none"``."""

    weight: float = 0.3
    """Weight kept by unobserved cells in a teammate's territory; in [0, 1]: 1 ignores
    territories, 0 never explores a teammate's."""

    def __post_init__(self) -> None:
        check_choice(type(self).__name__, "mode", self.mode, TERRITORY_MODES)
        _checker(self)("weight", 0.0, 1.0)


@dataclass(frozen=True)
class NavigationConfig:
    """Paths on the belief (A*), the elastic band, path tracking and the local guards; the
    same for every planner."""

    robot_radius: float = 0.3
    """Obstacle inflation radius in metres: the Jackal's half-width (0.215 m) plus margin for
    its corners (half-diagonal 0.335 m) while turning; 0 to 2. The world's edge is inflated by
    it too (cells whose centre is nearer to the edge are not entered)."""

    predicted_obstacles: PredictedObstacles = "block"
    """What an obstacle the predictor placed in unobserved space does. ``"block"``: it blocks
    paths (inflated like an observed one), occludes the visibility gain and is worth nothing
    to see. ``"occlude"``: it still occludes and is worth nothing, but paths may cross it, as
    NPE's cross all unobserved space, paying the climb onto its believed height (the image
    reads it as z_max); only observed obstacles block. For predictors whose obstacles are
    often wrong."""

    goal_tolerance: float = 0.3
    """Distance in metres within which a goal counts as reached; > 0 and <= 5."""

    max_speed: float = 1.0
    """Linear speed limit in m/s; > 0 and <= 2.0 (Jackal top speed)."""

    max_yaw_rate: float = 2.0
    """Yaw rate limit in rad/s; > 0 and <= 4.0."""

    yaw_gain: float = 2.0
    """Heading controller gain in 1/s: omega = yaw_gain * heading error, then clipped; > 0."""

    turn_in_place_angle: float = 1.0
    """Heading error in rad beyond which the robot stops and turns in place; 0 to pi."""

    slowdown_distance: float = 0.5
    """Clearance in metres ahead of the body below which speed falls linearly to 0; > 0."""

    band_spacing: float = 0.2
    """Distance in metres between elastic-band nodes; > 0 and <= 2."""

    band_horizon: float = 3.0
    """Length in metres of the global path the band covers ahead of the robot; >= 2 spacings."""

    band_tension: float = 0.4
    """Fraction of the way each interior node moves toward its neighbours' midpoint per
    iteration (dimensionless); > 0 and <= 1."""

    band_repulsion: float = 0.5
    """Metres a node moves per metre of intrusion into `band_influence` per iteration; 0 to 1."""

    band_influence: float = 0.6
    """Distance in metres within which obstacle points repel band nodes; > 0 and <= 5."""

    band_iterations: int = 20
    """Deformation iterations per band update; 0 to 1000."""

    lookahead: float = 0.5
    """Distance in metres from the robot of the band point the controller steers to; > 0."""

    lookahead_observed: float | None = 1.0
    """Distance in metres the controller steers to instead of `lookahead` when the straight
    line from the robot to that band point crosses only cells the robot has observed and that
    lie farther than `robot_radius` from every observed obstacle (the latest plan's map), and
    passes every point of the latest scan by more than `robot_radius`; elsewhere `lookahead`
    holds. The rule reads observations only, so it is the same for every predictor; None
    keeps `lookahead` everywhere. >= `lookahead` and <= 10."""

    stuck_timeout: float = 6.0
    """Seconds without 0.2 m of progress toward the held goal after which it is abandoned
    (and never chosen again) and the robot replans; > 0."""

    give_up_time: float | None = 30.0
    """Seconds a robot holding a goal may stay within 0.3 m of one spot before it gives up
    exploring for the rest of the trial (wedged against an obstacle, or abandoning goal
    after goal its belief calls reachable); None never gives up; > 0 and <= 10000."""

    teammate_body: float = 0.3
    """Radius in metres of the disc a LiDAR return from a teammate stands for in the local
    controller (elastic band and bumper lane). A teammate's beams hit only its LiDAR puck
    (0.06 m radius at beam height), not the 0.51 x 0.43 m body below the beams, so with 0 a
    robot's lane can be clear while its wheel climbs the teammate. With r > 0 each such
    return is replaced by points on a circle of radius r around it; 0 to 1. Needs the
    per-beam hit kind (the simulator's, or the bridge's scan intensities); a hardware scan
    without return classes has no teammate returns, as with 0."""

    stall_guard: bool = True
    """Back off straight for 0.5 s (ended early by a point just behind the body) when, for
    two control ticks in a row, the robot commanded at least 0.5 m/s forward and the body
    advanced less than 40 % of it, with a scan point within `robot_radius` + 0.1 m: the
    wheels are then pushing against an obstacle beside the bumper lane, and held there at
    full command a wheel climbs it and the robot rolls over. Needs a pose that follows the
    body (ground truth, GPS or visual odometry: the trial and the bridge pass one), not wheel
    odometry, which would report the commanded speed."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check = _checker(self)
        check("robot_radius", 0.0, 2.0)
        check_choice(n, "predicted_obstacles", self.predicted_obstacles, PREDICTED_OBSTACLES)
        check("goal_tolerance", 0.0, 5.0, lo_open=True)
        check("max_speed", 0.0, JACKAL_MAX_SPEED, lo_open=True)
        check("max_yaw_rate", 0.0, JACKAL_MAX_YAW_RATE, lo_open=True)
        check("yaw_gain", 0.0, 100.0, lo_open=True)
        check("turn_in_place_angle", 0.0, math.pi)
        check("slowdown_distance", 0.0, 10.0, lo_open=True)
        check("band_spacing", 0.0, 2.0, lo_open=True)
        check("band_horizon", 2.0 * self.band_spacing, 100.0)
        check("band_tension", 0.0, 1.0, lo_open=True)
        check("band_repulsion", 0.0, 1.0)
        check("band_influence", 0.0, 5.0, lo_open=True)
        check("band_iterations", 0, 1000, integer=True)
        check("lookahead", 0.0, 10.0, lo_open=True)
        if self.lookahead_observed is not None:
            check("lookahead_observed", self.lookahead, 10.0)
        check("stuck_timeout", 0.0, 1e4, lo_open=True)
        if self.give_up_time is not None:
            check("give_up_time", 0.0, 1e4, lo_open=True)
        check("teammate_body", 0.0, 1.0)


@dataclass(frozen=True)
class BeliefConfig:
    """How far the planner trusts a prediction: where a predictor with a confidence map is
    unsure, the belief falls back to NPE's assumption (the same for every planner)."""

    min_confidence: float = 0.0
    """Unobserved cells whose confidence is below this, in [0, 1], are believed as NPE
    believes every unobserved cell: free, flat ground at the mean observed terrain height
    (their predicted obstacle and height are dropped; their confidence is kept). 0 = use the
    prediction everywhere. Predictors without a confidence map are not gated."""

    def __post_init__(self) -> None:
        _checker(self)("min_confidence", 0.0, 1.0)


@dataclass(frozen=True)
class PlannerConfig:
    """Parameters of one robot's exploration planner: the Eq. 1 energy model, goal utility,
    territories and navigation."""

    distance_cost: float = 1.0
    """Energy per metre travelled, Eq. 1 ``w`` (energy units / m); > 0. Prices every path."""

    climb_cost: float = 2.0
    """Energy per metre climbed, Eq. 1 ``k`` (energy units / m); >= 0. Descending is free."""

    utility: UtilityConfig = UtilityConfig()
    """Which goals are offered and how they are scored."""

    territory: TerritoryConfig = TerritoryConfig()
    """How the team splits the world before radio contact."""

    navigation: NavigationConfig = NavigationConfig()
    """A*, elastic band, tracking and the local guards."""

    belief: BeliefConfig = BeliefConfig()
    """Where a prediction is trusted and where the belief falls back to NPE's assumption."""

    def __post_init__(self) -> None:
        check = _checker(self)
        check("distance_cost", 0.0, None, lo_open=True)
        check("climb_cost", 0.0, None)
