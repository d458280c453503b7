"""The ``fourcnet data`` commands: ``data generate``, ``data predicted`` and ``data info``.

`add_data_commands(subparsers)` adds them to the ``fourcnet`` parser (testbed/cli.py); each
sets ``func(namespace) -> exit code``. ``python -m predictor.data.cli data ...`` runs them
on their own. User mistakes raise `testbed.core.config.UserError` subclasses (exit code 2): a
dataset made with other settings is never replaced without ``--overwrite``, and ``info``
re-hashes every shard file against the manifest.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

from predictor.data.presets import PRESETS
from testbed.core.config import ConfigError, UserError


def _positive(flag: str, value: int | None, low: int) -> None:
    """Raise ConfigError naming ``flag`` when ``value`` is given and below ``low``."""
    if value is not None and value < low:
        raise ConfigError(f"{flag} = {value}; it must be at least {low}")


def _refuse_other_dataset(out: Path, key: str, count: int, what: str) -> None:
    """Raise DatasetError when `out` holds a dataset (or shards) made with other settings.

    `key` is the generation key of the new run (generator version, preset, seed), `count` its
    sample count; resuming the same generation is always allowed.
    """
    from predictor.data.store import MANIFEST, SHARD_RECORD, DatasetError

    why = None
    try:
        old = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        old = None
    if isinstance(old, dict):
        if old.get("key") != key:
            why = f"was made with other settings (seed {old.get('seed')!r})"
        elif old.get("counts", {}).get("total") != count:
            why = f"holds {old.get('counts', {}).get('total')!r} samples, not {count}"
    if why is None:
        for rec_path in sorted(out.glob(f"shard-*/{SHARD_RECORD}")):
            try:
                shard_key = json.loads(rec_path.read_text()).get("key")
            except (OSError, ValueError, AttributeError):
                continue  # unreadable: a damaged shard, rewritten by the resume anyway
            if shard_key != key:
                why = f"has shards made with other settings ({rec_path.parent.name})"
                break
    if why is not None:
        raise DatasetError(
            f"{what} {out} {why}; generating into it would replace its shards: use another "
            "--out, or --overwrite to replace it"
        )


def _cmd_generate(ns: argparse.Namespace) -> int:
    """Return 0 after generating a dataset as the flags say."""
    from predictor.data.generate import generate, generation_key
    from predictor.data.presets import get_preset
    from testbed.core.runio import ensure_dir

    _positive("--count", ns.count, 1)
    _positive("--seed", ns.seed, 0)
    _positive("--workers", ns.workers, 1)
    out = Path(ns.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a dataset directory")
    preset = get_preset(ns.preset)
    count = preset.count if ns.count is None else ns.count
    if not ns.overwrite and out.is_dir():
        _refuse_other_dataset(out, generation_key(preset, ns.seed), count, "dataset")
    ensure_dir(out, "--out")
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
    """Return 0 after printing a dataset's summary and checking every shard file's sha256.

    Raises DatasetError (exit code 2) naming the damaged files when any is missing or corrupt.
    """
    from predictor.data.store import (
        DatasetError,
        describe,
        load_manifest,
        regenerate_hint,
        shard_problems,
    )

    path = Path(ns.dir)
    print(describe(path))
    manifest = load_manifest(path)
    problems, checked = shard_problems(path, manifest)
    if problems:
        shown = "; ".join(problems[:3]) + ("; ..." if len(problems) > 3 else "")
        raise DatasetError(
            f"{len(problems)} of {checked} shard files of {path} are damaged: {shown}; "
            f"{regenerate_hint(manifest)}"
        )
    print(f"verified  {checked} shard files: every sha256 matches the manifest")
    return 0


def _cmd_predicted(ns: argparse.Namespace) -> int:
    """Return 0 after writing D_PM: ``--predictor``'s map for every sample of ``--data``."""
    from predictor import registry
    from predictor.data.predicted import generate_predicted
    from predictor.data.store import MANIFEST, DatasetError, MapDataset
    from testbed.core.runio import ensure_dir, sha256_file

    if ns.predictor not in registry.names() or ns.predictor == "oracle":
        names = [n for n in registry.names() if n != "oracle"]
        raise ConfigError(f"--predictor {ns.predictor!r}; choose one of {', '.join(names)}")
    ds = MapDataset(ns.data, "all")
    out = Path(ns.out)
    if out.resolve() == ds.path.resolve():
        raise ConfigError(f"--out {out} is the source dataset --data; choose another directory")
    res = ds.preset.world_size / ds.preset.cells
    pred = registry.make(ns.predictor, None, resolution=res, seed=ns.seed)
    name = str(getattr(pred, "name", type(pred).__name__))
    try:
        old = json.loads((out / MANIFEST).read_text())
    except (OSError, ValueError):
        old = None
    if isinstance(old, dict) and not ns.overwrite:
        src_sha = sha256_file(ds.path / MANIFEST)
        made_by = old.get("predictor", {}).get("name")
        if made_by != name or old.get("source", {}).get("manifest_sha256") != src_sha:
            raise DatasetError(
                f"{out} holds predictions by {made_by!r} of another or older source dataset; "
                "use another --out, or --overwrite to replace them"
            )
    ensure_dir(out, "--out")
    manifest = generate_predicted(ds, pred, out, progress=not ns.no_progress)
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
    gen.add_argument(
        "--overwrite",
        action="store_true",
        help="allow replacing a dataset in --out made with another seed, preset or count",
    )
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
    pm.add_argument(
        "--overwrite",
        action="store_true",
        help="allow replacing predictions in --out made by another predictor or source",
    )
    pm.set_defaults(func=_cmd_predicted)
    info = sub.add_parser(
        "info", help="print a dataset's manifest summary and verify every shard's sha256"
    )
    info.add_argument("dir", help="dataset directory")
    info.set_defaults(func=_cmd_info)
    return data


def main(argv: list[str] | None = None) -> int:
    """Return the exit code of ``data ...`` run as its own command line."""
    p = argparse.ArgumentParser(prog="fourcnet", description="fourcnet datasets")
    add_data_commands(p.add_subparsers(dest="command", required=True))
    ns = p.parse_args(argv)
    try:
        return int(ns.func(ns))
    except UserError as exc:
        print(f"fourcnet: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
