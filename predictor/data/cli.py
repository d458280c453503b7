"""The ``fourcnet data`` commands: ``data generate`` and ``data info``.

`add_data_commands(subparsers)` adds them to the ``fourcnet`` parser (testbed/cli.py); each
sets ``func(namespace) -> exit code``. ``python -m predictor.data.cli data ...`` runs them
on their own.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

from predictor.data.presets import PRESETS


def _cmd_generate(ns: argparse.Namespace) -> int:
    """Return 0 after generating a dataset as the flags say."""
    from predictor.data.generate import generate

    manifest = generate(
        Path(ns.out),
        ns.preset,
        count=ns.count,
        seed=ns.seed,
        workers=ns.workers,
        resume=not ns.no_resume,
        progress=not ns.no_progress,
    )
    c = manifest["counts"]
    print(f"wrote {c['total']} samples (train {c['train']}, test {c['test']}) to {ns.out}")
    return 0


def _cmd_info(ns: argparse.Namespace) -> int:
    """Return 0 after printing a dataset's manifest summary (1 if it cannot be read)."""
    from predictor.data.store import DatasetError, describe

    try:
        print(describe(Path(ns.dir)))
    except DatasetError as exc:
        print(f"fourcnet data info: {exc}", file=sys.stderr)
        return 1
    return 0


def _cmd_predicted(ns: argparse.Namespace) -> int:
    from predictor import registry
    from predictor.data.predicted import generate_predicted
    from predictor.data.store import MapDataset

    ds = MapDataset(ns.data, "all")
    res = ds.preset.world_size / ds.preset.cells
    pred = registry.make(ns.predictor, None, resolution=res, seed=ns.seed)
    manifest = generate_predicted(ds, pred, ns.out, progress=not ns.no_progress)
    print(f"wrote {ns.out}: {manifest['counts']['total']} predicted maps by {ns.predictor}")
    return 0


def add_data_commands(subparsers: argparse._SubParsersAction) -> argparse.ArgumentParser:
    """Return the ``data`` parser after adding it (with ``generate`` and ``info``)."""
    data = subparsers.add_parser("data", help="generate or inspect map-prediction datasets")
    sub = data.add_subparsers(dest="data_command", required=True)
    gen = sub.add_parser(
        "generate",
        help="generate the map-trajectory dataset D_MT (resumable)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    gen.add_argument("--preset", choices=sorted(PRESETS), default="small", help="dataset preset")
    gen.add_argument(
        "--count", type=int, default=None, help="samples to write (None: the preset's count)"
    )
    gen.add_argument("--out", required=True, help="dataset directory")
    gen.add_argument("--seed", type=int, default=0, help="dataset seed (terrains, robots, split)")
    gen.add_argument(
        "--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes"
    )
    gen.add_argument(
        "--no-resume", action="store_true", help="rewrite every shard, even intact ones"
    )
    gen.add_argument("--no-progress", action="store_true", help="no size line or progress bar")
    gen.set_defaults(func=_cmd_generate)
    pm = sub.add_parser(
        "predicted",
        help="generate D_PM: a predictor's maps for every sample of a dataset (for the CN)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    pm.add_argument("--predictor", default="4cnet-mpn", help="registered predictor name")
    pm.add_argument("--data", required=True, help="source dataset directory (D_MT)")
    pm.add_argument("--out", required=True, help="D_PM directory")
    pm.add_argument("--seed", type=int, default=0, help="sampling seed of the predictor")
    pm.add_argument("--no-progress", action="store_true", help="no progress bar")
    pm.set_defaults(func=_cmd_predicted)
    info = sub.add_parser("info", help="print a dataset's manifest summary")
    info.add_argument("dir", help="dataset directory")
    info.set_defaults(func=_cmd_info)
    return data


def main(argv: list[str] | None = None) -> int:
    """Return the exit code of ``data ...`` run as its own command line."""
    p = argparse.ArgumentParser(prog="fourcnet", description="fourcnet datasets")
    add_data_commands(p.add_subparsers(dest="command", required=True))
    ns = p.parse_args(argv)
    return int(ns.func(ns))


if __name__ == "__main__":
    sys.exit(main())
