"""What a robot plans on: its `Belief` (predicted map, observations, confidence) and the
`CostField` of one Dijkstra run from the robot on it.

`belief_from` is the one place a belief is built from a predictor's output; the trial and
the robot stack on the bridge both call it.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any

import numpy as np

from planner.config import PlannerConfig
from testbed.core.grid import costs_from, disc_window, inflate_obstacles
from testbed.core.grid import path_to as _path_to
from testbed.core.maps import OBSTACLE_THRESHOLD, Z_MAX, GridMap, image_to_heights, npe_fill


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
    territory: bool ``[H, W]``, True on the cells of this robot's own territory
        (`planner.territory.territory_masks`), or None for no split; the visibility utility
        weights the other cells by `TerritoryConfig.weight`.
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
            return 1.0 - prob
        return (~self.obstacles).astype(np.float64)

    def uncertainty(self) -> np.ndarray:
        """Return float ``[H, W]`` in [0, 1]: 1 - confidence, or all ones without confidence."""
        if self.confidence is None:
            return np.ones(self.shape)
        return 1.0 - np.clip(np.asarray(self.confidence, dtype=np.float64), 0.0, 1.0)

    def gated(self, min_confidence: float) -> Belief:
        """Return this belief with NPE's assumption on the unobserved cells whose confidence is
        below `min_confidence`: the image holds the mean observed terrain value there (flat
        free ground; 0.3 with nothing observed) and the obstacle probability 0. The same belief
        when `min_confidence` is 0 or there is no confidence map."""
        if min_confidence <= 0.0 or self.confidence is None:
            return self
        observed = np.asarray(self.observed, dtype=bool)
        unsure = ~observed & (np.asarray(self.confidence) < min_confidence)
        if not unsure.any():
            return self
        image = np.asarray(self.image, dtype=np.float32)
        fill = npe_fill(image, observed)
        prob = self.obstacle_prob
        if prob is not None:
            prob = np.where(unsure, 0.0, prob).astype(np.asarray(prob).dtype)
        return replace(self, image=np.where(unsure, np.float32(fill), image), obstacle_prob=prob)

    def info_density(self) -> np.ndarray:
        """Return the Eq. 16 integrand ``[H, W]``: traversability x uncertainty, 0 if observed."""
        density = self.traversability() * self.uncertainty()
        density[np.asarray(self.observed, dtype=bool)] = 0.0
        return density


def belief_from(
    prediction: Any,
    row: int,
    grid: GridMap,
    observed: np.ndarray,
    trajectories: np.ndarray | None = None,
    territory: np.ndarray | None = None,
) -> Belief:
    """Return the `Belief` of robot `row` of a batched prediction on `grid`'s frame.

    `prediction` is a `predictor.base.Prediction` (read by attribute: ``image``,
    ``confidence``, ``obstacle_prob`` ``[B, H, W]`` and ``threshold``); `observed` ``[H, W]``
    is that robot's observed mask, `trajectories` ``[H, W]`` its received trajectory image and
    `territory` ``[H, W]`` its own territory (None for none).
    """
    confidence = prediction.confidence
    obstacle_prob = prediction.obstacle_prob
    return Belief(
        image=prediction.image[row],
        observed=observed,
        resolution=grid.resolution,
        origin=grid.origin,
        confidence=None if confidence is None else confidence[row],
        obstacle_prob=None if obstacle_prob is None else obstacle_prob[row],
        threshold=prediction.threshold,
        z_max=grid.z_max,
        trajectories=trajectories,
        territory=territory,
    )


@dataclass(frozen=True)
class CostField:
    """One Dijkstra run from the robot on the inflated belief.

    start: ``(row, col)`` of the robot.
    blocked: bool ``[H, W]`` cells the robot's centre may not enter.
    cost: float ``[H, W]`` Eq. 1 energy from the start, inf where unreachable or over the limit.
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


def blocked_cells(belief: Belief, start: tuple[int, int], config: PlannerConfig) -> np.ndarray:
    """Return bool ``[H, W]``: the cells the robot's centre may not enter from `start`.

    Believed obstacles (only observed ones under ``predicted_obstacles = "occlude"``) inflated
    by `robot_radius`, and a margin of that width along the world's edge; around the start
    only true obstacles block, so a robot inside the margin can leave it.
    """
    nav = config.navigation
    obstacles = belief.obstacles
    if nav.predicted_obstacles == "occlude":
        obstacles = obstacles & np.asarray(belief.observed, dtype=bool)
    blocked = inflate_obstacles(obstacles, nav.robot_radius / belief.resolution)
    rows, cols = belief.shape
    # The world's edge is fenced (and the map ends there): cells whose centre lies within
    # robot_radius of it block like an inflated obstacle, so a path never squeezes between
    # an obstacle and the edge where the body does not fit.
    m = max(0, math.ceil(nav.robot_radius / belief.resolution - 0.5 - 1e-9))
    if m:
        blocked[:m], blocked[-m:], blocked[:, :m], blocked[:, -m:] = True, True, True, True
    if 0 <= start[0] < rows and 0 <= start[1] < cols:
        # A robot inside the inflation margin (pushed there by the local band, or a wall seen
        # late) must still be able to leave it: around the start only true obstacles block.
        window, sub = disc_window(belief.shape, start, nav.robot_radius / belief.resolution)
        blocked[window][sub] = obstacles[window][sub]
        blocked[start] = False
    return blocked


def cost_field(
    belief: Belief,
    start_cell: tuple[int, int],
    config: PlannerConfig,
    limit: float | None = None,
) -> CostField:
    """Return the `CostField` of one Dijkstra run from `start_cell` on `blocked_cells`.

    The run stops at Eq. 1 energy `limit` (cells beyond it stay inf); None prices every
    reachable cell.
    """
    start = (int(start_cell[0]), int(start_cell[1]))
    blocked = blocked_cells(belief, start, config)
    cost, pred = costs_from(
        blocked,
        belief.heights,
        start,
        belief.resolution,
        config.distance_cost,
        config.climb_cost,
        limit=math.inf if limit is None else max(0.0, float(limit)),
    )
    return CostField(start, blocked, cost, pred)
