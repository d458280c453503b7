"""LiDAR scan cost against heightfield tile size, per world preset.

    python -m benchmarks.scan_speed [--worlds garden,hilly-garden] [--size 30]
        [--tiles 10,15,30] [--seconds 10] [--out benchmarks/out/scan_speed.json]

A 360-beam `mj_multiRay` scan tests every heightfield tile whose bounding sphere lies within
the cutoff, and inside a tile whose box the beam enters it walks the cells under the beam.
On flat terrain (0-0.3 m) the LiDAR rides above most tiles' boxes; on the 0-1 m hills of
`hilly-garden` it is inside them, so smaller tiles (`WorldConfig.tile_cells`) cut the walk.
For each world and tile size: 3 robots drive arcs from random starts (seed 0) for the given
simulated seconds, and only the scans are timed (ms per robot scan, best of two runs), with
the mean number of beams that return a hit as a check that the tiles see the same world.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from benchmarks.world_speed import _commands
from testbed.app.worlds import trial_config
from testbed.core.runio import write_json_atomic
from testbed.world.sim import TeamSim
from testbed.world.starts import start_poses
from testbed.world.terrain import generate_terrain

REPEATS = 2  # the machine is shared and noisy: the faster run counts


def _once(world: str, size: float, tile: int, seconds: float, seed: int) -> tuple[float, float]:
    """Return ``(ms per robot scan, mean hits per scan)`` of one drive."""
    cfg = trial_config(
        {"world": world, "seed": seed, "terrain": {"size": [size, size]},
         "sim": {"world": {"tile_cells": tile}}}
    )
    t = generate_terrain(cfg.terrain, seed)
    n = 3
    starts = start_poses(t.grid, n, "random", np.random.default_rng(seed))
    sim = TeamSim(t, starts, cfg.sim, [1e9] * n, seed)
    w = sim.world
    scan_s, scans, hits = 0.0, 0, 0
    for k in range(int(seconds * 10)):
        for i, (v, om) in enumerate(_commands(n, k)):
            w.set_command(i, v, om)
        w.step(sim.cfg.substeps)
        t0 = time.perf_counter()
        frames = [w.scan(i) for i in range(n)]
        scan_s += time.perf_counter() - t0
        scans += n
        hits += sum(int(np.isfinite(f.scan.ranges).sum()) for f in frames)
    sim.close()
    return 1e3 * scan_s / scans, hits / scans


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--worlds", default="garden,hilly-garden")
    ap.add_argument("--size", type=float, default=30.0, help="world edge in metres")
    ap.add_argument("--tiles", default="10,15,30", help="WorldConfig.tile_cells values")
    ap.add_argument("--seconds", type=float, default=10.0, help="simulated seconds per case")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default="benchmarks/out/scan_speed.json")
    args = ap.parse_args()
    worlds = [w for w in args.worlds.split(",") if w]
    tiles = [int(v) for v in args.tiles.split(",") if v]
    results = {
        "size": args.size,
        "seconds": args.seconds,
        "seed": args.seed,
        "machine": platform.processor() or platform.machine(),
        "cases": {},
    }
    print(f"{'world':>14} {'tile cells':>10} {'ms/scan':>8} {'hits/scan':>10}")
    for world in worlds:
        for tile in tiles:
            runs = [_once(world, args.size, tile, args.seconds, args.seed) for _ in range(REPEATS)]
            ms = min(r[0] for r in runs)
            hits = runs[0][1]
            results["cases"][f"{world}/{tile}"] = {"ms_per_scan": ms, "hits_per_scan": hits}
            print(f"{world:>14} {tile:>10} {ms:>8.3f} {hits:>10.1f}")
    out = Path(args.out)
    write_json_atomic(out, results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
