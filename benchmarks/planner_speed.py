"""Time one planning cycle (frontiers + utility + Dijkstra/A*) and A* alone.

Every core planner is timed: ``paper`` (Eq. 15-17), ``visibility`` (LiDAR ray casting along
each candidate path, with a 1.5 m sensing range as in the trials), ``visibility`` without the
lane sweeps (``visibility-no-lanes``, so the cost of the lanes is a ratio measured in the same
run) and ``nearest-frontier``. ``utility_ms`` scores every candidate (the utility's cycle);
``plan_cycle_ms`` is the planner's cycle, in which the visibility utility asks for the best
candidate only and skips those whose gain bound cannot beat it.

Synthetic worlds: smooth seeded heights (Gaussian-filtered noise, a Diamond-square stand-in),
blob obstacles, a partially observed mask (sensor discs along a random walk) and a received
teammate trajectory (points along a second walk). Sizes are
150 x 150 (15 x 15 m at 0.1 m), 224 x 224 (the paper's 15 x 15 m predictor grid) and
450 x 450 (30 x 30 m at the same cell size as 224). A* alone is compared with a pure-Python
heapq A* on the same Eq. 1 edge costs (the slow twin, as in the tests).

Run from the repository root::

    .venv/bin/python -m benchmarks.planner_speed [--repeats N] [--out PATH]

Prints a table and writes JSON (default ``benchmarks/out/planner_speed.json``).
"""

from __future__ import annotations

import argparse
import heapq
import math
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy import ndimage

from planner.belief import Belief, cost_field
from planner.config import PlannerConfig, UtilityConfig
from planner.elastic_band import ElasticBand
from planner.frontiers import find_frontiers
from planner.registry import PLANNERS
from testbed.core.grid import astar, inflate_obstacles
from testbed.core.maps import Z_MAX, heights_to_image
from testbed.core.runio import write_json_atomic

CASES = (("15m-0.1m", 150, 0.1), ("15m-224", 224, 15.0 / 224), ("30m-450", 450, 30.0 / 450))
SENSOR_RANGE = 3.0  # m, radius of each observed disc along the walk
LIDAR_RANGE = 1.5  # m, the trials' sensing range the visibility utility casts to
# Variants timed: (planner name, UtilityConfig fields over the defaults).
VARIANTS = {
    "paper": ("paper", {}),
    "visibility": ("visibility", {}),
    "visibility-no-lanes": ("visibility", {"lanes": False}),
    "nearest-frontier": ("nearest-frontier", {}),
}
TARGET_CYCLE_MS = 50.0  # per robot on 150 x 150
DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "planner_speed.json"


def synthetic_world(n: int, resolution: float, seed: int) -> tuple[Belief, tuple[int, int]]:
    """Return ``(belief, robot cell)`` of a seeded n x n world, partially observed."""
    rng = np.random.default_rng(seed)
    size_m = n * resolution
    heights = ndimage.gaussian_filter(rng.standard_normal((n, n)), sigma=1.5 / resolution)
    heights = Z_MAX * (heights - heights.min()) / max(float(np.ptp(heights)), 1e-12)
    blobs = ndimage.gaussian_filter(rng.standard_normal((n, n)), sigma=0.3 / resolution)
    obstacles = blobs > np.quantile(blobs, 0.9)
    rr, cc = np.mgrid[0:n, 0:n]
    observed = np.zeros((n, n), dtype=bool)
    point = np.array([0.5, 0.5]) * size_m
    for _ in range(6):
        centre = point / resolution
        observed |= (rr - centre[1]) ** 2 + (cc - centre[0]) ** 2 <= (
            SENSOR_RANGE / resolution
        ) ** 2
        point = np.clip(point + rng.uniform(-2.0, 2.0, size=2), 1.0, size_m - 1.0)
    start_xy = np.array([0.5, 0.5]) * size_m
    start = (int(start_xy[1] / resolution), int(start_xy[0] / resolution))
    clear = (rr - start[0]) ** 2 + (cc - start[1]) ** 2 <= (0.6 / resolution) ** 2
    obstacles &= ~clear
    confidence = ndimage.gaussian_filter(rng.random((n, n)), sigma=0.5 / resolution)
    confidence = (confidence - confidence.min()) / max(float(np.ptp(confidence)), 1e-12)
    image = heights_to_image(heights, obstacles)
    # A teammate's received trajectory: points every 0.1 m along a walk through the world
    # (the visibility utility discounts the ground within teammate_radius of them).
    trajectories = np.zeros((n, n), dtype=np.float32)
    point = np.array([0.25, 0.75]) * size_m
    for _ in range(int(20.0 * size_m)):
        r, c = (point / resolution).astype(int)[::-1]
        trajectories[min(r, n - 1), min(c, n - 1)] = 1.0
        point = np.clip(point + rng.normal(0.0, 0.1, size=2) + [0.07, -0.03], 0.0, size_m - 1e-6)
    belief = Belief(image, observed, resolution, confidence=confidence, trajectories=trajectories)
    return belief, start


