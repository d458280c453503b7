"""``fourcnet eval``: the Table I harness over a dataset split, and ``fourcnet build-db``.

    fourcnet eval --methods db,inpaint,unet-reg,4cnet --data data/small --split test \
        --csp 0.25,0.5,1.0 --out runs/out/eval/table1

writes ``samples.csv`` (one row per method x condition x sample), ``table.md`` (means +-
std, Friedman and Bonferroni-corrected Wilcoxon tests), ``stats.json`` and ``figure.png``
(Fig. 7 style) into ``--out``. Mistakes in the flags, a missing dataset, weights or DB
database raise `testbed.core.config.UserError` subclasses (one line, exit code 2).
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from predictor import evaluate, registry
from predictor.data.store import SPLITS, DatasetError
from testbed.core.config import ConfigError
from testbed.core.runio import ensure_dir


def add_eval_command(sub: argparse._SubParsersAction) -> None:
    """Add ``eval`` and ``build-db`` to the ``fourcnet`` command."""
    p = sub.add_parser("eval", help="evaluate predictors on a dataset split (Table I)")
    p.add_argument(
        "--methods", default="npe,inpaint,inpaint-ns", help="comma-separated predictor names"
    )
    p.add_argument("--data", default="data/small")
    p.add_argument(
        "--split",
        default="test",
        choices=SPLITS,
        help="test (Table I), val (calibration maps), heldout (both), train or all",
    )
    p.add_argument(
        "--weights-dir",
        default=None,
        help="folder of learned weights (default: the shipped assets/weights)",
    )
    p.add_argument("--csp", default="0.25,0.5,1.0", help="CSP values to evaluate")
    p.add_argument("--limit", type=int, default=None, help="first N samples of the split")
    p.add_argument(
        "--reference", default=None, help="method compared against each other one (Wilcoxon)"
    )
    p.add_argument("--out", default="runs/out/eval/table1")
    p.add_argument("--figure-samples", type=int, default=6)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--no-progress", action="store_true")
    p.set_defaults(func=run_eval_cmd)
    b = sub.add_parser("build-db", help="build the DB baseline's map database")
    b.add_argument("--data", default="data/small")
    b.add_argument("--count", type=int, default=5000, help="training maps kept (paper: 5000)")
    b.add_argument("--out", default=None, help="database file (default: DB's standard path)")
    b.set_defaults(func=run_build_db)


def run_build_db(ns: argparse.Namespace) -> int:
    """Build the DB database from the training split's ground-truth maps."""
    from predictor.baselines import DatabasePredictor
    from predictor.baselines.db import DEFAULT_DATABASE
    from predictor.data.store import MapDataset

    if ns.count < 1:
        raise ConfigError(f"--count = {ns.count}; keep at least 1 training map")
    out = Path(ns.out) if ns.out else DEFAULT_DATABASE
    if out.is_dir():
        raise ConfigError(f"--out {out} is a folder; give the database file (e.g. db.npz)")
    ensure_dir(out.parent, "--out")
    ds = MapDataset(ns.data, "train")
    if len(ds) == 0:
        raise DatasetError(f"{ns.data} has no training samples; regenerate it with more maps")
    b = ds.batch(np.arange(len(ds)))
    truth = np.asarray(b["truth"])
    # One reference per map: samples of the same map share their ground truth.
    _, first = np.unique(np.asarray(b["map_id"]), return_index=True)
    maps = truth[np.sort(first)][: ns.count]
    maps = maps.astype(np.float32) / 255.0 if maps.dtype == np.uint8 else maps
    DatabasePredictor.build(maps, out)
    print(f"wrote {out}: {len(maps)} training maps of {maps.shape[1]} x {maps.shape[2]}")
    return 0


