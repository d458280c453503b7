"""World presets: obstacle share, count, placement time and free-space connectivity.

    python -m benchmarks.worlds [--seeds 5] [--sizes 15,30] [--out benchmarks/out/worlds.json]

For every preset in assets/worlds/ on square worlds of each size and seeds 0..seeds-1:
obstacle share of the cells, number of obstacles, CPU time of `place_obstacles` (the rest of
`generate_terrain` is heights and the final raster), the largest connected component's share
of the free cells (raw free cells, 4-connected) and of the planner's configuration space
(free cells farther than NavigationConfig.robot_radius from obstacles and the world edge,
8-connected), the detour factor (8-connected shortest path in configuration space over the
straight line, mean over random pairs of the largest component: what an optimistic planner
that assumes unknown space free underestimates), the climb per metre along straight grid
lines (Eq. 1 charges k times it), and whether `testbed.world.starts` places 3 robots in
every layout.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra

import testbed.world.terrain as terrain_mod
from planner.config import NavigationConfig
from testbed.app.worlds import trial_config, world_names
from testbed.core.grid import inflate_obstacles
from testbed.core.runio import write_json_atomic
from testbed.world.starts import LAYOUTS, start_poses
from testbed.world.terrain import generate_terrain

PAIRS = 24  # random start/goal pairs per world for the detour factor


def _timed_placement() -> list[float]:
    """Wrap `place_obstacles` as `generate_terrain` calls it; return the list of CPU times."""
    times: list[float] = []
    inner = terrain_mod.place_obstacles

    def timed(*args, **kw):
        # CPU time: placement is single-threaded, and the machine may be shared.
        t0 = time.process_time()
        out = inner(*args, **kw)
        times.append(time.process_time() - t0)
        return out

    terrain_mod.place_obstacles = timed
    return times


def cspace(obstacles: np.ndarray, resolution: float, radius: float) -> np.ndarray:
    """Return the cells a robot centre may occupy: farther than ``radius`` m from obstacles
    and the world edge."""
    free = ~inflate_obstacles(obstacles, radius / resolution)
    e = int(np.ceil(radius / resolution))
    free[:e], free[-e:], free[:, :e], free[:, -e:] = False, False, False, False
    return free


def largest_share(free: np.ndarray, eight: bool) -> tuple[float, np.ndarray]:
    """Return (largest component's share of ``free``, its mask)."""
    structure = np.ones((3, 3), bool) if eight else None
    labels, n = ndimage.label(free, structure=structure)
    if n == 0:
        return 0.0, free
    sizes = np.bincount(labels.ravel())[1:]
    k = int(np.argmax(sizes)) + 1
    return float(sizes[k - 1] / free.sum()), labels == k


def detour(main: np.ndarray, resolution: float, rng: np.random.Generator) -> float:
    """Return the mean shortest-path / straight-line ratio over random pairs in ``main``."""
    rows, cols = main.shape
    idx = -np.ones(main.shape, dtype=np.int64)
    cells = np.argwhere(main)
    idx[main] = np.arange(len(cells))
    src, dst, w = [], [], []
    r, c = cells[:, 0], cells[:, 1]
    for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
        r2, c2 = r + dr, c + dc
        ok = (r2 < rows) & (c2 >= 0) & (c2 < cols)
        ok[ok] = main[r2[ok], c2[ok]]
        src.append(idx[r[ok], c[ok]])
        dst.append(idx[r2[ok], c2[ok]])
        w.append(np.full(int(ok.sum()), np.hypot(dr, dc) * resolution))
    n = len(cells)
    g = coo_matrix((np.concatenate(w), (np.concatenate(src), np.concatenate(dst))), (n, n))
    starts = rng.choice(n, PAIRS // 2, replace=False)
    dist = dijkstra(g.tocsr(), directed=False, indices=starts)
    ratios = []
    for row, s in zip(dist, starts, strict=True):
        for t in rng.choice(n, 2, replace=False):
            straight = np.hypot(*(cells[s] - cells[t])) * resolution
            if straight >= 3.0 and np.isfinite(row[t]):
                ratios.append(row[t] / straight)
    return float(np.mean(ratios)) if ratios else float("nan")


def climb_per_metre(heights: np.ndarray, resolution: float) -> float:
    """Return the mean climb in m per m travelled along straight grid rows and columns."""
    up_x = np.clip(np.diff(heights, axis=1), 0, None).sum(axis=1) / (heights.shape[1] * resolution)
    up_y = np.clip(np.diff(heights, axis=0), 0, None).sum(axis=0) / (heights.shape[0] * resolution)
    return float(np.concatenate([up_x, up_y]).mean())


def measure(world: str, size: float, seed: int, times: list[float]) -> dict[str, float]:
    """Return one world's numbers (see the module docstring)."""
    cfg = trial_config({"world": world, "seed": seed, "terrain": {"size": [size, size]}})
    t = generate_terrain(cfg.terrain, seed)
    g = t.grid
    raw, _ = largest_share(~g.obstacles, eight=False)
    radius = NavigationConfig().robot_radius
    c, main = largest_share(cspace(g.obstacles, g.resolution, radius), eight=True)
    rng = np.random.default_rng(seed)
    starts_ok = 0
    for layout in LAYOUTS:
        try:
            start_poses(g, 3, layout, np.random.default_rng(seed))
            starts_ok += 1
        except ValueError:
            pass
    return {
        "obstacle_share": float(g.obstacles.mean()),
        "obstacles": len(t.obstacles),
        "placement_s": times[-1],
        "largest_free_share": raw,
        "largest_cspace_share": c,
        "detour": detour(main, g.resolution, rng),
        "climb_per_m": climb_per_metre(g.heights.astype(np.float64), g.resolution),
        "layouts_ok": starts_ok,
    }


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=5)
    ap.add_argument("--sizes", default="15,30")
    ap.add_argument("--worlds", default=",".join(world_names()))
    ap.add_argument("--out", default="benchmarks/out/worlds.json")
    ns = ap.parse_args()
    times = _timed_placement()
    results: dict[str, object] = {"machine": platform.processor() or platform.machine()}
    print(
        f"{'world':14s} {'size':>5s} {'obst %':>7s} {'n':>5s} {'CPU s':>8s} {'free %':>7s} "
        f"{'C-sp %':>7s} {'detour':>7s} {'climb':>6s} {'starts':>6s}"
    )
    for world in ns.worlds.split(","):
        for size in (float(s) for s in ns.sizes.split(",")):
            rows = [measure(world, size, seed, times) for seed in range(ns.seeds)]
            mean = {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}
            results[f"{world}-{size:g}"] = {"mean": mean, "seeds": rows}
            print(
                f"{world:14s} {size:5g} {100 * mean['obstacle_share']:7.1f} "
                f"{mean['obstacles']:5.0f} {mean['placement_s']:8.2f} "
                f"{100 * mean['largest_free_share']:7.1f} {100 * mean['largest_cspace_share']:7.1f}"
                f" {mean['detour']:7.2f} {mean['climb_per_m']:6.3f} "
                f"{min(r['layouts_ok'] for r in rows):4d}/{len(LAYOUTS)}"
            )
    out = Path(ns.out)
    write_json_atomic(out, results)  # makes the folder
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
