"""Robot start poses: the paper's layouts (Fig. 8b) on the free cells of a GridMap."""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from testbed.core.config import ConfigError
from testbed.core.maps import GridMap
from testbed.world.jackal import BODY_RADIUS

LAYOUTS = ("opposite", "center", "random")
MIN_SEPARATION = 1.0  # m, between robot centres in any layout
RANDOM_SEPARATION = 3.0  # m, paper: random starts at least 3 m apart
CLEARANCE = BODY_RADIUS + 0.15  # m, from the robot centre to the nearest obstacle cell
BORDER = 0.6  # m, from the world edge


def free_start_cells(grid: GridMap) -> np.ndarray:
    """Return a bool mask of cells where a Jackal can be placed (clear of obstacles and edges)."""
    dist = ndimage.distance_transform_edt(~grid.obstacles) * grid.resolution
    ok = dist > CLEARANCE
    b = int(np.ceil(BORDER / grid.resolution))
    ok[:b], ok[-b:], ok[:, :b], ok[:, -b:] = False, False, False, False
    return ok


def start_poses(
    grid: GridMap, n: int, layout: str, rng: np.random.Generator
) -> list[tuple[float, float, float]]:
    """Return ``n`` start poses ``(x, y, yaw)`` in metres/rad for ``layout``.

    opposite: robots spread around the world's rim, alternate robots facing each other;
    center: robots on a small ring around the centre; random: free cells at least 3 m apart.
    Raises ConfigError naming ``robots`` when the world has no room for ``n`` robots.
    """
    if layout not in LAYOUTS:
        raise ConfigError(f"TrialConfig.layout = {layout!r}; choose one of {', '.join(LAYOUTS)}")
    if n < 1:
        raise ConfigError(f"TrialConfig.robots = {n}; need at least 1 robot")
    free = free_start_cells(grid)
    cells = np.argwhere(free)
    if len(cells) < n:
        raise _no_room(grid, n, len(cells))
    xy = grid.cell_to_world(cells)
    w, h = grid.size
    centre = np.array(grid.origin) + np.array([w, h]) / 2
    if layout == "random":
        return _random(xy, n, rng, centre)
    phase = rng.uniform(0, 2 * np.pi)
    if layout == "opposite":
        # Alternate sides: robot k sits opposite robot k-1 on an ellipse near the rim.
        ang = phase + np.pi * np.arange(n) + np.pi * (np.arange(n) // 2) / max(1, (n + 1) // 2)
        radius = np.array([w, h]) / 2 - BORDER - 0.8
    else:
        ang = phase + 2 * np.pi * np.arange(n) / n
        radius = np.full(2, max(MIN_SEPARATION, MIN_SEPARATION / (2 * np.sin(np.pi / max(n, 2)))))
    targets = centre + np.column_stack([np.cos(ang), np.sin(ang)]) * radius
    return _snap(xy, targets, centre, n)


def _no_room(grid: GridMap, n: int, fit: int) -> ConfigError:
    """Return the error for a world where fewer than ``n`` cells can hold a robot."""
    w, h = grid.size
    free = int((~grid.obstacles).sum())
    where = (
        f"{fit} cells of the {w:g} x {h:g} m world can hold a robot ({CLEARANCE:.2f} m clear "
        f"of obstacles, {BORDER:g} m from the edge; {free} of its {grid.obstacles.size} cells "
        "are free of obstacles)"
    )
    bigger = "a larger TerrainConfig.size or a lower ObstacleConfig.fraction"
    if fit == 0:
        return ConfigError(f"TrialConfig.robots = {n}: no robot fits, {where}; use {bigger}")
    return ConfigError(
        f"TrialConfig.robots = {n} but only {where}; use robots <= {fit}, or {bigger}"
    )


def _snap(
    xy: np.ndarray, targets: np.ndarray, centre: np.ndarray, n: int
) -> list[tuple[float, float, float]]:
    chosen: list[np.ndarray] = []
    for t in targets:
        d = np.linalg.norm(xy - t, axis=1)
        for idx in np.argsort(d):
            p = xy[idx]
            if all(np.linalg.norm(p - q) >= MIN_SEPARATION for q in chosen):
                chosen.append(p)
                break
        else:
            raise ConfigError(
                f"TrialConfig.robots = {n}: no free start cell at least {MIN_SEPARATION} m from "
                "the other robots; use fewer robots or a larger world"
            )
    return [(float(p[0]), float(p[1]), _facing(p, centre)) for p in chosen]


def _random(
    xy: np.ndarray, n: int, rng: np.random.Generator, centre: np.ndarray
) -> list[tuple[float, float, float]]:
    for _attempt in range(50):
        order = rng.permutation(len(xy))
        chosen: list[np.ndarray] = []
        for idx in order:
            p = xy[idx]
            if all(np.linalg.norm(p - q) >= RANDOM_SEPARATION for q in chosen):
                chosen.append(p)
                if len(chosen) == n:
                    return [
                        (float(p[0]), float(p[1]), float(rng.uniform(-np.pi, np.pi)))
                        for p in chosen
                    ]
    raise ConfigError(
        f"TrialConfig.robots = {n}: cannot place {n} robots {RANDOM_SEPARATION} m apart on "
        "free cells; use fewer robots, a larger world or layout 'opposite'/'center'"
    )


def _facing(p: np.ndarray, centre: np.ndarray) -> float:
    d = centre - p
    return float(np.arctan2(d[1], d[0])) if np.linalg.norm(d) > 1e-6 else 0.0
