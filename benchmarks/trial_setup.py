"""Trial set-up time with and without the per-process terrain cache.

    python -m benchmarks.trial_setup [--world hilly-garden] [--sizes 15,30] [--seed 2]
        [--repeats 3] [--out benchmarks/out/trial_setup.json]

A study worker runs many trials on few terrains (Table II: 324 trials on six). Building a
`Trial` generates the terrain (heights and obstacle placement), builds each obstacle's convex
meshes, compiles the MuJoCo model and loads the predictor. For each size this times, in one
process: a cold `Trial` (cache emptied), then `--repeats` warm ones with other start layouts
and predictors on the same terrain, as a worker's next trials are; the figures are seconds
per set-up (warm: the best of the repeats, the machine is shared and noisy) and the split of
the cold one into terrain generation and the rest.
"""

from __future__ import annotations

import argparse
import platform
import time
from itertools import cycle, islice
from pathlib import Path
from tempfile import TemporaryDirectory

from testbed.app.trial import Trial
from testbed.app.worlds import trial_config
from testbed.core.runio import write_json_atomic
from testbed.world.terrain import clear_terrain_cache, generate_terrain

WARM = [("npe", "center"), ("oracle", "random"), ("4cnet", "opposite")]


def _setup(world: str, size: float, seed: int, predictor: str, layout: str, out: Path) -> float:
    """Return the seconds one `Trial` construction takes."""
    cfg = trial_config(
        {"world": world, "seed": seed, "terrain": {"size": [size, size]},
         "predictor": predictor, "layout": layout, "record": False}
    )
    t0 = time.perf_counter()
    Trial(cfg, out_root=out)
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--world", default="hilly-garden")
    ap.add_argument("--sizes", default="15,30")
    ap.add_argument("--seed", type=int, default=2)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/out/trial_setup.json")
    args = ap.parse_args()
    report: dict = {"machine": platform.machine(), "world": args.world, "seed": args.seed}
    print(f"{'size':>5} {'terrain s':>10} {'cold s':>8} {'warm s':>8} {'ratio':>6}")
    with TemporaryDirectory() as tmp:
        out = Path(tmp)
        for size in (float(s) for s in args.sizes.split(",")):
            cfg = trial_config({"world": args.world, "terrain": {"size": [size, size]}})
            t0 = time.perf_counter()
            generate_terrain(cfg.terrain, args.seed)  # uncached: the generation alone
            gen = time.perf_counter() - t0
            clear_terrain_cache()
            cold = _setup(args.world, size, args.seed, "npe", "opposite", out)
            warm = min(
                _setup(args.world, size, args.seed, p, lay, out)
                for p, lay in islice(cycle(WARM), max(1, args.repeats))
            )
            report[f"{size:g}"] = {
                "terrain_generation_s": gen,
                "cold_setup_s": cold,
                "warm_setup_s": warm,
                "cold_over_warm": cold / warm,
            }
            print(f"{size:>5g} {gen:>10.2f} {cold:>8.2f} {warm:>8.2f} {cold / warm:>6.2f}")
    path = Path(args.out)
    write_json_atomic(path, report)  # makes the folder
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
