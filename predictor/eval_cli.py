"""``fourcnet eval``: the Table I harness over a dataset split, and ``fourcnet build-db``.

    fourcnet eval --methods db,inpaint,unet-reg,4cnet --data data/small --split test \
        --csp 0.25,0.5,1.0 --out runs/out/eval/table1

writes ``samples.csv`` (one row per method x condition x sample), ``table.md`` (means +-
std, Friedman and Bonferroni-corrected Wilcoxon tests), ``stats.json`` and ``figure.png``
(Fig. 7 style) into ``--out``. Mistakes in the flags, a missing dataset, weights or DB
database raise `testbed.core.config.UserError` subclasses (one line, exit code 2).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np

from predictor import evaluate, metrics, registry
from predictor.data.store import DatasetError
from testbed.core.config import ConfigError
from testbed.core.runio import ensure_dir

Split = Literal["test", "val", "heldout", "train", "all"]
"""Dataset splits (`predictor.data.store.SPLITS`; a test keeps the two equal)."""


@dataclass(frozen=True)
class EvalArgs:
    """The flags of ``fourcnet eval``."""

    methods: tuple[str, ...] = ("npe", "inpaint")
    """Predictor names, comma-separated (e.g. db,inpaint,unet-reg,4cnet; `fourcnet
    predictors` lists them)."""
    data: Path = Path("data/small")
    """Dataset folder (`fourcnet data generate`)."""
    split: Split = "test"
    """test (Table I), val (calibration maps), heldout (both), train or all."""
    weights_dir: Path | None = None
    """Folder of learned weights (None: $FOURCNET_WEIGHTS, else the shipped weights)."""
    csp: tuple[float, ...] = (0.25, 0.5, 1.0)
    """CSP values to evaluate, comma-separated."""
    limit: int | None = None
    """Evaluate the first N samples of the split (None: all)."""
    reference: str | None = None
    """Method compared against each other one (Wilcoxon; None: the first)."""
    out: Path = Path("runs/out/eval/table1")
    """Output folder: samples.csv, table.md, stats.json, figure.png."""
    figure_samples: int = 6
    """Samples shown in figure.png."""
    seed: int = 0
    """Seed of the sampling predictors."""
    device: Literal["auto", "cpu", "cuda"] = "auto"
    """Where the learned predictors run: auto (CUDA if torch sees a GPU), cpu or cuda."""
    progress: bool = True
    """Show a progress bar."""


@dataclass(frozen=True)
class BuildDbArgs:
    """The flags of ``fourcnet build-db``."""

    data: Path = Path("data/small")
    """Dataset whose training split's ground-truth maps make the database."""
    count: int = 5000
    """Training maps kept (paper: 5000)."""
    out: Path | None = None
    """Database file (None: db_small.npz in the weights folder, where predictor db reads
    it)."""


def main_eval(argv: list[str], prog: str = "fourcnet eval") -> int:
    """Run ``fourcnet eval`` with ``argv``; return the exit code."""
    from testbed.core.cli import parse

    args = parse(
        EvalArgs,
        argv,
        prog=prog,
        description="Evaluate predictors on a dataset split (paper Table I): samples.csv, "
        "table.md (means +- std, Friedman and Bonferroni-corrected Wilcoxon tests), stats.json "
        "and figure.png in --out.",
    )
    return run_eval_cmd(args)


def main_build_db(argv: list[str], prog: str = "fourcnet build-db") -> int:
    """Run ``fourcnet build-db`` with ``argv``; return the exit code."""
    from testbed.core.cli import parse

    args = parse(
        BuildDbArgs, argv, prog=prog, description="Build the DB baseline's map database."
    )
    return run_build_db(args)


def run_build_db(ns: BuildDbArgs) -> int:
    """Build the DB database from the training split's ground-truth maps."""
    from predictor.baselines import DatabasePredictor
    from predictor.baselines.db import default_database
    from predictor.data.store import MapDataset

    if ns.count < 1:
        raise ConfigError(f"--count = {ns.count}; keep at least 1 training map")
    out = Path(ns.out) if ns.out else default_database()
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