def reference_astar(
    blocked: np.ndarray,
    heights: np.ndarray,
    start: tuple[int, int],
    goal: tuple[int, int] | None,
    resolution: float,
    w: float = 1.0,
    k: float = 2.0,
) -> float | None:
    """Return the Eq. 1 energy of the optimal path by pure-Python heapq A*, or None.

    With `goal` None it is plain Dijkstra over every reachable cell (what one planning cycle
    needs for all frontiers) and returns the largest finite cost.
    """
    rows, cols = blocked.shape
    free = (~blocked).tolist()
    h = heights.astype(float).tolist()
    moves = [
        (dr, dc, w * resolution * math.hypot(dr, dc)) for dr in (-1, 0, 1) for dc in (-1, 0, 1)
    ]
    moves = [m for m in moves if m[0] or m[1]]
    diag = math.sqrt(2.0) - 2.0

    def heuristic(r: int, c: int) -> float:
        if goal is None:
            return 0.0
        dr, dc = abs(r - goal[0]), abs(c - goal[1])
        return w * resolution * (dr + dc + diag * min(dr, dc))  # octile, climb >= 0: admissible

    best = {start: 0.0}
    heap = [(heuristic(*start), 0.0, start)]
    while heap:
        _, g, (r, c) = heapq.heappop(heap)
        if (r, c) == goal:
            return g
        if g > best[(r, c)]:
            continue
        for dr, dc, step in moves:
            nr, nc = r + dr, c + dc
            if not (0 <= nr < rows and 0 <= nc < cols) or not free[nr][nc]:
                continue
            if dr and dc and not (free[r + dr][c] and free[r][c + dc]):
                continue
            ng = g + step + k * max(0.0, h[nr][nc] - h[r][c])
            if ng < best.get((nr, nc), math.inf):
                best[(nr, nc)] = ng
                heapq.heappush(heap, (ng + heuristic(nr, nc), ng, (nr, nc)))
    return max(best.values()) if goal is None else None


def timed(fn: Callable[[], object], repeats: int) -> tuple[float, object]:
    """Return ``(median wall time in ms, last result)`` of `repeats` calls after one warm-up."""
    result = fn()
    samples = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        result = fn()
        samples.append((time.perf_counter() - t0) * 1e3)
    return statistics.median(samples), result


