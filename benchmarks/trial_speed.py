"""Trial speed: wall time and real-time factor of default trials, split by stage.

    python -m benchmarks.trial_speed [--seeds 3] [--out benchmarks/out/trial_speed.json]

Runs the default trial (15 x 15 m, 3 robots, medium budget, recording on) for `npe` and
`oracle` over a few seeds and reports physics, sensing/mapping, comms, prediction,
planning (frontiers + utility + A*) and logging wall time, and planning per robot per cycle.
"""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

import numpy as np

from testbed.app.trial import Trial, TrialConfig
from testbed.core.runio import write_json_atomic

STAGES = ("physics", "sensing", "comms", "prediction", "planning", "logging")


def measure(predictor: str, seeds: int) -> dict[str, float]:
    """Return mean stage times (s), wall time, RTF and planning ms per robot per cycle."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        for seed in range(seeds):
            s = Trial(TrialConfig(seed=seed, predictor=predictor), Path(tmp)).run()
            t = s["timers"]
            rows.append(
                {
                    **{k: t.get(k, 0.0) for k in STAGES},
                    "wall": s["wall_time"],
                    "sim_time": s["sim_time"],
                    "rtf": s["real_time_factor"],
                    "coverage": s["team_coverage"],
                    "planning_ms_per_robot_cycle": 1e3
                    * t.get("planning", 0.0)
                    / max(1, s["planning_cycles"] * len(s["robots"])),
                }
            )
    return {k: float(np.mean([r[k] for r in rows])) for k in rows[0]}


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    ap.add_argument("--out", default="benchmarks/out/trial_speed.json")
    args = ap.parse_args()
    results = {"seeds": args.seeds, "methods": {}}
    head = " ".join(f"{k:>10}" for k in STAGES)
    print(f"{'method':>8} {'sim s':>6} {'wall s':>7} {'RTF':>6} {head} {'plan ms/robot':>14}")
    for pred in ("npe", "oracle"):
        r = measure(pred, args.seeds)
        results["methods"][pred] = r
        stages = " ".join(f"{r[k]:>10.2f}" for k in STAGES)
        print(
            f"{pred:>8} {r['sim_time']:>6.1f} {r['wall']:>7.2f} {r['rtf']:>5.1f}x {stages} "
            f"{r['planning_ms_per_robot_cycle']:>14.1f}"
        )
    out = Path(args.out)
    write_json_atomic(out, results)
    print(f"wrote {out}")


if __name__ == "__main__":
    main()
