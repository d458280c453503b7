"""One terrain's samples of the map-trajectory dataset D_MT (paper Section V).

Each sample pairs a ground-truth map with

- the trajectories of 2-6 other robots (or none): each robot drives an energy-optimal A*
  path (`testbed.core.grid`) between a random feasible start and goal; the paper aggregates all
  robots into one trajectory, so the union of their path cells is the trajectory, and for
  each CSP q every position survives one Bernoulli(q) event (`testbed.world.comms.thin`, Eq. 4)
  before rasterising into one binary image per q;
- an observed mask shaped like an exploring robot's view: the robot drives A* legs from a
  random start to successive goals (the nearest of a few random unobserved reachable cells,
  a stand-in for frontier choice) and takes a line-of-sight LiDAR disc at every path cell
  (`predictor.data.visibility`) until the observed share reaches a target drawn uniformly
  in ``[coverage_min, coverage_max]``, stopping mid-leg.

All masks are exploration-shaped: the paper masks "random regions" for D_PM, but a deployed
predictor only ever sees the union of LiDAR discs along a path, so the dataset trains on that
shape (random-rectangle masks are deliberately not generated).

Cells are chosen in the largest 4-connected free region after inflating obstacles by the
robot radius. With A*'s no-corner-cutting rule, 4-connectivity is exactly A* reachability,
so every goal drawn there has a path.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from predictor.data.families import family_terrain
from predictor.data.presets import DataPreset
from predictor.data.visibility import BeamTable, beam_table, observe_along
from testbed.core.grid import astar, inflate_obstacles
from testbed.world.comms import thin
from testbed.world.terrain import Terrain

MAX_LEGS = 1000  # A* legs an exploring robot may drive before giving up on its target
GOAL_CANDIDATES = 8  # random unobserved cells of which the nearest becomes the next goal


@dataclass(frozen=True)
class MapContext:
    """What every sample on one terrain shares."""

    terrain: Terrain
    truth: np.ndarray
    """Ground-truth image, uint8 ``[S, S]`` = round(255 * map image)."""
    blocked: np.ndarray
    """Obstacles inflated by the robot radius, bool ``[S, S]``."""
    free_cells: np.ndarray
    """int ``[N, 2]`` cells of the largest 4-connected free region (all mutually reachable)."""
    table: BeamTable
    """The LiDAR disc of the preset."""


def map_context(preset: DataPreset, terrain_seed: int) -> MapContext:
    """Return the shared per-terrain state for `preset` and the terrain seed."""
    terrain = family_terrain(preset, terrain_seed)
    grid = terrain.grid
    truth = np.rint(255.0 * grid.image()).astype(np.uint8)
    blocked = inflate_obstacles(grid.obstacles, preset.robot_radius / preset.resolution)
    labels, n = ndimage.label(~blocked)  # default structure: 4-connectivity
    if n == 0:
        raise RuntimeError(
            f"terrain seed {terrain_seed}: no free cell after inflating obstacles by "
            f"{preset.robot_radius} m; lower obstacles.fraction or robot_radius"
        )
    sizes = np.bincount(labels.ravel())[1:]
    free_cells = np.argwhere(labels == 1 + int(np.argmax(sizes)))
    table = beam_table(preset.lidar_range_cells, preset.lidar_rays)
    return MapContext(terrain, truth, blocked, free_cells, table)


def _path(ctx: MapContext, start: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Return int ``[N, 2]`` cells of the A* path start -> goal (both in ``free_cells``)."""
    grid = ctx.terrain.grid
    path = astar(ctx.blocked, grid.heights, tuple(start), tuple(goal), grid.resolution)
    if path is None:  # cannot happen inside one 4-connected region; guard the invariant
        raise RuntimeError(f"no A* path from {tuple(start)} to {tuple(goal)} in one free region")
    return path.cells


