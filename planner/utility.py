"""Frontier utility of the paper's Eq. 15-17 on a robot's belief (predicted map + confidence).

For a frontier goal ``g`` reached by the minimum-energy path ``tau`` from the robot::

    I(g) = (1 / |A_dr|) * sum_{A_dr, unobserved} traversability * uncertainty      (Eq. 16)
    T(g) = sum_{cells of tau} m(x, y)          (heights in metres)                   (Eq. 17)
    D(g) = length of tau in metres
    U(g) = alpha * I + beta * T_norm + gamma * D_norm                                (Eq. 15)

``A_dr`` is the disc of radius ``d_r`` around ``g``; ``|A_dr|`` counts *all* its cells (as in
Eq. 16), so observed cells and cells beyond the map contribute zero rather than shrinking the
denominator: a goal whose surroundings are mostly known is worth less. Traversability is
``1 - obstacle`` of the predicted map (or ``1 - obstacle probability`` when the predictor gives
one), uncertainty is ``1 - confidence``, and 1 everywhere for predictors without a confidence
network (the paper's uniform uncertainty score).

Normalisation, so that one set of weights works on any map: with ``L = hypot(H, W)`` the map
diagonal in cells, ``T_norm = T / (z_max * L)`` and ``D_norm = D / (resolution * L)``. Both are
map-constant rescalings of Eq. 17 and of D (a path's sum of heights still grows with its
length, as in the paper), are independent of map size and resolution, and lie in [0, 1] for
any path no longer than the diagonal. I is already in [0, 1]. The signs come from the weights
(`PlannerConfig.weights`): reward I, penalise T and D.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property

import numpy as np
from scipy import ndimage

from planner.config import PlannerConfig
from planner.frontiers import Frontier, reachable_goal
from planner.visibility import SweepGain, viewpoints
from testbed.core.grid import (
    GridPath,
    costs_from,
    dilate_disc,
    disc_offsets_mask,
    disc_window,
    grid_path,
    inflate_obstacles,
)
from testbed.core.grid import path_to as _path_to
from testbed.core.maps import OBSTACLE_THRESHOLD, Z_MAX, GridMap, image_to_heights


@dataclass(frozen=True)
class Belief:
    """What one robot plans on: its predicted map image, what it observed, and confidence.

    image: predicted map image, float32 ``[H, W]`` in [0, 1] (observed cells hold observed
        values), encoded as in `testbed.core.maps.heights_to_image`.
    observed: bool ``[H, W]``, True where the robot has observed.
    resolution: cell edge in metres.
    origin: world ``(x, y)`` in metres of the grid's lower-left corner.
    confidence: float ``[H, W]`` in [0, 1] (1 = certain), or None for predictors without one.
    obstacle_prob: float ``[H, W]`` in [0, 1] obstacle probability, or None to use the image.
    threshold: image value above which a cell is an obstacle (the predictor's calibrated one).
    z_max: elevation range in metres the image is normalised by.
    trajectories: float ``[H, W]``, nonzero on cells of teammate trajectory points this robot
        received (the trajectory image), or None; the visibility utility discounts what lies
        within sensing range of them.
    territory: bool ``[H, W]``, True on the cells of this robot's own territory (nearer its
        start than any teammate's, `territory_mask`), or None for no split; the visibility
        utility weights the other cells by `PlannerConfig.territory_weight`.
    obstacle_reach: metres from the observed cells within which predicted obstacles count;
        farther predicted cells are free ground at the mean observed terrain height (NPE's
        fill) and their obstacle probability 0. None keeps every predicted obstacle
        (`PlannerConfig.predicted_reach`, applied by `with_reach`).
    """

    image: np.ndarray
    observed: np.ndarray
    resolution: float
    origin: tuple[float, float] = (0.0, 0.0)
    confidence: np.ndarray | None = None
    obstacle_prob: np.ndarray | None = None
    threshold: float = OBSTACLE_THRESHOLD
    z_max: float = Z_MAX
    trajectories: np.ndarray | None = None
    territory: np.ndarray | None = None
    obstacle_reach: float | None = None

    def __post_init__(self) -> None:
        shape = np.shape(self.image)
        if len(shape) != 2:
            raise ValueError(f"Belief.image must be 2-D, got shape {shape}")
        for name in ("observed", "confidence", "obstacle_prob", "trajectories", "territory"):
            value = getattr(self, name)
            if value is not None and np.shape(value) != shape:
                raise ValueError(f"Belief.{name} shape {np.shape(value)} != image shape {shape}")
        if not self.resolution > 0:
            raise ValueError(f"Belief.resolution must be > 0 m, got {self.resolution}")
        if not 0.0 < self.threshold <= 1.0:
            raise ValueError(f"Belief.threshold must be in (0, 1], got {self.threshold}")
        if not self.z_max > 0:
            raise ValueError(f"Belief.z_max must be > 0 m, got {self.z_max}")
        if self.obstacle_reach is not None and not self.obstacle_reach >= 0:
            raise ValueError(f"Belief.obstacle_reach must be >= 0 m, got {self.obstacle_reach}")

    def with_reach(self, reach: float | None) -> Belief:
        """Return this belief with predicted obstacles kept only within `reach` metres of
        the observed cells (itself when `reach` is None or already applied)."""
        if reach is None or self.obstacle_reach == reach:
            return self
        return replace(self, obstacle_reach=float(reach))

    @cached_property
    def _beyond_reach(self) -> np.ndarray | None:
        """Return bool ``[H, W]``: unobserved cells farther than `obstacle_reach` from every
        observed cell (None without a reach, or with nothing observed)."""
        if self.obstacle_reach is None:
            return None
        observed = np.asarray(self.observed, dtype=bool)
        if not observed.any():
            return None
        dist = ndimage.distance_transform_edt(~observed) * self.resolution
        return dist > self.obstacle_reach

    @property
    def shape(self) -> tuple[int, int]:
        """Return ``(rows, cols)``."""
        rows, cols = np.shape(self.image)
        return rows, cols

    @cached_property
    def _decoded(self) -> tuple[np.ndarray, np.ndarray]:
        """Return ``(heights in m, obstacle mask)`` decoded once from the image.

        Predicted cells are obstacles above the predictor's `threshold`; observed cells hold
        measured values (terrain at most `TERRAIN_SCALE`, obstacles 1.0) and are decided by
        the ground-truth rule, because a calibrated threshold may lie below the highest
        terrain (0.40 for 4cnet-paper, 0.55 for 4cnet) and would wall off observed hilltops.
        """
        heights, predicted = image_to_heights(self.image, self.threshold, self.z_max)
        measured = image_to_heights(self.image, OBSTACLE_THRESHOLD, self.z_max)
        observed = np.asarray(self.observed, dtype=bool)
        obstacles = np.where(observed, measured[1], predicted)
        heights = np.where(observed, measured[0], heights).astype(np.float32)
        far = self._beyond_reach
        if far is not None:
            dropped = far & obstacles
            if dropped.any():
                ground = observed & ~measured[1]
                fill = float(measured[0][ground].mean()) if ground.any() else 0.0
                heights = np.where(dropped, np.float32(fill), heights).astype(np.float32)
                obstacles = obstacles & ~dropped
        return heights, obstacles

    @property
    def heights(self) -> np.ndarray:
        """Return float32 ``[H, W]`` terrain heights in metres (obstacles read as z_max)."""
        return self._decoded[0]

    @property
    def obstacles(self) -> np.ndarray:
        """Return the bool ``[H, W]`` obstacle mask (image above `threshold`)."""
        return self._decoded[1]

    @cached_property
    def grid(self) -> GridMap:
        """Return the belief as a `GridMap` (for frame conversions)."""
        return GridMap(self.heights, self.obstacles, self.resolution, self.origin, self.z_max)

    def traversability(self) -> np.ndarray:
        """Return float ``[H, W]`` in [0, 1]: 1 - obstacle probability, or 1 - obstacle mask."""
        if self.obstacle_prob is not None:
            prob = np.clip(np.asarray(self.obstacle_prob, dtype=np.float64), 0.0, 1.0)
            if self._beyond_reach is not None:
                prob = np.where(self._beyond_reach, 0.0, prob)
            return 1.0 - prob
        return (~self.obstacles).astype(np.float64)

    def uncertainty(self) -> np.ndarray:
        """Return float ``[H, W]`` in [0, 1]: 1 - confidence, or all ones without confidence."""
        if self.confidence is None:
            return np.ones(self.shape)
        return 1.0 - np.clip(np.asarray(self.confidence, dtype=np.float64), 0.0, 1.0)

    def info_density(self) -> np.ndarray:
        """Return the Eq. 16 integrand ``[H, W]``: traversability x uncertainty, 0 if observed."""
        density = self.traversability() * self.uncertainty()
        density[np.asarray(self.observed, dtype=bool)] = 0.0
        return density


@dataclass(frozen=True)
class CostField:
    """One Dijkstra run from the robot on the inflated belief.

    start: ``(row, col)`` of the robot.
    blocked: bool ``[H, W]`` cells the robot's centre may not enter.
    cost: float ``[H, W]`` Eq. 1 energy from the start, inf where unreachable or over budget.
    pred: int ``[H, W]`` predecessor grid of `testbed.core.grid.costs_from`.
    """

    start: tuple[int, int]
    blocked: np.ndarray
    cost: np.ndarray
    pred: np.ndarray

    def path_to(self, goal: tuple[int, int]) -> np.ndarray | None:
        """Return int ``[N, 2]`` cells start..goal, or None if the goal is unreached."""
        return _path_to(self.pred, goal, self._pred_list)

    @cached_property
    def _pred_list(self) -> list[int]:
        """`pred` as a flat Python list, made on the first path walked (see `path_to`)."""
        return self.pred.ravel().tolist()


@dataclass(frozen=True)
class Candidate:
    """A frontier goal with its Eq. 15-17 terms.

    goal: ``(row, col)`` of the goal cell.
    info: I of Eq. 16, in [0, 1].
    traversability: T of Eq. 17, sum of path-cell heights in metres.
    distance: D, path length in metres.
    t_norm, d_norm: the normalised T and D the utility uses (see module docstring).
    cost: Eq. 1 energy of the path (energy units, same as the budget).
    utility: U of Eq. 15.
    path: the minimum-energy grid path from the robot to `goal`.
    frontier_size: cells in the goal's frontier cluster (0 when not from a cluster).
    lane: ``(axis, index)`` of the lane a lane sweep drives (`PlannerConfig.lanes`;
        `lane_cells`), or None for a goal reached by the minimum-energy path.
    via: ``(row, col)`` where a lane sweep's path enters its lane (None without a lane).

    With the visibility utility, `info` is the gain in m^2 (weighted cells seen along the
    affordable part of the path and at the goal) and `utility` is info / (energy + offset).
    """

    goal: tuple[int, int]
    info: float
    traversability: float
    distance: float
    t_norm: float
    d_norm: float
    cost: float
    utility: float
    path: GridPath
    frontier_size: int = 0
    lane: tuple[int, int] | None = None
    via: tuple[int, int] | None = None


def cost_field(
    belief: Belief,
    start_cell: tuple[int, int],
    config: PlannerConfig,
    energy_left: float | None = None,
) -> CostField:
    """Return the `CostField` of one Dijkstra run from `start_cell`.

    Under the paper utility the run is pruned at `energy_left` (goals beyond it are never
    candidates); the visibility utility prices every reachable cell, since a goal beyond the
    budget still pays for the part of its path the budget covers.
    """
    start = (int(start_cell[0]), int(start_cell[1]))
    obstacles = belief.obstacles
    if config.predicted_obstacles == "occlude":
        obstacles = obstacles & np.asarray(belief.observed, dtype=bool)
    blocked = inflate_obstacles(obstacles, config.robot_radius / belief.resolution)
    rows, cols = belief.shape
    # The world's edge is fenced (and the map ends there): cells whose centre lies within
    # robot_radius of it block like an inflated obstacle, so a path never squeezes between
    # an obstacle and the edge where the body does not fit.
    m = max(0, math.ceil(config.robot_radius / belief.resolution - 0.5 - 1e-9))
    if m:
        blocked[:m], blocked[-m:], blocked[:, :m], blocked[:, -m:] = True, True, True, True
    if 0 <= start[0] < rows and 0 <= start[1] < cols:
        # A robot inside the inflation margin (pushed there by the local band, or a wall seen
        # late) must still be able to leave it: around the start only true obstacles block.
        window, sub = disc_window(belief.shape, start, config.robot_radius / belief.resolution)
        blocked[window][sub] = obstacles[window][sub]
        blocked[start] = False
    pruned = energy_left is not None and config.utility != "visibility"
    limit = max(0.0, float(energy_left)) if pruned else math.inf
    cost, pred = costs_from(
        blocked,
        belief.heights,
        start,
        belief.resolution,
        config.distance_cost,
        config.climb_cost,
        limit=limit,
    )
    return CostField(start, blocked, cost, pred)


def information_gain(density: np.ndarray, goal: tuple[int, int], radius_cells: float) -> float:
    """Return I of Eq. 16 (in [0, 1]): `density` summed over the disc at `goal` / disc cells."""
    window, sub = disc_window(density.shape, goal, radius_cells)
    area = int(disc_offsets_mask(radius_cells).sum())  # |A_dr|: the whole disc, in-map or not
    return float(density[window][sub].sum() / area)


def sweep_gain(
    belief: Belief, config: PlannerConfig, energy_left: float | None = None
) -> SweepGain:
    """Return the `SweepGain` of `belief`: weights, occluders and the sensing radius.

    Weight of a cell = Eq. 16's integrand (unobserved x traversability x uncertainty), times
    `teammate_weight` within `teammate_radius` of a received teammate trajectory point, times
    the territory weight (`foreign_weight`) outside the robot's own territory.
    """
    radius = config.sensing_radius / belief.resolution
    weights = belief.info_density()
    if belief.trajectories is not None and config.teammate_weight < 1.0:
        points = np.asarray(belief.trajectories) > 0
        if points.any():
            reach = config.teammate_radius / belief.resolution
            covered = dilate_disc(points, reach)
            weights[covered] *= config.teammate_weight
    if config.sliver_weight > 0:
        weights *= 1.0 + config.sliver_weight * enclosure(belief, config.sensing_radius)
    if belief.territory is not None and config.territory != "none":
        own = np.asarray(belief.territory, dtype=bool)
        weights[~own] *= foreign_weight(weights, own, belief.resolution, config, energy_left)
    sweep = SweepGain(weights, belief.obstacles, radius, belief.resolution**2)
    if config.potential_weight > 0:
        sweep.potential = potential_map(
            weights, config.potential_radius / belief.resolution, belief.resolution**2
        )
    return sweep


def enclosure(belief: Belief, half_side_m: float) -> np.ndarray:
    """Return float ``[H, W]`` in [0, 1]: the share of known cells (observed or believed
    obstacle; cells beyond the map count as known) in the square of half-side `half_side_m`
    around each cell."""
    size = 2 * int(round(half_side_m / belief.resolution)) + 1
    known = (np.asarray(belief.observed, dtype=bool) | belief.obstacles).astype(np.float64)
    return np.clip(ndimage.uniform_filter(known, size=size, mode="constant", cval=1.0), 0, 1)


def foreign_weight(
    weights: np.ndarray,
    own: np.ndarray,
    resolution: float,
    config: PlannerConfig,
    energy_left: float | None = None,
) -> float:
    """Return the weight of unobserved cells in teammates' territories.

    ``territory = "starts"``: `territory_weight`. ``"budget"``: `territory_weight` while the
    robot's own territory holds at least what its remaining energy can sweep, ``need =
    energy_left / distance_cost * 2 * sensing_radius`` m^2 (its `weights` summed over `own`,
    times the cell area); below that it rises linearly to 1 as the own value falls to 0.
    Without an energy budget (`energy_left` None) the robot could sweep everything: 1.
    """
    base = float(config.territory_weight)
    if config.territory != "budget":
        return base
    if energy_left is None:
        return 1.0
    need = max(0.0, float(energy_left)) / config.distance_cost * 2.0 * config.sensing_radius
    if need <= 0.0:
        return base
    have = float(np.asarray(weights, dtype=np.float64)[own].sum()) * resolution**2
    shortfall = max(0.0, 1.0 - have / need)
    return base + (1.0 - base) * shortfall


def potential_map(weights: np.ndarray, half_side_cells: float, cell_area: float) -> np.ndarray:
    """Return float ``[H, W]``: the summed `weights` (times `cell_area`, m^2) in the square of
    half-side `half_side_cells` around each cell, cells beyond the map counting zero."""
    size = 2 * int(round(half_side_cells)) + 1
    w = np.asarray(weights, dtype=np.float64)
    box = ndimage.uniform_filter(w, size=size, mode="constant", cval=0.0)
    return box * (size * size) * cell_area


_BALANCE_ITERATIONS = 200  # weight updates of a balanced split
_BALANCE_TOLERANCE = 0.01  # largest share of the grid a balanced territory may be off by


def territory_mask(
    grid: GridMap, starts_xy: np.ndarray, own: int, balanced: bool = False
) -> np.ndarray:
    """Return bool ``[H, W]`` of `grid`: cells whose centre is nearer start `own` than any
    other start (``balanced``: less its weight, `balanced_weights`, so shares are equal).

    `starts_xy` is ``[N, 2]`` world positions in metres (the team's start positions); ties go
    to the lower index, so the N masks of a team partition the grid. With one start the whole
    grid is the robot's.
    """
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    if not 0 <= own < starts.shape[0]:
        raise ValueError(f"territory_mask: own = {own} is not an index of {starts.shape[0]} starts")
    return territory_masks(grid, starts, balanced)[own]


def territory_masks(
    grid: GridMap, starts_xy: np.ndarray, balanced: bool = False
) -> list[np.ndarray]:
    """Return every start's `territory_mask`, the split computed once for the whole team."""
    starts = np.asarray(starts_xy, dtype=np.float64).reshape(-1, 2)
    d2 = _start_distances(grid, starts)
    if balanced:
        d = np.sqrt(d2)
        owner = np.argmin(d - balanced_weights(d)[:, None, None], axis=0)
    else:
        owner = np.argmin(d2, axis=0)
    return [owner == i for i in range(starts.shape[0])]


def _start_distances(grid: GridMap, starts: np.ndarray) -> np.ndarray:
    """Return float ``[N, H, W]``: squared metres from every cell centre to every start."""
    centres = grid.cell_to_world(np.stack(np.indices(grid.shape), axis=-1))
    return ((centres[None] - starts[:, None, None, :]) ** 2).sum(axis=-1)


def balanced_weights(d: np.ndarray) -> np.ndarray:
    """Return additive weights ``[N]`` (m) that split the grid into N equal shares.

    `d` ``[N, H, W]`` holds each cell's distance to each start in metres. Cell -> argmin over
    starts of ``d - weight`` (an additively weighted Voronoi diagram, whose border between
    two starts moves by half of their weights' difference, however close the starts are):
    with all weights 0 that is the nearest start. Starts set down close together or against
    an edge give some robots a small cell; raising a small cell's weight pushes its border
    outwards until every cell holds 1/N of the grid (to `_BALANCE_TOLERANCE`), by steps that
    grow while the misassigned cells shrink and halve when they do not. Deterministic: the
    same starts give the same split on every robot, so a team needs no radio to agree on it.
    """
    n = d.shape[0]
    weights = np.zeros(n)
    if n < 2:
        return weights
    flat = d.reshape(n, -1)
    total = flat.shape[1]
    target = total / n

    def shares(w: np.ndarray) -> np.ndarray:
        return np.bincount(np.argmin(flat - w[:, None], axis=0), minlength=n)

    share = shares(weights)
    miss = np.abs(share - target).sum()  # cells on the wrong side of a balanced split
    step = float(np.median(flat))  # m per share's worth of imbalance; halved on overshoot
    for _ in range(_BALANCE_ITERATIONS):
        if np.abs(share - target).max() <= _BALANCE_TOLERANCE * total or step < 1e-9:
            break
        trial = weights + step * (target - share) / target
        trial -= trial.mean()
        trial_share = shares(trial)
        trial_miss = np.abs(trial_share - target).sum()
        if trial_miss < miss:
            weights, share, miss = trial, trial_share, trial_miss
            step *= 1.2
        else:
            step *= 0.5
    return weights


def evaluate_goal(
    belief: Belief,
    field: CostField,
    goal: tuple[int, int],
    config: PlannerConfig,
    frontier_size: int = 0,
    density: np.ndarray | None = None,
    sweep: SweepGain | None = None,
    energy_left: float | None = None,
    bar: float = -math.inf,
) -> Candidate | None:
    """Return the `Candidate` for `goal` on `field`, or None if unreachable within the field.

    `config.utility` picks the score: Eq. 15-17 (``paper``; `density` is Eq. 16's integrand,
    computed when None) or gain per energy (``visibility``; `sweep` computed when None, gain
    counted along the part of the path `energy_left` pays for). Under ``visibility`` a goal
    whose utility provably falls below `bar` is not ray-cast and gives None.
    """
    goal = (int(goal[0]), int(goal[1]))
    cells = field.path_to(goal)
    if cells is None:
        return None
    path = grid_path(
        cells, belief.heights, belief.resolution, config.distance_cost, config.climb_cost
    )
    trav, t_norm, d_norm = _path_terms(belief, cells, path)
    if config.utility == "visibility":
        if sweep is None:
            sweep = sweep_gain(belief, config, energy_left)
        spent = field.cost[cells[:, 0], cells[:, 1]]
        scored = _sweep_score(belief, cells, spent, path, goal, config, sweep, energy_left, bar)
        if scored is None:
            return None
        info, utility = scored
    else:
        if density is None:
            density = belief.info_density()
        info = information_gain(density, goal, config.info_radius / belief.resolution)
        alpha, beta, gamma = config.weights
        utility = alpha * info + beta * t_norm + gamma * d_norm
    return Candidate(
        goal, info, trav, path.length_m, t_norm, d_norm, path.cost, utility, path, frontier_size
    )


def _path_terms(belief: Belief, cells: np.ndarray, path: GridPath) -> tuple[float, float, float]:
    """Return Eq. 17's ``(T in m, T_norm, D_norm)`` of the path through `cells`."""
    diagonal = math.hypot(*belief.shape)
    trav = float(belief.heights[cells[:, 0], cells[:, 1]].astype(np.float64).sum())
    return trav, trav / (belief.z_max * diagonal), path.length_m / (belief.resolution * diagonal)


def _sweep_score(
    belief: Belief,
    cells: np.ndarray,
    spent: np.ndarray,
    path: GridPath,
    goal: tuple[int, int],
    config: PlannerConfig,
    sweep: SweepGain,
    energy_left: float | None,
    bar: float = -math.inf,
) -> tuple[float, float] | None:
    """Return ``(gain in m^2, gain / (energy + rate_offset))`` of driving `cells`, or None
    when even `SweepGain.upper_bound` of the gain gives a utility below `bar` (no ray cast).

    `spent` ``[N]`` is the energy from the start to each cell of the path; only the cells the
    budget `energy_left` pays for are seen.
    """
    budget = math.inf if energy_left is None else float(energy_left)
    paid = cells[spent <= budget]
    if paid.shape[0] == 0:
        paid = cells[:1]
    views = viewpoints(paid, config.view_step / belief.resolution)
    denominator = min(path.cost, budget) + config.rate_offset + 1e-9
    if bar > -math.inf and sweep.potential is None:
        if sweep.upper_bound(views) / denominator < bar:
            return None
    info = sweep.gain(views)
    value = info
    if sweep.potential is not None and paid.shape[0] == cells.shape[0]:
        value += config.potential_weight * float(sweep.potential[goal])
    return info, value / denominator


def lane_axis(shape: tuple[int, int]) -> int:
    """Return the axis lanes run along for a grid of `shape`: 0 (rows, along x) when the
    grid is at least as wide as it is tall, else 1 (columns, along y)."""
    rows, cols = shape
    return 0 if cols >= rows else 1


def lane_indices(shape: tuple[int, int], resolution: float, sensing_radius: float) -> np.ndarray:
    """Return the row (axis 0) or column (axis 1) indices of the lanes' centre lines.

    The grid's extent across the lanes is cut into ``n = ceil(extent / (2 s))`` equal strips,
    ``s`` the sensing radius, and each lane runs along the middle of one: on 15 or 30 m with
    s = 1.5 m the lanes are 3 m apart, the first 1.5 m from the edge.
    """
    axis = lane_axis(shape)
    across = shape[axis]
    extent = across * resolution
    n = max(1, math.ceil(extent / (2.0 * sensing_radius) - 1e-9))
    centres = (np.arange(n) + 0.5) * extent / n
    return np.clip(np.floor(centres / resolution).astype(np.int64), 0, across - 1)


def lane_cells(shape: tuple[int, int], axis: int, index: int) -> np.ndarray:
    """Return int ``[L, 2]`` cells of lane `index` along `axis`, in increasing order."""
    rows, cols = shape
    if axis == 0:
        return np.stack([np.full(cols, index), np.arange(cols)], axis=1)
    return np.stack([np.arange(rows), np.full(rows, index)], axis=1)


def lane_runs(
    belief: Belief, field: CostField, allowed: np.ndarray, config: PlannerConfig
) -> list[tuple[int, int, int, int]]:
    """Return lane sweeps ``(axis, index, entry, end)``: for every run of unobserved,
    allowed, unblocked cells at least `goal_spacing` long on a lane's centre line, one
    sweep from each end to the other (`entry` and `end` are positions along the lane)."""
    axis = lane_axis(belief.shape)
    observed = np.asarray(belief.observed, dtype=bool)
    usable = allowed & ~observed & ~field.blocked & np.isfinite(field.cost)
    shortest = max(2, int(round(config.goal_spacing / belief.resolution)))
    sweeps = []
    for index in lane_indices(belief.shape, belief.resolution, config.sensing_radius):
        line = usable[index] if axis == 0 else usable[:, index]
        edges = np.diff(np.concatenate([[0], line.astype(np.int8), [0]]))
        starts, ends = np.flatnonzero(edges == 1), np.flatnonzero(edges == -1) - 1
        for a, b in zip(starts.tolist(), ends.tolist(), strict=True):
            if b - a + 1 >= shortest:
                sweeps += [(axis, int(index), a, b), (axis, int(index), b, a)]
    return sweeps


def evaluate_lane(
    belief: Belief,
    field: CostField,
    lane: tuple[int, int],
    entry: int,
    end: int,
    config: PlannerConfig,
    sweep: SweepGain | None = None,
    energy_left: float | None = None,
    bar: float = -math.inf,
) -> Candidate | None:
    """Return the `Candidate` of sweeping lane `lane` ``(axis, index)`` from position `entry`
    to `end`, or None when its entry is unreachable (or its utility provably falls below
    `bar`, as in `evaluate_goal`).

    The path is the minimum-energy path to the entry cell, then the lane's cells to `end`,
    cut before the first blocked or unreachable one. A robot already beside the run (within
    the sensing radius of the centre line, between entry and end) enters the lane abreast of
    where it stands, so a held sweep is not driven back to its entry. Visibility utility only.
    """
    axis, index = lane
    line = lane_cells(belief.shape, axis, index)
    along = 1 - axis
    start = field.start
    near = max(1, int(round(config.sensing_radius / belief.resolution)))
    lo, hi = min(entry, end), max(entry, end)
    if abs(start[axis] - index) <= near and lo <= start[along] <= hi:
        entry = int(start[along])
    step = 1 if end >= entry else -1
    seg = line[entry : end + step : step] if end + step >= 0 else line[entry::step]
    ok = ~field.blocked[seg[:, 0], seg[:, 1]] & np.isfinite(field.cost[seg[:, 0], seg[:, 1]])
    bad = np.flatnonzero(~ok)
    if bad.size:
        seg = seg[: bad[0]]
    if seg.shape[0] < 2:
        return None
    head = field.path_to((int(seg[0, 0]), int(seg[0, 1])))
    if head is None:
        return None
    cells = np.concatenate([head, seg[1:]])
    path = grid_path(
        cells, belief.heights, belief.resolution, config.distance_cost, config.climb_cost
    )
    h = belief.heights[seg[:, 0], seg[:, 1]].astype(np.float64)
    steps = config.distance_cost * belief.resolution + config.climb_cost * np.maximum(
        0.0, np.diff(h)
    )
    spent = np.concatenate(
        [
            field.cost[head[:, 0], head[:, 1]],
            float(field.cost[tuple(seg[0])]) + np.cumsum(steps),
        ]
    )
    if sweep is None:
        sweep = sweep_gain(belief, config, energy_left)
    goal = (int(seg[-1, 0]), int(seg[-1, 1]))
    scored = _sweep_score(belief, cells, spent, path, goal, config, sweep, energy_left, bar)
    if scored is None:
        return None
    info, utility = scored
    trav, t_norm, d_norm = _path_terms(belief, cells, path)
    return Candidate(
        goal,
        info,
        trav,
        path.length_m,
        t_norm,
        d_norm,
        path.cost,
        utility,
        path,
        0,
        lane=(int(axis), int(index)),
        via=(int(seg[0, 0]), int(seg[0, 1])),
    )


def evaluate_frontiers(
    belief: Belief,
    frontiers: list[Frontier],
    start_cell: tuple[int, int],
    config: PlannerConfig,
    energy_left: float | None = None,
    field: CostField | None = None,
    skip_near: np.ndarray | None = None,
    sweep: SweepGain | None = None,
    best_only: bool = False,
) -> list[Candidate]:
    """Return reachable, affordable frontier candidates sorted by utility, best first.

    One Dijkstra run (`field`, computed here when None) prices every frontier. Each frontier's
    goal is its member cell nearest the centroid among those reachable within `energy_left`
    (energy units) and farther than `goal_tolerance` from every world point of `skip_near`
    ``[K, 2]`` (metres); frontiers with no such member are skipped. Of the rest, the
    `max_candidates` cheapest in path energy (larger cluster first on ties) are scored.
    With the visibility utility a goal beyond the budget stays a candidate: the robot spends
    what is left on the way, and only the part of the path it pays for counts.

    `best_only` (visibility utility): a candidate whose gain bound (`SweepGain.upper_bound`)
    cannot beat the best one scored before it is dropped without ray casting. The first
    candidate returned is the same as without it (the policy uses only that one); the rest
    of the list is a subset.
    """
    sweeping = config.utility == "visibility"
    if field is None:
        field = cost_field(belief, start_cell, config, energy_left)
    budget = math.inf if energy_left is None else float(energy_left)
    allowed = np.isfinite(field.cost)
    if not sweeping:
        allowed &= field.cost <= budget
    if skip_near is not None:
        allowed &= ~_near_mask(belief, skip_near, config.goal_tolerance)
    options = []
    for frontier in frontiers:
        goals = (
            spread_goals(frontier, allowed, config.goal_spacing / belief.resolution)
            if sweeping
            else [reachable_goal(frontier, allowed)]
        )
        for goal in goals:
            if goal is not None:
                options.append((float(field.cost[goal]), -frontier.size, goal, frontier.size))
    options.sort()
    density = None if sweeping else belief.info_density()
    if sweeping and sweep is None:
        sweep = sweep_gain(belief, config, energy_left)
    chosen = options[: config.max_candidates]
    if sweeping and config.deep_goals:
        chosen += [(0.0, 0, g, 0) for g in deep_goals(belief, field, allowed, config)]
    pruning = sweeping and best_only
    bar = -math.inf  # a later candidate must beat the best so far to come first
    candidates = []
    for _, _, goal, size in chosen:
        candidate = evaluate_goal(
            belief, field, goal, config, size, density, sweep, energy_left, bar
        )
        if candidate is None:
            continue
        if sweeping and candidate.info > 0 or not sweeping and candidate.cost <= budget:
            candidates.append(candidate)
            if pruning:
                bar = max(bar, candidate.utility)
    if sweeping and config.lanes != "off":
        lanes = []
        if config.lanes == "first":
            bar = -math.inf  # lane sweeps compete only among themselves
        for axis, index, entry, end in lane_runs(belief, field, allowed, config):
            candidate = evaluate_lane(
                belief, field, (axis, index), entry, end, config, sweep, energy_left, bar
            )
            if candidate is not None and candidate.info > 0:
                lanes.append(candidate)
                if pruning:
                    bar = max(bar, candidate.utility)
        if config.lanes == "first" and lanes:
            candidates = lanes
        else:
            candidates += lanes
    candidates.sort(key=lambda c: -c.utility)
    return candidates


def deep_goals(
    belief: Belief, field: CostField, allowed: np.ndarray, config: PlannerConfig
) -> list[tuple[int, int]]:
    """Return goals in unobserved space the belief says are reachable: one per sector x ring.

    Around the robot, 16 sectors times rings at path energies of 1 .. `deep_rings` sensing
    ranges: in each, the allowed unobserved cell whose path energy is nearest the ring's. A
    robot whose belief is right (a good prediction) can so plan a sweep through open unknown
    ground; a wrong belief sends it into walls it has not seen.
    """
    cost = field.cost
    cand = allowed & ~np.asarray(belief.observed, dtype=bool) & ~field.blocked
    rings = config.sensing_radius * np.arange(1, config.deep_rings + 1)
    cand &= cost <= rings[-1] * 1.25
    rr, cc = np.nonzero(cand)
    if rr.size == 0:
        return []
    sectors = 16
    ang = np.arctan2(rr - field.start[0], cc - field.start[1])
    sector = ((ang + np.pi) / (2 * np.pi) * sectors).astype(np.int64) % sectors
    c = cost[rr, cc]
    goals = set()
    for ring in rings:
        gap = np.abs(c - ring)
        ok = gap <= 0.25 * ring
        if not ok.any():
            continue
        idx = np.flatnonzero(ok)
        # Per sector, the cell nearest the ring (lexsort: sector, then gap).
        order = idx[np.lexsort((gap[idx], sector[idx]))]
        first = np.unique(sector[order], return_index=True)[1]
        goals.update((int(rr[k]), int(cc[k])) for k in order[first])
    return sorted(goals)


def spread_goals(
    frontier: Frontier, allowed: np.ndarray, spacing_cells: float
) -> list[tuple[int, int]]:
    """Return reachable member cells of `frontier` about `spacing_cells` apart (at least one).

    Members are bucketed on a square grid of `spacing_cells`; each bucket offers the allowed
    member nearest its bucket's mean, so a long frontier offers goals along its length.
    """
    cells = frontier.cells[allowed[frontier.cells[:, 0], frontier.cells[:, 1]]]
    if cells.shape[0] == 0:
        return []
    k = max(1.0, float(spacing_cells))
    keys = np.floor(cells / k).astype(np.int64)
    _, inverse = np.unique(keys, axis=0, return_inverse=True)
    inverse = inverse.reshape(-1)
    goals = []
    for b in range(int(inverse.max()) + 1):
        members = cells[inverse == b]
        centre = members.mean(axis=0)
        best = members[int(np.argmin(((members - centre) ** 2).sum(axis=1)))]
        goals.append((int(best[0]), int(best[1])))
    return sorted(goals)


def _near_mask(belief: Belief, points_xy: np.ndarray, radius: float) -> np.ndarray:
    """Return a bool ``[H, W]`` mask of cells whose centre is within `radius` m of a point."""
    rows, cols = belief.shape
    mask = np.zeros((rows, cols), dtype=bool)
    points = np.asarray(points_xy, dtype=np.float64).reshape(-1, 2)
    if points.size == 0:
        return mask
    reach = int(math.ceil(radius / belief.resolution)) + 1
    for xy, rc in zip(points, belief.grid.world_to_cell(points), strict=True):
        r0, c0 = max(0, rc[0] - reach), max(0, rc[1] - reach)
        r1, c1 = min(rows, rc[0] + reach + 1), min(cols, rc[1] + reach + 1)
        if r0 >= r1 or c0 >= c1:
            continue
        rr, cc = np.mgrid[r0:r1, c0:c1]
        centres = belief.grid.cell_to_world(np.stack([rr, cc], axis=-1))
        mask[r0:r1, c0:c1] |= np.hypot(*(centres - xy).transpose(2, 0, 1)) <= radius
    return mask