def run_eval_cmd(ns: argparse.Namespace) -> int:
    """Run the Table I evaluation; return the exit code."""
    from predictor.data.store import MapDataset

    names, csps = _check_flags(ns)
    ds = MapDataset(ns.data, ns.split)
    n = len(ds) if ns.limit is None else min(ns.limit, len(ds))
    if n == 0:
        raise DatasetError(f"{ns.data} has no samples in split {ns.split!r}; pick another --split")
    for q in csps:
        if not any(abs(q - c) < 1e-9 for c in ds.csp):
            have = ", ".join(f"{c:g}" for c in ds.csp)
            raise ConfigError(f"--csp {q:g}: {ns.data} has trajectory images at CSP {have}")
    out = ensure_dir(Path(ns.out), "--out")
    b = ds.batch(np.arange(n))
    truth = _unit(b["truth"])
    mask = np.asarray(b["observed"], bool)
    trajs = np.asarray(b["trajectories"], bool)
    n_robots = np.asarray(b["n_robots"])
    cells = truth.shape[-1]
    resolution = ds.preset.world_size / cells

    def batch_fn(idx: np.ndarray, k: int):
        t = truth[idx]
        m = mask[idx]
        if k < 0:
            tr = np.zeros_like(t)
        else:
            tr = trajs[idx, ds.csp_index(csps[k])].astype(np.float32)
        return t, np.where(m, t, 0.0).astype(np.float32), m, tr

    methods = {
        m: registry.make(m, None, resolution=resolution, seed=ns.seed, weights=ns.weights_dir)
        for m in names
    }
    res = evaluate.run_eval(methods, batch_fn, n_robots, csps, progress=not ns.no_progress)
    conds = evaluate.conditions(n_robots, csps)
    evaluate.write_csv(
        res, ds.global_indices[:n], {c: ix for c, ix, _ in conds}, out / "samples.csv"
    )
    sig = evaluate.significance(res, ns.reference)
    table = evaluate.markdown_table(res, sig, "unobserved")
    table_map = evaluate.markdown_table(res, sig, "map")
    header = (
        f"# Table I — {ns.data} ({ns.split} split, {n} samples)\n\n"
        f"Command: `fourcnet eval --methods {ns.methods} --data {ns.data} --split "
        f"{ns.split} --csp {ns.csp}"
        + (f" --limit {ns.limit}" if ns.limit else "")
        + (f" --reference {ns.reference}" if ns.reference else "")
        + (f" --weights-dir {ns.weights_dir}" if ns.weights_dir else "")
        + "`\n\n"
    )
    (out / "table.md").write_text(header + table + "\n" + table_map)
    (out / "stats.json").write_text(json.dumps(sig, indent=2) + "\n")
    _figure(methods, batch_fn, conds, ns.figure_samples, out / "figure.png", csps, truth)
    print(table)
    print(f"wrote {out / 'table.md'}, {out / 'samples.csv'}, {out / 'figure.png'}")
    return 0


def _check_flags(ns: argparse.Namespace) -> tuple[list[str], tuple[float, ...]]:
    """Return (method names, CSP values) of the eval flags; raise ConfigError naming the flag."""
    names = [m.strip() for m in ns.methods.split(",") if m.strip()]
    if not names:
        raise ConfigError("--methods is empty; give comma-separated predictor names")
    choices = [m for m in registry.names() if m != "oracle"]  # the oracle needs a world
    for m in names:
        if m not in choices:
            raise ConfigError(
                f"--methods: unknown predictor {m!r}; choose from {', '.join(choices)}"
            )
    if len(set(names)) != len(names):
        raise ConfigError(f"--methods {ns.methods!r} names a method twice")
    if ns.reference is not None and ns.reference not in names:
        raise ConfigError(f"--reference {ns.reference!r} is not one of --methods {ns.methods!r}")
    try:
        csps = tuple(float(x) for x in ns.csp.split(",") if x.strip())
    except ValueError:
        raise ConfigError(f"--csp {ns.csp!r}: expected numbers like 0.25,0.5,1.0") from None
    if not csps or not all(0.0 <= q <= 1.0 for q in csps):  # also rejects NaN
        raise ConfigError(f"--csp {ns.csp!r}: give CSP values in [0, 1], e.g. 0.25,0.5,1.0")
    if ns.limit is not None and ns.limit < 1:
        raise ConfigError(f"--limit = {ns.limit}; evaluate at least 1 sample")
    if ns.figure_samples < 1:
        raise ConfigError(f"--figure-samples = {ns.figure_samples}; show at least 1 sample")
    return names, csps


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x)
    return x.astype(np.float32) / 255.0 if x.dtype == np.uint8 else x.astype(np.float32)


def _figure(methods, batch_fn, conds, k: int, path: Path, csps, truth) -> None:
    multi = [ix for label, ix, c in conds if c == len(csps) - 1]
    pool = multi[0] if multi else conds[0][1]
    idx = pool[np.linspace(0, len(pool) - 1, min(k, len(pool))).astype(int)]
    t, obs, m, tr = batch_fn(idx, len(csps) - 1 if multi else -1)
    preds = {name: meth.predict(obs, m, tr).image for name, meth in methods.items()}
    samples = [
        {
            "observed": obs[i],
            "mask": m[i],
            "trajectories": tr[i],
            "truth": t[i],
            **{name: p[i] for name, p in preds.items()},
        }
        for i in range(len(idx))
    ]
    evaluate.figure_grid(samples, list(methods), path)
