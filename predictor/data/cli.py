"""The ``fourcnet data`` commands: ``data generate``, ``data predicted`` and ``data info``.

`main(argv, prog)` takes the command (``generate``, ``predicted`` or ``info``) as
``argv[0]`` and parses the rest from that command's frozen arguments dataclass
(`GenerateArgs`, `PredictedArgs`, `InfoArgs`) with `testbed.core.cli.parse`. User mistakes
raise `testbed.core.config.UserError` subclasses (exit code 2): a dataset made with other
settings is never replaced without ``--overwrite``, and ``info`` re-hashes every shard file
against the manifest.
"""

from __future__ import annotations

import json
import os
import sys
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Literal, get_args

from tyro.conf import Positional

from predictor.presets import DEFAULT_PRESET, PresetName
from testbed.core.config import ConfigError, UserError


@dataclass(frozen=True)
class GenerateArgs:
    """The flags of ``fourcnet data generate``."""

    out: Path
    """Dataset directory."""
    preset: PresetName = DEFAULT_PRESET
    """Preset whose dataset (D_MT) to generate (predictor.presets)."""
    family: str = "sparse"
    """World generator family of the terrains: sparse (the preset's own), garden, rocky, or
    mixed (generator parameters drawn per map) (predictor.data.families)."""
    count: int | None = None
    """Samples to write (None: the preset's count)."""
    seed: int = 0
    """Dataset seed (terrains, robots, split)."""
    workers: int = min(2, os.cpu_count() or 1)
    """Worker processes."""
    ray: str | None = None
    """Generate the shards as Ray tasks instead: 'auto' (a running cluster or a new local one)
    or a cluster address; every worker must see --out (a shared filesystem)."""
    resume: bool = True
    """Keep intact shards of the same generation; --no-resume rewrites every shard."""
    progress: bool = True
    """Print the size line and a progress bar."""
    overwrite: bool = False
    """Allow replacing a dataset in --out made with another seed, preset or count."""


MPNStem = Literal["mpn", "mpn_paper"]
"""The consistency MPNs whose own map ``data predicted --mpn-stem`` stores."""
MapStem = Literal["map_net", "map_net_ft"]
"""The map networks whose own map ``data predicted --map-stem`` stores."""
MPN_STEMS: tuple[str, ...] = get_args(MPNStem)
MAP_STEMS: tuple[str, ...] = get_args(MapStem)


@dataclass(frozen=True)
class PredictedArgs:
    """The flags of ``fourcnet data predicted``."""

    data: Path
    """Source dataset directory (D_MT)."""
    out: Path
    """D_PM directory."""
    predictor: str | None = None
    """Store this registered predictor's maps (not an oracle's); None: a network's own map
    (--mpn-stem or --map-stem)."""
    mpn_stem: MPNStem | None = None
    """Store this consistency MPN's own map (no obstacle head, no CN): what the paper's CN
    is trained on. None with neither --predictor nor --map-stem: mpn."""
    map_stem: MapStem | None = None
    """Store this map network's own map (no obstacle decisions, no CN)."""
    weights_dir: Path | None = None
    """Folder of learned weights (None: $FOURCNET_WEIGHTS, else the shipped weights)."""
    seed: int = 0
    """Sampling seed of the predictor."""
    progress: bool = True
    """Show a progress bar."""
    overwrite: bool = False
    """Allow replacing predictions in --out made by another predictor or source."""


@dataclass(frozen=True)
class InfoArgs:
    """The argument of ``fourcnet data info``."""

    dir: Positional[Path]
    """Dataset directory."""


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


def generate_cmd(ns: GenerateArgs) -> int:
    """Return 0 after generating a dataset as the flags say."""
    from predictor.data.families import with_family
    from predictor.data.generate import generate, generation_key
    from predictor.presets import get_preset
    from testbed.core.runio import ensure_dir

    _positive("--count", ns.count, 1)
    _positive("--seed", ns.seed, 0)
    _positive("--workers", ns.workers, 1)
    out = Path(ns.out)
    if out.exists() and not out.is_dir():
        raise ConfigError(f"--out {out} is a file; give a dataset directory")
    try:
        preset = with_family(get_preset(ns.preset).data, ns.family)
    except ConfigError as exc:
        raise ConfigError(f"--family: {exc}") from None
    count = preset.count if ns.count is None else ns.count
    if not ns.overwrite and out.is_dir():
        _refuse_other_dataset(out, generation_key(preset, ns.seed), count, "dataset")
    ensure_dir(out, "--out")
    manifest = generate(
        out,
        preset,
        count=ns.count,
        seed=ns.seed,
        workers=ns.workers,
        resume=ns.resume,
        progress=ns.progress,
        ray=ns.ray,
    )
    c = manifest["counts"]
    print(f"wrote {c['total']} samples (train {c['train']}, test {c['test']}) to {ns.out}")
    return 0


def info_cmd(ns: InfoArgs) -> int:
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


