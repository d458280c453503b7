"""Predictor speed: per-module latency of the shipped small 4CNet, end to end per method, and
prediction time per robot per planning cycle in 30 x 30 m trials.

    python -m benchmarks.predictor_speed [--repeats 5] [--threads 1] [--trial-time 30]
                                         [--out benchmarks/out/predictor_speed.json]

1. Modules of 4CNet (trajectory encoder, unet-reg prior, MPN at 1/2/4/30 steps, obstacle
   head, CN, and the shipped 4cnet's map network) at batch 1 and 6, model grid 64 x 64.
2. End to end on a 15 x 15 m robot map (150 x 150 at 0.1 m), batch 1 and 6 (robots), with
   the row and trajectory-token caches of the learned predictors switched off, so every
   call runs every network.
3. In the loop: a 30 x 30 m trial (sparse world, 3 robots, medium budget, `--trial-time`
   simulated seconds, no recording) per method; prediction wall time / (planning cycles x
   robots), and the row-cache hit share.
Targets: `4cnet` <= 50 ms at batch 1 and <= 30 ms per robot at batch 6;
<= 150 ms per robot per cycle on 30 x 30 m for `4cnet`, `aem` and `taem`. fp32; torch runs
``--threads`` threads (a study worker runs one).
"""

from __future__ import annotations

import argparse
import platform
import time
from pathlib import Path

import numpy as np
import torch

from predictor import registry
from predictor.consistency import sample, sample_steps
from predictor.forward import map_forward, mpn_cond, obstacle_logits, reg_forward
from predictor.fourcnet import MapNetFourCNet, MPNFourCNet
from testbed.core.runio import write_json_atomic


def _median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
    return 1e3 * float(np.median(times))


def _measure(
    p: MPNFourCNet, b: int, rng: np.random.Generator, repeats: int,
    m: MapNetFourCNet | None = None,
) -> dict[str, float]:
    """Return the latencies (ms) of every module of ``p`` (4cnet-cm) and of ``m``'s map
    network (4cnet) at batch ``b``."""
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
    if m is not None and m.map_net is not None:
        r["map_network"] = _median_ms(lambda: map_forward(m.map_net, m.traj, batch), repeats)
    return r


def end_to_end(names: list[str], b: int, repeats: int, rng: np.random.Generator) -> dict:
    """Return median ms per call of each predictor on ``b`` 15 x 15 m maps with its caches
    off (every call computes every network)."""
    world = rng.random((b, 150, 150), dtype=np.float32)
    wmask = rng.random((b, 150, 150)) > 0.6
    wtraj = (rng.random((b, 150, 150)) > 0.99).astype(np.float32)
    out = {}
    for name in names:
        pred = registry.make(name, None, resolution=0.1)
        if hasattr(pred, "CACHE_ROWS"):
            pred.CACHE_ROWS = 0  # no row or token cache: every call computes everything
        if hasattr(pred, "WINDOW_CACHE"):
            pred.WINDOW_CACHE = 0  # nor AEM's window cache (it empties after each level)
        times = []
        for _ in range(repeats + 1):
            t0 = time.perf_counter()
            pred.predict(world, wmask, wtraj)
            times.append(time.perf_counter() - t0)
        out[name] = 1e3 * float(np.median(times[1:]))  # the first call warms up
    return out


def in_loop(names: list[str], sim_time: float) -> dict:
    """Return per method: prediction ms per robot per planning cycle in a 30 x 30 m trial."""
    import dataclasses
    import tempfile

    from testbed.app.trial import Trial, TrialConfig
    from testbed.world.terrain import TerrainConfig

    out = {}
    for name in names:
        cfg = TrialConfig(
            predictor=name, max_time=sim_time, record=False, study="bench",
            terrain=dataclasses.replace(TerrainConfig(), size=(30.0, 30.0)),
        )
        with tempfile.TemporaryDirectory() as tmp:
            trial = Trial(cfg, Path(tmp))
            s = trial.run()
        rows = s["planning_cycles"] * cfg.robots
        pred = trial.predictor
        hits = getattr(pred, "cache_hits", 0)
        done = getattr(pred, "rows_predicted", 0)
        out[name] = {
            "ms_per_robot_cycle": 1e3 * s["timers"].get("prediction", 0.0) / max(1, rows),
            "planning_cycles": s["planning_cycles"],
            "cache_hit_share": hits / max(1, hits + done),
            "team_coverage": s["team_coverage"],
        }
        if hasattr(pred, "windows_reused"):  # AEM / T-AEM: windows served by the window cache
            used = pred.windows_reused + pred.windows_predicted
            out[name]["window_reuse_share"] = pred.windows_reused / max(1, used)
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--repeats", type=int, default=5)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--trial-time", type=float, default=30.0, help="simulated s per 30 m trial")
    ap.add_argument("--out", default="benchmarks/out/predictor_speed.json")
    args = ap.parse_args()
    torch.set_grad_enabled(False)
    torch.set_num_threads(args.threads)
    p = registry.make("4cnet-cm", resolution=15 / 64)
    m = registry.make("4cnet", resolution=15 / 64)  # the shipped pipeline's modules
    rows: dict[str, dict[str, float]] = {}
    rng = np.random.default_rng(0)
    for b in (1, 6):
        rows[f"batch_{b}"] = _measure(p, b, rng, args.repeats, m)
    keys = list(rows["batch_1"])
    print(f"{'4cnet module (ms)':>30} {'batch 1':>9} {'batch 6':>9}")
    for k in keys:
        print(f"{k:>30} {rows['batch_1'][k]:>9.1f} {rows['batch_6'][k]:>9.1f}")
    names = ["4cnet", "4cnet-sep", "4cnet-cm", "unet-reg", "aem", "taem", "inpaint"]
    e2e = {b: end_to_end(names, b, args.repeats, rng) for b in (1, 6)}
    print(f"\n{'end to end, 15 x 15 m (ms)':>30} {'batch 1':>9} {'batch 6':>9} {'per robot':>10}")
    for n in names:
        print(f"{n:>30} {e2e[1][n]:>9.1f} {e2e[6][n]:>9.1f} {e2e[6][n] / 6:>10.1f}")
    loop = in_loop(["4cnet", "aem", "taem"], args.trial_time)
    print(
        f"\n{'30 x 30 m trial':>30} {'ms/robot/cycle':>15} {'cycles':>7} {'cache hits':>11} "
        f"{'windows reused':>15}"
    )
    for n, r in loop.items():
        reuse = f"{100 * r['window_reuse_share']:>14.0f}%" if "window_reuse_share" in r else ""
        print(
            f"{n:>30} {r['ms_per_robot_cycle']:>15.1f} {r['planning_cycles']:>7d} "
            f"{100 * r['cache_hit_share']:>10.0f}% {reuse}"
        )
    targets = {
        "4cnet_batch1_ms<=50": e2e[1]["4cnet"] <= 50,
        "4cnet_batch6_per_robot_ms<=30": e2e[6]["4cnet"] / 6 <= 30,
        **{f"{n}_30m_ms_per_robot_cycle<=150": r["ms_per_robot_cycle"] <= 150
           for n, r in loop.items()},
    }
    print("\ntargets: " + ", ".join(f"{k} {'met' if v else 'NOT met'}" for k, v in targets.items()))
    out = Path(args.out)
    write_json_atomic(
        out,
        {
            "threads": args.threads,
            "cpu": platform.processor() or platform.machine(),
            "modules_4cnet": rows,
            "end_to_end_ms": {f"batch_{b}": e2e[b] for b in (1, 6)},
            "in_loop_30m": loop,
            "targets": targets,
        },
    )
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
