"""Dataset speed: samples/s of `predictor.data.generate` (small and paper presets) and of reading.

    python -m benchmarks.data_speed [--small-count 800] [--paper-count 48] [--workers 2]
                                    [--out benchmarks/out/data_speed.json]

For each preset: (a) the end-to-end rate of ``generate`` with ``--workers`` processes into
a temporary directory (shards shrunk so every worker has one; shard size does not change
sample bytes), (b) in-process per-map time split into terrain (`map_context`: Diamond-Square,
obstacle placement, inflation) and per-sample work (robot A* paths, CSP thinning, the
exploring robot's legs and LiDAR discs), (c) reading: open with sha256 verification and
random batches of 64 through `MapDataset.batch`. Prints a table and writes JSON, including
the projected time and size of the preset's full count.
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from predictor.data import MapDataset, generate
from predictor.data.presets import DataPreset, format_bytes
from predictor.data.samples import explore, map_context, other_robots
from predictor.presets import get_preset
from testbed.core.runio import write_json_atomic


def split_times(preset: DataPreset, maps: int, seed: int = 0) -> dict[str, float]:
    """Return mean seconds per terrain and per sample, measured in this process."""
    terrain = sample = 0.0
    n = 0
    for m in range(maps):
        t0 = time.perf_counter()
        ctx = map_context(preset, 1000 + m)
        t1 = time.perf_counter()
        for j in range(preset.samples_per_map):
            rng = np.random.default_rng([seed, m, j])
            other_robots(ctx, preset, rng, rng)
            explore(ctx, preset, rng)
            n += 1
        terrain += t1 - t0
        sample += time.perf_counter() - t1
    return {"terrain_s_per_map": terrain / maps, "sample_s": sample / n}


def measure(preset: DataPreset, count: int, workers: int) -> dict[str, float]:
    """Return generation and read figures for `count` samples of `preset`."""
    spm = preset.samples_per_map
    shard = max(spm, spm * ((count // max(workers, 1)) // spm))
    p = dataclasses.replace(preset, shard_size=min(shard, preset.shard_size))
    with tempfile.TemporaryDirectory(prefix="fourcnet-data-") as tmp:
        out = Path(tmp) / preset.name
        t0 = time.perf_counter()
        manifest = generate(out, p, count=count, seed=0, workers=workers, progress=False)
        gen = time.perf_counter() - t0
        size = sum(f.stat().st_size for f in out.rglob("*") if f.is_file())
        t0 = time.perf_counter()
        ds = MapDataset(out, split="all", verify=True)
        open_s = time.perf_counter() - t0
        rng = np.random.default_rng(0)
        t0 = time.perf_counter()
        reps = 20
        for _ in range(reps):
            ds.images(rng.integers(len(ds), size=64))
        read = reps * 64 / (time.perf_counter() - t0)
    r = {
        "count": count,
        "workers": workers,
        "shards": len(manifest["shards"]),
        "generate_s": gen,
        "samples_per_s": count / gen,
        "bytes": size,
        "bytes_per_sample": size / count,
        "open_verify_s": open_s,
        "read_images_samples_per_s": read,
        "full_count": preset.count,
        "full_projected_s": preset.count / (count / gen),
        "full_expected_bytes": preset.expected_bytes(),
    }
    r.update(split_times(preset, maps=3))
    return r


def main() -> None:
    """Run the benchmark and write its JSON."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--small-count", type=int, default=800, help="small-preset samples")
    ap.add_argument("--paper-count", type=int, default=48, help="paper-preset samples")
    ap.add_argument("--workers", type=int, default=2, help="generator processes")
    ap.add_argument("--out", default="benchmarks/out/data_speed.json")
    args = ap.parse_args()
    results = {
        "machine": platform.processor() or platform.machine(),
        "cpus": os.cpu_count(),
        "cases": {},
    }
    print(
        f"{'preset':>6} {'samples':>7} {'samples/s':>9} {'terrain s/map':>13} "
        f"{'s/sample':>8} {'B/sample':>8} {'read/s':>7} {'full count':>10} {'projected':>10} "
        f"{'size':>8}"
    )
    for name, count in (("small", args.small_count), ("paper", args.paper_count)):
        r = measure(get_preset(name).data, count, args.workers)
        results["cases"][name] = r
        print(
            f"{name:>6} {count:>7} {r['samples_per_s']:>9.2f} {r['terrain_s_per_map']:>13.2f} "
            f"{r['sample_s']:>8.3f} {r['bytes_per_sample']:>8.0f} "
            f"{r['read_images_samples_per_s']:>7.0f} {r['full_count']:>10} "
            f"{r['full_projected_s'] / 60:>7.1f} min {format_bytes(r['full_expected_bytes']):>8}"
        )
    out = Path(args.out)
    write_json_atomic(out, results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
