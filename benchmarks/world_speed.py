"""World speed: real-time factor of the full sensing loop against bare physics.

    python -m benchmarks.world_speed [--seconds 20] [--out benchmarks/out/world_speed.json]

For 3 and 6 robots on the default 15 x 15 m world, in one run: (a) bare ``mj_step`` at
500 Hz, (b) physics plus one 360-beam ``mj_multiRay`` scan per robot at 10 Hz, (c) the full
TeamSim loop (physics, scans, line-of-sight mapping, energy, comms) as configured by
default (scan threads: auto; map updates overlapped with the next tick's physics), (d) that
loop with scans on 1 thread, (e) on 2 threads, and (f) with everything on one thread. Each
loop variant runs twice and the faster run counts. Robots drive arcs so contacts and
terrain vary. Real-time factor = simulated seconds / wall seconds.
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np

from testbed.core.runio import write_json_atomic
from testbed.world.sim import SimConfig, TeamSim
from testbed.world.starts import start_poses
from testbed.world.terrain import TerrainConfig, generate_terrain

REPEATS = 2  # each loop variant runs twice; the best counts (the machine is shared)


def _commands(n: int, k: int) -> np.ndarray:
    return np.column_stack([np.full(n, 0.6), 0.6 * np.sin(0.05 * k + np.arange(n))])


def _fresh(n: int, seed: int, **kw) -> TeamSim:
    """Return a sim on the default world; ``kw`` overrides SimConfig fields."""
    t = generate_terrain(TerrainConfig(), seed)
    starts = start_poses(t.grid, n, "random" if n <= 3 else "opposite", np.random.default_rng(seed))
    cfg = SimConfig(**kw)
    return TeamSim(t, starts, cfg, [1e9] * n, seed)


def _loop_rtf(n: int, seed: int, seconds: float, **kw) -> tuple[float, TeamSim]:
    """Return the best real-time factor of REPEATS runs (the machine is shared and noisy)."""
    return max((_loop_once(n, seed, seconds, **kw) for _ in range(REPEATS)), key=lambda r: r[0])


def _loop_once(n: int, seed: int, seconds: float, **kw) -> tuple[float, TeamSim]:
    sim = _fresh(n, seed, **kw)
    t0 = time.perf_counter()
    for k in range(int(seconds * 10)):
        sim.tick(_commands(n, k))
    sim.team_coverage()  # waits for the last map update
    wall = time.perf_counter() - t0
    sim.close()
    return seconds / wall, sim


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
    sim.close()
    sim = _fresh(n, seed)
    w = sim.world
    pool = sim._pool  # the scan threads of the default loop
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
    out["full_loop_rtf"], sim = _loop_rtf(n, seed, seconds)
    out["full_loop_1_scan_thread_rtf"], _ = _loop_rtf(n, seed, seconds, sensing_threads=1)
    out["full_loop_2_scan_threads_rtf"], _ = _loop_rtf(n, seed, seconds, sensing_threads=2)
    out["full_loop_sequential_rtf"], _ = _loop_rtf(
        n, seed, seconds, sensing_threads=1, overlap_mapping=False
    )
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
        f"{'loop/rays':>10} {'1 scan thread':>14} {'2 scan threads':>15} {'sequential':>11}"
    )
    for n in (3, 6):
        r = measure(n, args.seconds)
        results["cases"][str(n)] = r
        print(
            f"{n:>6} {r['bare_physics_rtf']:>12.1f}x {r['physics_rays_rtf']:>9.1f}x "
            f"{r['full_loop_rtf']:>9.1f}x {100 * r['loop_vs_physics_rays']:>9.0f}% "
            f"{r['full_loop_1_scan_thread_rtf']:>13.1f}x "
            f"{r['full_loop_2_scan_threads_rtf']:>14.1f}x {r['full_loop_sequential_rtf']:>10.1f}x"
        )
    out = Path(args.out)
    write_json_atomic(out, results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
