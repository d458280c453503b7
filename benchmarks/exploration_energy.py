"""Where the energy goes: coverage against the sweep limit for `oracle` and `npe`.

For each world preset, budget and predictor, runs the three start layouts over a few seeds
(3 robots, 15 x 15 m unless ``--size``) and reports: team coverage, the sweep limit (the most
the budgets could buy: initial view + 2 s x affordable path / area), efficiency (coverage /
limit), overlap (cells seen by more than one robot, % of the world), and the team's energy
split: climbing (Eq. 1's k term), spent re-seeing known ground (energy not matched by a fresh
swath), and spent on goals later abandoned, each in % of the energy used.

Run from the repository root::

    .venv/bin/python -m benchmarks.exploration_energy [--worlds sparse,garden] [--seeds 0,1]
        [--budgets low,medium,high] [--predictors oracle,npe] [--planner visibility]

Prints a table and writes JSON (default ``benchmarks/out/exploration_energy.json``).
"""

from __future__ import annotations

import argparse
import itertools
import platform
import tempfile
import time
from pathlib import Path

import numpy as np

from testbed.app.trial import Trial
from testbed.app.worlds import trial_config
from testbed.core.runio import write_json_atomic
from testbed.world.starts import LAYOUTS

DEFAULT_OUT = Path(__file__).resolve().parent / "out" / "exploration_energy.json"


def _csv(text: str) -> list[str]:
    return [v for v in text.split(",") if v]


def _planner_fields(items: list[str], parser: argparse.ArgumentParser) -> dict:
    """Return the nested PlannerConfig table of ``GROUP.FIELD=VALUE`` items, values parsed as
    TOML scalars."""
    import tomllib

    out: dict = {}
    for item in items:
        field, sep, value = item.partition("=")
        if not sep or not field:
            parser.error(f"--planning {item!r}: expected FIELD=VALUE, e.g. territory.mode=starts")
        try:
            parsed = tomllib.loads(f"v = {value}")["v"]
        except tomllib.TOMLDecodeError:
            parsed = value  # a bare word: a string choice such as starts
        *groups, name = field.split(".")
        table = out
        for group in groups:
            table = table.setdefault(group, {})
        table[name] = parsed
    return out


def run_cell(
    world: str,
    size: float,
    budget: str,
    predictor: str,
    seeds: list[int],
    planner_name: str,
    out_root: Path,
    planner: dict | None = None,
) -> dict:
    """Return the mean figures of one (world, budget, predictor) cell over layouts x seeds."""
    rows = []
    t0 = time.perf_counter()
    for seed, layout in itertools.product(seeds, LAYOUTS):
        cfg = trial_config(
            {
                "world": world,
                "predictor": predictor,
                "budget": budget,
                "layout": layout,
                "seed": seed,
                "record": False,
                "study": f"energy-{planner_name}",
                "terrain": {"size": [size, size]},
                "planner": planner_name,
                "planning": planner or {},
            }
        )
        rows.append(Trial(cfg, out_root=out_root).run())
    used = np.array([r["team_energy_used"] for r in rows])

    def share(key: str) -> float:
        return float(100 * np.mean([r["energy"][key] for r in rows] / np.maximum(used, 1e-9)))

    cov = np.array([r["team_coverage"] for r in rows])
    lim = np.array([r["sweep_limit"] for r in rows])
    return {
        "world": world,
        "size": f"{size:g}x{size:g}",
        "budget": budget,
        "predictor": predictor,
        "planner": planner_name,
        "trials": len(rows),
        "coverage": float(cov.mean()),
        "coverage_std": float(cov.std()),
        "sweep_limit": float(lim.mean()),
        "efficiency": float(np.mean(100 * cov / lim)),
        "overlap": float(np.mean([r["overlap"] for r in rows])),
        "energy_used": float(used.mean()),
        "climbing_pct": share("climbing"),
        "seen_ground_pct": share("seen_ground"),
        "abandoned_pct": share("abandoned_goals"),
        "wall_s": time.perf_counter() - t0,
    }


def main() -> None:
    """Run every cell, print a table and write the JSON report."""
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--worlds", default="sparse", help="comma-separated world presets")
    p.add_argument("--size", type=float, default=15.0, help="world edge in metres")
    p.add_argument("--budgets", default="low,medium,high")
    p.add_argument("--predictors", default="oracle,npe")
    p.add_argument("--seeds", default="0,1")
    p.add_argument(
        "--planner", default="visibility", help="planner name (fourcnet planners lists them)"
    )
    p.add_argument(
        "--planning",
        action="append",
        default=[],
        metavar="FIELD=VALUE",
        help="PlannerConfig field for every trial (repeatable), e.g. territory.mode=starts",
    )
    p.add_argument("--out", type=Path, default=DEFAULT_OUT, help="JSON report path")
    args = p.parse_args()
    planner = _planner_fields(args.planning, p)
    seeds = [int(s) for s in _csv(args.seeds)]
    rows = []
    cols = (
        "world",
        "size",
        "budget",
        "predictor",
        "coverage",
        "sweep_limit",
        "efficiency",
        "overlap",
        "climbing_pct",
        "seen_ground_pct",
        "abandoned_pct",
        "wall_s",
    )
    print("  ".join(f"{c:>11}" for c in cols))
    with tempfile.TemporaryDirectory() as tmp:
        for world, budget, pred in itertools.product(
            _csv(args.worlds), _csv(args.budgets), _csv(args.predictors)
        ):
            row = run_cell(
                world, args.size, budget, pred, seeds, args.planner, Path(tmp), planner
            )
            rows.append(row)
            print(
                "  ".join(
                    f"{row[c]:>11.1f}" if isinstance(row[c], float) else f"{row[c]:>11}"
                    for c in cols
                ),
                flush=True,
            )
    report = {
        "machine": {"python": platform.python_version(), "processor": platform.processor()},
        "seeds": seeds,
        "layouts": list(LAYOUTS),
        "planner": planner,
        "rows": rows,
    }
    write_json_atomic(args.out, report)
    print(f"wrote {args.out}")


if __name__ == "__main__":
    main()