def _check_source(ns: PredictedArgs) -> None:
    """Raise ConfigError naming the flag when the predictor flags do not name one predictor
    that runs without the world's ground truth."""
    from predictor import registry

    given = [f for f, v in (("--predictor", ns.predictor), ("--mpn-stem", ns.mpn_stem),
                            ("--map-stem", ns.map_stem)) if v is not None]
    if len(given) > 1:
        raise ConfigError(f"{' and '.join(given)}: give one of them")
    if ns.predictor is not None and ns.predictor not in registry.names():
        raise ConfigError(f"--predictor: {registry.PREDICTORS.unknown(ns.predictor)}")
    if ns.predictor is not None and registry.needs_world(ns.predictor):
        names = [n for n in registry.names() if not registry.needs_world(n)]
        raise ConfigError(f"--predictor {ns.predictor!r} reads the world's ground truth "
                          f"(trials only); choose one of {', '.join(names)}")
    if ns.mpn_stem is not None and ns.mpn_stem not in MPN_STEMS:
        raise ConfigError(f"--mpn-stem {ns.mpn_stem!r}; choose one of {', '.join(MPN_STEMS)}")
    if ns.map_stem is not None and ns.map_stem not in MAP_STEMS:
        raise ConfigError(f"--map-stem {ns.map_stem!r}; choose one of {', '.join(MAP_STEMS)}")


def _predictor_of(ns: PredictedArgs, resolution: float):
    """Return the predictor whose maps D_PM stores (`_check_source` passed): ``--predictor``,
    or a network's own map (``--mpn-stem``, ``--map-stem``; without any of the three, the MPN
    mpn's)."""
    from predictor import registry

    if ns.predictor is not None:
        return registry.make(ns.predictor, None, resolution=resolution, seed=ns.seed,
                             weights=ns.weights_dir)
    from predictor.fourcnet import MapNetFourCNet, MPNFourCNet

    if ns.map_stem is not None:
        return MapNetFourCNet(ns.map_stem, resolution=resolution, seed=ns.seed, use_cn=False,
                              map_stem=ns.map_stem, obstacle_decisions=False,
                              root=ns.weights_dir)
    stem = ns.mpn_stem or "mpn"
    return MPNFourCNet(stem, resolution=resolution, seed=ns.seed, use_cn=False, stem=stem,
                       obstacle_head=False, root=ns.weights_dir)


def predicted_cmd(ns: PredictedArgs) -> int:
    """Return 0 after writing D_PM: the chosen predictor's map for every sample of
    ``--data``."""
    from predictor.data.predicted import generate_predicted
    from predictor.data.store import MANIFEST, DatasetError, MapDataset
    from testbed.core.runio import ensure_dir, sha256_file

    _check_source(ns)
    ds = MapDataset(ns.data, "all")
    out = Path(ns.out)
    if out.resolve() == ds.path.resolve():
        raise ConfigError(f"--out {out} is the source dataset --data; choose another directory")
    res = ds.preset.world_size / ds.preset.cells
    pred = _predictor_of(ns, res)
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
    manifest = generate_predicted(ds, pred, out, progress=ns.progress)
    print(f"wrote {ns.out}: {manifest['counts']['total']} predicted maps by {name}")
    return 0


# command -> (arguments dataclass, function, one-line help)
COMMANDS: dict[str, tuple[type, Callable, str]] = {
    "generate": (
        GenerateArgs,
        generate_cmd,
        "generate the map-trajectory dataset D_MT (resumable; same preset, count and seed, "
        "same bytes)",
    ),
    "predicted": (
        PredictedArgs,
        predicted_cmd,
        "generate D_PM: a predictor's map for every sample of a dataset (for the CN)",
    ),
    "info": (InfoArgs, info_cmd, "print a dataset's summary and verify every shard's sha256"),
}


def usage(prog: str, commands: dict[str, tuple[type, Callable, str]] | None = None) -> str:
    """Return the text of ``fourcnet data --help``: usage and the commands."""
    commands = COMMANDS if commands is None else commands
    return "\n".join(
        [
            f"usage: {prog} [-h] {{{','.join(commands)}}} ...",
            "",
            "Generate or inspect map-prediction datasets.",
            "",
            "commands:",
            *(f"  {name:<11}  {line}" for name, (_, _, line) in commands.items()),
            "",
            f"`{prog} COMMAND --help` shows a command's typed flags and their defaults.",
        ]
    )


def main(
    argv: list[str],
    prog: str = "fourcnet data",
    extra: dict[str, tuple[type, Callable, str]] | None = None,
) -> int:
    """Run ``fourcnet data COMMAND ...`` (``argv[0]`` is the command); return the exit code.

    ``extra`` adds commands a higher layer owns (``from-trials`` runs trials, so it lives in
    `testbed.app.trial_data`), as ``{name: (arguments class, run function, help line)}``.
    """
    from testbed.core.cli import dispatch

    commands = {**COMMANDS, **(extra or {})}
    return dispatch(argv, prog, commands, usage(prog, commands),
                    describe=lambda cls, line: line[0].upper() + line[1:])


if __name__ == "__main__":
    try:
        sys.exit(main(sys.argv[1:], "python -m predictor.data.cli"))
    except UserError as exc:
        print(f"predictor.data.cli: error: {exc}", file=sys.stderr)
        sys.exit(2)
