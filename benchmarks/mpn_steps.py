"""MPN quality against sampling steps and samples (the paper's future work is fewer steps).

    python -m benchmarks.mpn_steps [--n 100] [--out benchmarks/out/mpn_steps.json]

For the shipped ``4cnet`` MPN (without its obstacle head) and ``4cnet-paper``:
unobserved-region MSE, OIOU and FSIM on the first ``--n`` test samples (CSP 100 %) at 1, 2,
4, 8 and 30 steps with one sample, and at one step with the mean of 4 and 8 samples; plus
the wall time per sample.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np

from predictor import metrics
from predictor.data.store import MapDataset
from predictor.fourcnet import MPNFourCNet
from testbed.core.runio import write_json_atomic

SETTINGS = [(1, 1), (2, 1), (4, 1), (8, 1), (30, 1), (1, 4), (1, 8)]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default="data/small")
    ap.add_argument("--n", type=int, default=100)
    ap.add_argument("--out", default="benchmarks/out/mpn_steps.json")
    args = ap.parse_args()
    ds = MapDataset(args.data, "test")
    b = ds.images(np.arange(min(args.n, len(ds))), csp=1.0)
    truth, mask, traj = b["truth_image"], b["mask"], b["trajectory"].astype(np.float32)
    obs = np.where(mask, truth, 0.0).astype(np.float32)
    out: dict[str, dict[str, dict[str, float]]] = {}
    print(
        f"{'model':>12} {'steps':>5} {'K':>3} {'MSE':>8} {'OIOU':>6} {'FSIM':>6} {'ms/sample':>9}"
    )
    for name, stem in (("4cnet-cm", "mpn"), ("4cnet-paper", "mpn_paper")):
        out[name] = {}
        for steps, k in SETTINGS:
            p = MPNFourCNet(
                name,
                stem=stem,
                resolution=ds.preset.world_size / ds.preset.cells,
                use_cn=False,
                steps=steps,
                samples=k,
                obstacle_head=False,  # the MPN's own map: what the steps change
            )
            t0 = time.perf_counter()
            pred = p.predict(obs, mask, traj)
            dt = 1e3 * (time.perf_counter() - t0) / len(obs)
            v = metrics.evaluate(pred.image, truth, mask, traj, p.threshold)
            row = {m: float(np.nanmean(v[f"{m}_unobserved"])) for m in ("mse", "oiou", "fsim")}
            row["ms_per_sample"] = dt
            out[name][f"steps{steps}_k{k}"] = row
            print(
                f"{name:>12} {steps:>5} {k:>3} {row['mse']:>8.0f} {row['oiou']:>6.3f} "
                f"{row['fsim']:>6.3f} {dt:>9.1f}"
            )
    path = Path(args.out)
    write_json_atomic(path, {"n": len(obs), "results": out})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