def other_robots(
    ctx: MapContext, preset: DataPreset, rng: np.random.Generator, thin_rng: np.random.Generator
) -> tuple[int, np.ndarray]:
    """Return ``(number of other robots, bool [len(csp), S, S] trajectory images)``.

    Paper Sec. V: a random team of ``robots_min..robots_max`` robots (none with probability
    ``single_robot_fraction``), each on an A* path between a random start and a goal at
    least ``min_travel`` away; the aggregated trajectory is thinned per CSP with Eq. 4.
    """
    s = preset.cells
    images = np.zeros((len(preset.csp), s, s), dtype=bool)
    if rng.random() < preset.single_robot_fraction:
        return 0, images
    n = int(rng.integers(preset.robots_min, preset.robots_max + 1))
    cells = ctx.free_cells
    paths = []
    for _ in range(n):
        start = cells[rng.integers(len(cells))]
        far = cells[np.hypot(*(cells - start).T) * preset.resolution >= preset.min_travel]
        goals = far if len(far) else cells
        paths.append(_path(ctx, start, goals[rng.integers(len(goals))]))
    # One position per cell: the paper aggregates all robots into a single trajectory.
    points = np.unique(np.concatenate(paths), axis=0)
    for k, q in enumerate(preset.csp):
        kept = thin(points, q, thin_rng)
        images[k, kept[:, 0], kept[:, 1]] = True
    return n, images


def explore(
    ctx: MapContext, preset: DataPreset, rng: np.random.Generator
) -> tuple[np.ndarray, np.ndarray, float]:
    """Return ``(observed bool [S, S], own path bool [S, S], observed share)`` of one run.

    The target share is uniform in ``[coverage_min, coverage_max]``; the run stops at the
    first pose that reaches it, or when no reachable cell is left unobserved.
    """
    s = preset.cells
    target = math.ceil(rng.uniform(preset.coverage_min, preset.coverage_max) * s * s)
    obstacles = ctx.terrain.grid.obstacles
    observed = np.zeros((s, s), dtype=bool)
    own = np.zeros((s, s), dtype=bool)
    cells = ctx.free_cells
    pos = cells[rng.integers(len(cells))]
    observe_along(obstacles, pos[None], ctx.table, observed, target)
    own[pos[0], pos[1]] = True
    for _ in range(MAX_LEGS):
        if observed.sum() >= target:
            break
        unseen = cells[~observed[cells[:, 0], cells[:, 1]]]
        if not len(unseen):
            break
        cand = unseen[rng.integers(len(unseen), size=GOAL_CANDIDATES)]
        goal = cand[np.argmin(np.hypot(*(cand - pos).T))]
        leg = _path(ctx, pos, goal)[1:]
        used = observe_along(obstacles, leg, ctx.table, observed, target)
        own[leg[:used, 0], leg[:used, 1]] = True
        pos = leg[used - 1]
    return observed, own, float(observed.mean())


def make_map_samples(preset: DataPreset, seed: int, map_index: int) -> list[dict]:
    """Return the ``samples_per_map`` samples (dicts of arrays) of map `map_index`.

    Deterministic in ``(preset, seed, map_index)``: every draw comes from
    ``SeedSequence([seed, map_index])`` (one child for the terrain seed, one per sample).
    Fields: ``truth`` uint8 [S, S]; ``observed`` bool [S, S]; ``trajectories`` bool
    [len(csp), S, S] in ``preset.csp`` order; ``own_path`` bool [S, S]; ``n_robots`` (other
    robots, 0 for single-robot samples); ``map_id``; ``coverage`` (observed share);
    ``terrain_seed`` (the `generate_terrain` seed of the map).
    """
    if seed < 0 or map_index < 0:
        raise ValueError(f"seed and map_index must be >= 0, got {seed}, {map_index}")
    terrain_ss, *sample_ss = np.random.SeedSequence([seed, map_index]).spawn(
        1 + preset.samples_per_map
    )
    terrain_seed = int(terrain_ss.generate_state(1)[0])
    ctx = map_context(preset, terrain_seed)
    out = []
    for ss in sample_ss:
        robot_rng, thin_rng, explore_rng = (np.random.default_rng(c) for c in ss.spawn(3))
        n_robots, trajectories = other_robots(ctx, preset, robot_rng, thin_rng)
        observed, own, coverage = explore(ctx, preset, explore_rng)
        out.append(
            {
                "truth": ctx.truth.copy(),
                "observed": observed,
                "trajectories": trajectories,
                "own_path": own,
                "n_robots": n_robots,
                "map_id": map_index,
                "coverage": coverage,
                "terrain_seed": terrain_seed,
            }
        )
    return out
