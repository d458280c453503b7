"""World speed: real-time factor of the full sensing loop against bare physics (issue 2).

    python -m benchmarks.world_speed [--seconds 20] [--out benchmarks/out/world_speed.json]

For 3 and 6 robots on the default 15 x 15 m world, in one run: (a) bare ``mj_step`` at
500 Hz, (b) physics plus one 360-beam ``mj_multiRay`` scan per robot at 10 Hz (on the same
sensing threads as the loop), (c) the full TeamSim loop (physics, scans, line-of-sight
mapping, energy, comms), and (d) that loop with sequential sensing (1 thread). Robots drive
arcs so contacts and terrain vary. Real-time factor = simulated seconds / wall seconds.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from testbed.runio import write_json_atomic
from testbed.sim import SimConfig, TeamSim
from testbed.starts import start_poses
from testbed.terrain import TerrainConfig, generate_terrain


def _commands(n: int, k: int) -> np.ndarray:
    return np.column_stack([np.full(n, 0.6), 0.6 * np.sin(0.05 * k + np.arange(n))])


def _fresh(n: int, seed: int, threads: int = 2) -> TeamSim:
    t = generate_terrain(TerrainConfig(), seed)
    starts = start_poses(t.grid, n, "random" if n <= 3 else "opposite", np.random.default_rng(seed))
    return TeamSim(t, starts, SimConfig(sensing_threads=threads), [1e9] * n, seed)


def measure(n: int, seconds: float, seed: int = 0) -> dict[str, float]:
    """Return real-time factors of bare physics, physics + rays and the full loop."""
    ticks = int(seconds * 10)
    out: dict[str, float] = {}
    sim = _fresh(n, seed)
    w = sim.world
    sub = sim.cfg.substeps
    t0 = time.perf_counter()
    for k in range(ticks):
        for i, (v, om) in enumerate(_commands(n, k)):
            w.set_command(i, v, om)
        w.step(sub)
    out["bare_physics_rtf"] = seconds / (time.perf_counter() - t0)
    sim = _fresh(n, seed)
    w = sim.world
    pool = sim._pool  # the same sensing threads the full loop uses
    t0 = time.perf_counter()
    for k in range(ticks):
        for i, (v, om) in enumerate(_commands(n, k)):
            w.set_command(i, v, om)
        w.step(sub)
        if pool is not None:
            list(pool.map(w.scan, range(n)))
        else:
            for i in range(n):
                w.scan(i)
    out["physics_rays_rtf"] = seconds / (time.perf_counter() - t0)
    sim.close()
    sim = _fresh(n, seed)
    t0 = time.perf_counter()
    for k in range(ticks):
        sim.tick(_commands(n, k))
    wall = time.perf_counter() - t0
    out["full_loop_rtf"] = seconds / wall
    sim.close()
    seq = _fresh(n, seed, threads=1)
    t0 = time.perf_counter()
    for k in range(ticks):
        seq.tick(_commands(n, k))
    out["full_loop_sequential_sensing_rtf"] = seconds / (time.perf_counter() - t0)
    out["loop_vs_physics_rays"] = out["full_loop_rtf"] / out["physics_rays_rtf"]
    out.update({f"full_loop_{k}_s": v for k, v in sim.timers.as_dict().items()})
    out["team_coverage"] = 100 * sim.team_coverage()
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated seconds per case")
    ap.add_argument("--out", default="benchmarks/out/world_speed.json")
    args = ap.parse_args()
    results = {
        "seconds": args.seconds,
        "machine": platform.processor() or platform.machine(),
        "cases": {},
    }
    print(
        f"{'robots':>6} {'bare mj_step':>13} {'phys+rays':>10} {'full loop':>10} "
        f"{'loop/rays':>10} {'loop, 1 sensing thread':>23}"
    )
    for n in (3, 6):
        r = measure(n, args.seconds)
        results["cases"][str(n)] = r
        print(
            f"{n:>6} {r['bare_physics_rtf']:>12.1f}x {r['physics_rays_rtf']:>9.1f}x "
            f"{r['full_loop_rtf']:>9.1f}x {100 * r['loop_vs_physics_rays']:>9.0f}% "
            f"{r['full_loop_sequential_sensing_rtf']:>22.1f}x"
        )
    out = Path(args.out)
    write_json_atomic(out, results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
