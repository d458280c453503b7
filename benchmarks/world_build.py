"""World build: seconds and peak memory to build big worlds, against the pre-build estimate.

    python -m benchmarks.world_build [--size 100 200] [--file-cells 1000 4000]
        [--robots 3] [--physics] [--out benchmarks/out/world_build.json]

Each case runs in its own process (so its peak RSS is its own): a generated sparse world of
``size`` x ``size`` m at 0.1 m, and a world file of ``cells`` x ``cells`` at 0.1 m whose mask
is blurred noise thresholded at 9 % (blob-like obstacles, seeded). Timed stages: terrain
(heights, obstacle placement or mask rectangles, mask) and, with ``--physics``, the MuJoCo
model (heightfield tiles, obstacle meshes, compile) with ``robots`` robots. Printed beside
`testbed.world.resources.estimate_world`'s figures, which the resource guard uses.
"""

from __future__ import annotations

import argparse
import json
import platform
import resource
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from testbed.core.runio import write_json_atomic


def _file_world(cells: int, folder: Path) -> Path:
    from scipy import ndimage

    rng = np.random.default_rng(0)
    noise = ndimage.gaussian_filter(rng.standard_normal((cells, cells)).astype(np.float32), 6)
    mask = noise > np.quantile(noise, 0.91)
    h = ndimage.gaussian_filter(rng.standard_normal((cells, cells)).astype(np.float32), 30)
    h = (h - h.min()) / (h.max() - h.min()) * 0.3
    path = folder / f"world_{cells}.npz"
    np.savez(path, heights=h.astype(np.float32), obstacles=mask, resolution=np.float64(0.1))
    return path


def _case(spec: dict) -> dict:
    """Build one world in this process; return its timings, peak RSS and estimate."""
    from testbed.app.worlds import trial_config
    from testbed.world.sim import SimConfig
    from testbed.world.starts import start_poses
    from testbed.world.terrain import generate_terrain

    data = {"terrain": {"file": spec["file"]}} if "file" in spec else {
        "terrain": {"size": [spec["size"], spec["size"]]}
    }
    t0 = time.perf_counter()
    cfg = trial_config({**data, "robots": spec["robots"]})
    est = cfg.terrain.check_resources(cfg.robots)
    t1 = time.perf_counter()
    terrain = generate_terrain(cfg.terrain, 0)
    t2 = time.perf_counter()
    out = {
        **spec,
        "cells": int(terrain.grid.obstacles.size),
        "obstacles": len(terrain.obstacles),
        "pieces": sum(len(o.pieces) for o in terrain.obstacles),
        "config_s": t1 - t0,
        "terrain_s": t2 - t1,
        "estimate": {"memory_gb": est.memory / 1e9, "seconds": est.seconds, "pieces": est.pieces},
    }
    if spec["physics"]:
        from testbed.world.physics import World

        starts = start_poses(terrain.grid, cfg.robots, "opposite", np.random.default_rng(0))
        t3 = time.perf_counter()
        World(terrain, starts, SimConfig().world)
        out["physics_s"] = time.perf_counter() - t3
    out["peak_rss_gb"] = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024 / 1e9
    return out


def main(argv: list[str] | None = None) -> int:
    """Run the cases in subprocesses; print a table and write the JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=float, nargs="*", default=[100.0, 200.0])
    ap.add_argument("--file-cells", type=int, nargs="*", default=[1000, 4000])
    ap.add_argument("--robots", type=int, default=3)
    ap.add_argument("--physics", action="store_true", help="also build the MuJoCo model")
    ap.add_argument("--out", type=Path, default=Path("benchmarks/out/world_build.json"))
    ap.add_argument("--case", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.case:
        print(json.dumps(_case(json.loads(args.case))))
        return 0
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        specs = [{"size": s} for s in args.size]
        specs += [{"file": str(_file_world(c, Path(tmp)))} for c in args.file_cells]
        for spec in specs:
            spec.update(robots=args.robots, physics=args.physics)
            proc = subprocess.run(
                [sys.executable, "-m", "benchmarks.world_build", "--case", json.dumps(spec)],
                capture_output=True, text=True, check=True,
            )
            row = json.loads(proc.stdout.strip().splitlines()[-1])
            name = f"{row['size']:g} m generated" if "size" in row else (
                f"{Path(row['file']).stem} file"
            )
            row["case"] = name
            rows.append(row)
            est = row["estimate"]
            print(
                f"{name:22s} cells {row['cells']:>11,}  pieces {row['pieces']:>7,}  "
                f"terrain {row['terrain_s']:6.1f} s  physics {row.get('physics_s', 0):6.1f} s  "
                f"peak {row['peak_rss_gb']:5.2f} GB  (estimate {est['memory_gb']:.2f} GB, "
                f"{est['seconds']:.0f} s)",
                flush=True,
            )
    write_json_atomic(args.out, {"machine": platform.platform(), "cases": rows})
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