def bench_case(name: str, n: int, resolution: float, repeats: int, utility: str) -> dict:
    """Return the timings (ms) and sizes of one synthetic world under one `VARIANTS` entry."""
    planner_name, fields = VARIANTS[utility]
    cfg = PlannerConfig(utility=UtilityConfig(sensor_range=LIDAR_RANGE, **fields))
    planner = PLANNERS.make(planner_name, config=cfg)
    belief, start = synthetic_world(n, resolution, seed=n)
    pose = (*belief.grid.cell_to_world(np.asarray(start)), 0.0)
    row: dict = {"case": name, "utility": utility, "cells": f"{n}x{n}", "resolution_m": resolution}
    row["observed_frac"] = float(belief.observed.mean())

    frontier_ms, frontiers = timed(
        lambda: find_frontiers(belief.observed, belief.obstacles, cfg.utility.min_frontier_size),
        repeats,
    )
    field_ms, field = timed(lambda: cost_field(belief, start, cfg), repeats)
    every = {"best_only": False} if planner_name == "visibility" else {}

    def score() -> list:
        return planner.utility.cycle(belief, field, None).candidates(frontiers, **every)

    utility_ms, cands = timed(score, repeats)
    policy = planner
    cycle_ms, _ = timed(lambda: policy.plan(belief, pose, energy_left=None), repeats)
    row.update(
        frontiers=len(frontiers),
        candidates=len(cands),
        frontiers_ms=frontier_ms,
        dijkstra_ms=field_ms,
        utility_ms=utility_ms,
        plan_cycle_ms=cycle_ms,
    )

    blocked = inflate_obstacles(belief.obstacles, cfg.navigation.robot_radius / resolution)
    far = np.argwhere(~blocked & np.isfinite(field.cost))
    goal = tuple(int(v) for v in far[np.argmax(np.hypot(*(far - start).T))])
    astar_ms, path = timed(lambda: astar(blocked, belief.heights, start, goal, resolution), repeats)
    t0 = time.perf_counter()
    ref_cost = reference_astar(blocked, belief.heights, start, goal, resolution)
    row.update(
        astar_ms=astar_ms,
        astar_reference_ms=(time.perf_counter() - t0) * 1e3,
        astar_path_m=None if path is None else path.length_m,
        astar_costs_match=bool(
            path is not None and ref_cost is not None and math.isclose(path.cost, ref_cost)
        ),
    )
    t0 = time.perf_counter()
    ref_max = reference_astar(field.blocked, belief.heights, start, None, resolution)
    row["dijkstra_reference_ms"] = (time.perf_counter() - t0) * 1e3
    fast_max = float(field.cost[np.isfinite(field.cost)].max())
    row["dijkstra_costs_match"] = bool(ref_max is not None and math.isclose(ref_max, fast_max))

    band = ElasticBand(cfg.navigation)
    angles = np.linspace(-math.pi, math.pi, 720, endpoint=False)
    scan = np.asarray(pose[:2]) + 2.0 * np.stack([np.cos(angles), np.sin(angles)], axis=1)
    path_xy = policy.path_xy if policy.path_xy.shape[0] else np.asarray([pose[:2]])

    def control() -> tuple[float, float]:
        return band.command(pose, band.update(path_xy, pose, scan), scan)

    row["control_ms"], _ = timed(control, repeats)
    return row


def main() -> None:
    """Run every case, print a table and write the JSON report."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=7, help="timed calls per measurement")
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON report path")
    args = parser.parse_args()
    rows = [
        bench_case(name, n, res, args.repeats, utility)
        for utility in VARIANTS
        for name, n, res in CASES
    ]
    cols = [
        ("case", "{}"),
        ("utility", "{}"),
        ("cells", "{}"),
        ("frontiers", "{}"),
        ("frontiers_ms", "{:.1f}"),
        ("dijkstra_ms", "{:.1f}"),
        ("utility_ms", "{:.1f}"),
        ("plan_cycle_ms", "{:.1f}"),
        ("astar_ms", "{:.1f}"),
        ("astar_reference_ms", "{:.0f}"),
        ("astar_costs_match", "{}"),
        ("dijkstra_reference_ms", "{:.0f}"),
        ("dijkstra_costs_match", "{}"),
        ("control_ms", "{:.2f}"),
    ]
    table = [[fmt.format(r[key]) for key, fmt in cols] for r in rows]
    widths = [max(len(key), *(len(t[i]) for t in table)) for i, (key, _) in enumerate(cols)]
    print("  ".join(key.rjust(wd) for (key, _), wd in zip(cols, widths, strict=True)))
    for t in table:
        print("  ".join(v.rjust(wd) for v, wd in zip(t, widths, strict=True)))
    for r in rows:
        if r["cells"] == "150x150":
            cycle = r["plan_cycle_ms"]
            verdict = "meets" if cycle < TARGET_CYCLE_MS else "misses"
            print(
                f"150x150 planning cycle ({r['utility']}) {cycle:.1f} ms {verdict} the "
                f"{TARGET_CYCLE_MS:.0f} ms target"
            )
    report = {
        "machine": {"python": platform.python_version(), "processor": platform.processor()},
        "repeats": args.repeats,
        "target_cycle_ms_150": TARGET_CYCLE_MS,
        "rows": rows,
    }
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
