"""Predictor speed: per-module latency of the shipped small 4CNet (paper Table V layout).

    python -m benchmarks.predictor_speed [--repeats 5] [--out benchmarks/out/predictor_speed.json]

Times the trajectory encoder, the MPN at 1, 2, 4 and 30 sampling steps, the obstacle head,
the CN, and the end-to-end ``4cnet`` predictor on a 15 x 15 m robot map (150 x 150 at
0.1 m, resampled to 64 x 64), at batch 1 and 6 (robots), fp32, median of ``--repeats``.
Also inpaint and DB if available. Target for ``small``: end-to-end under 150 ms per robot.
"""

from __future__ import annotations

import argparse
import time
from pathlib import Path

import numpy as np
import torch

from predictor import registry
from predictor.consistency import sample, sample_steps
from predictor.forward import mpn_cond, obstacle_logits, reg_forward
from predictor.learned import FourCNet
from testbed.core.runio import write_json_atomic


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def _measure(p: FourCNet, b: int, rng: np.random.Generator, repeats: int) -> dict[str, float]:
    """Return the latencies (ms) of every module at batch ``b``."""
    s = 64
    obs = torch.from_numpy(rng.random((b, 1, s, s), dtype=np.float32))
    mask = (torch.from_numpy(rng.random((b, 1, s, s))) > 0.6).float()
    traj = (torch.from_numpy(rng.random((b, 1, s, s))) > 0.97).float()
    batch = {"observed": obs * mask, "mask": mask, "traj": traj}
    _, tokens = p.traj(traj)
    prior = reg_forward(p.prior_net, p.traj, batch) if p.prior_net is not None else None
    cond = mpn_cond(batch, prior)
    r = {"trajectory_encoder": _median_ms(lambda: p.traj(traj), repeats)}
    if p.prior_net is not None:
        r["unet_reg_prior"] = _median_ms(lambda: reg_forward(p.prior_net, p.traj, batch), repeats)
    for steps in (1, 2, 4, 30):
        r[f"mpn_{steps}_steps"] = _median_ms(
            lambda steps=steps: sample(
                p.mpn, cond, tokens, 2 * batch["observed"] - 1, mask, sample_steps(steps)
            ),
            max(1, repeats // 2),
        )
    if p.head is not None:
        r["obstacle_head"] = _median_ms(lambda: obstacle_logits(p.head, p.traj, batch), repeats)
    if p.cn is not None:
        x = torch.cat([obs, traj, mask], 1)
        r["cn"] = _median_ms(lambda: p.cn(x), repeats)
    world = rng.random((b, 150, 150), dtype=np.float32)
    wmask = rng.random((b, 150, 150)) > 0.6
    wtraj = np.zeros((b, 150, 150), np.float32)
    for name in ("4cnet", "unet-reg", "inpaint"):
        try:
            pred = registry.make(name, None, resolution=0.1)
        except Exception as exc:  # weights not trained yet: report, do not fake
            r[f"end_to_end_{name}"] = float("nan")
            print(f"skip {name}: {exc}")
            continue
        r[f"end_to_end_{name}"] = _median_ms(
            lambda pred=pred: pred.predict(world, wmask, wtraj), repeats
        )
    r["end_to_end_4cnet_per_robot"] = r["end_to_end_4cnet"] / b
    return r


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--out", default="benchmarks/out/predictor_speed.json")
    args = ap.parse_args()
    torch.set_grad_enabled(False)
    p = FourCNet(resolution=15 / 64)
    rows: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(0)
    for b in (1, 6):
        rows[f"batch_{b}"] = _measure(p, b, rng, args.repeats)
    keys = list(rows["batch_1"])
    print(f"{'module (ms)':>30} {'batch 1':>9} {'batch 6':>9}")
    for k in keys:
        print(f"{k:>30} {rows['batch_1'][k]:>9.1f} {rows['batch_6'][k]:>9.1f}")
    out = Path(args.out)
    write_json_atomic(out, {"threads": torch.get_num_threads(), "samples": p.samples, "rows": rows})
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