def run_eval_cmd(ns: EvalArgs) -> int:
    """Run the Table I evaluation; return the exit code."""
    from predictor.data.store import MapDataset

    names, csps = _check_flags(ns)
    from predictor.device import resolve_device

    device = str(resolve_device(ns.device))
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
        m: registry.make(
            m, None, resolution=resolution, seed=ns.seed, weights=ns.weights_dir, device=device
        )
        for m in names
    }
    res = evaluate.run_eval(
        methods, batch_fn, n_robots, csps, progress=ns.progress,
        near_radius_cells=metrics.NEAR_RADIUS_M / resolution,
    )
    conds = evaluate.conditions(n_robots, csps)
    evaluate.write_csv(
        res, ds.global_indices[:n], {c: ix for c, ix, _ in conds}, out / "samples.csv"
    )
    sig = evaluate.significance(res, ns.reference)
    table = evaluate.markdown_table(res, sig, "unobserved")
    table_map = evaluate.markdown_table(res, sig, "map")
    table_near = evaluate.markdown_table(res, sig, "near")
    header = (
        f"# Table I — {ns.data} ({ns.split} split, {n} samples)\n\n"
        f"Command: `fourcnet eval --methods {','.join(names)} --data {ns.data} --split "
        f"{ns.split} --csp {','.join(f'{q:g}' for q in csps)}"
        + (f" --limit {ns.limit}" if ns.limit else "")
        + (f" --reference {ns.reference}" if ns.reference else "")
        + (f" --weights-dir {ns.weights_dir}" if ns.weights_dir else "")
        + "`\n\n"
    )
    (out / "table.md").write_text(header + table + "\n" + table_near + "\n" + table_map)
    (out / "stats.json").write_text(json.dumps(sig, indent=2) + "\n")
    _figure(methods, batch_fn, conds, ns.figure_samples, out / "figure.png", ds.global_indices[:n])
    print(table)
    print(f"wrote {out / 'table.md'}, {out / 'samples.csv'}, {out / 'figure.png'}")
    return 0


def _check_flags(ns: EvalArgs) -> tuple[list[str], tuple[float, ...]]:
    """Return (method names, CSP values) of the eval flags; raise ConfigError naming the flag."""
    names = [m.strip() for m in ns.methods if m.strip()]
    if not names:
        raise ConfigError("--methods is empty; give comma-separated predictor names")
    for m in names:
        if m not in registry.names():
            raise ConfigError(f"--methods: {registry.PREDICTORS.unknown(m)}")
        if registry.needs_world(m):
            choices = [n for n in registry.names() if not registry.needs_world(n)]
            raise ConfigError(f"--methods: predictor {m!r} reads the world's ground truth "
                              f"(trials only); choose from {', '.join(choices)}")
    methods = ",".join(names)
    if len(set(names)) != len(names):
        raise ConfigError(f"--methods {methods!r} names a method twice")
    if ns.reference is not None and ns.reference not in names:
        raise ConfigError(f"--reference {ns.reference!r} is not one of --methods {methods!r}")
    csps = tuple(float(q) for q in ns.csp)
    shown = ",".join(f"{q:g}" for q in csps)
    if not csps or not all(0.0 <= q <= 1.0 for q in csps):  # also rejects NaN
        raise ConfigError(f"--csp {shown!r}: give CSP values in [0, 1], e.g. 0.25,0.5,1.0")
    if ns.limit is not None and ns.limit < 1:
        raise ConfigError(f"--limit = {ns.limit}; evaluate at least 1 sample")
    if ns.figure_samples < 1:
        raise ConfigError(f"--figure-samples = {ns.figure_samples}; show at least 1 sample")
    return names, csps


def _unit(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x)
    return x.astype(np.float32) / 255.0 if x.dtype == np.uint8 else x.astype(np.float32)


def _figure(methods, batch_fn, conds, k: int, path: Path, sample_ids: np.ndarray) -> None:
    """Write figure.png: ``k`` samples spread over the conditions, each labelled with its
    sample id, condition, observed share and every method's MSE / OIOU."""
    rows = evaluate.figure_rows(methods, batch_fn, conds, sample_ids, k)
    evaluate.figure_grid(rows, list(methods), path)
