"""``fourcnet train NET``: train one network and write its weights + sidecar.

Order: ``cmtp`` (trajectory encoder) first, then ``reg`` / ``aem`` / ``taem`` / ``mpn`` (which
use the frozen trajectory encoder; ``mpn --variant 4cnet`` also uses unet-reg), then
``data predicted`` (D_PM from the MPN) and ``cn``. Each network is a `NetSpec`
(`predictor.train.specs`) run through one loop: stage its inputs, fit, calibrate on the
validation maps, save once. Each run has its own folder,
``runs/out/train/<name>_<preset>__<time>/`` (or ``--run-dir``): checkpoint, loss curves and
``weights/``, which starts with copies of the networks it needs from ``--weights-dir``
(default: `testbed.core.resources.weights_dir`) and receives
``<name>_<preset>.safetensors`` + sidecar. Only ``--promote`` copies the result into
``--weights-dir``; without it the weights there, the shipped ones included, stay
byte-identical.

``--device`` picks CPU or GPU and ``--precision`` the autocast (both ``auto`` by default:
CUDA when torch sees one; bf16 where the device computes it natively). Under
``torchrun --nproc-per-node N`` the same command trains with N processes (DDP,
`predictor.train.loop`): rank 0 picks the run folder, writes checkpoints, curves, weights and
sidecar and promotes; the others train on their shards and wait for it.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import platform
import shutil
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from tyro.conf import Positional

from predictor.presets import DEFAULT_PRESET, PresetName, get_preset
from predictor.train.loop import DeviceName, Precision
from predictor.train.specs import SPECS, Job, LossName, NetName, NetSpec, mpn_predictor
from predictor.weights import WeightsError
from testbed.core.config import ConfigError
from testbed.core.resources import weights_dir
from testbed.core.runio import ensure_dir

TRAIN_ROOT = Path("runs/out/train")  # default parent of run folders


@dataclass(frozen=True)
class TrainArgs:
    """The flags of ``fourcnet train NET``."""

    net: Positional[NetName]
    """Network to train: cmtp, reg, mpn, cn, aem, taem, obstacle (4cnet-cm's obstacle head) or map
    (4cnet's map network: map and obstacle decisions in one pass)."""
    preset: PresetName = DEFAULT_PRESET
    """Preset: the map grid and every network's architecture (predictor.presets)."""
    data: Path = Path("data/small")
    """Dataset folder D_MT (`fourcnet data generate`)."""
    pm_data: Path = Path("data/small-pm")
    """D_PM folder, the MPN's predicted maps (`fourcnet data predicted`): cn only."""
    steps: int | None = None
    """Optimiser steps (None: the network's; `fourcnet train NET --help` shows NET's)."""
    batch: int | None = None
    """Samples per step (None: the network's default)."""
    lr: float | None = None
    """Adam learning rate (None: the network's default)."""
    seed: int = 0
    """Seed of initialisation, batches, noise and the calibration predictor."""
    minutes: float = 0.0
    """Wall-clock limit in minutes (0 = none); the run stops with a checkpoint."""
    val_every: int = 500
    """Steps between held-out evaluations, logged as val_* in loss.csv and drawn in loss.png
    (0 = never): CMTP's retrieval; for the others their loss on the first 128 validation
    samples (the MPN: its one-step map's masked MSE, beside its prior's)."""
    device: DeviceName = "auto"
    """auto (CUDA if torch sees a GPU, else CPU), cpu or cuda; under torchrun each process
    takes the GPU of its local rank."""
    precision: Precision = "auto"
    """Autocast: auto (bf16 on CUDA with bf16 and on AVX512-BF16/AMX CPUs, else fp32), fp32 or
    bf16 (--no-bf16 still means fp32)."""
    variant: Literal["4cnet", "paper"] = "4cnet"
    """mpn: 4cnet (refines a unet-reg prior) or paper (the paper's recipe)."""
    loss: LossName | None = None
    """mpn: consistency distance (None: mse for 4cnet, lpips-sobel for paper)."""
    channels: tuple[int, ...] | None = None
    """mpn ablation: U-Net channels per level, e.g. 32,32,64,64 (its length = the depth)."""
    cond: Literal["cross", "concat", "none"] | None = None
    """mpn ablation: trajectory conditioning (none = no trajectory encoder)."""
    cn_depth: int | None = None
    """cn ablation: conv blocks per side (None: the preset's)."""
    finetune: bool = False
    """map: fine-tune map_net (read from the weights folder) into map_net_ft, the map network
    of predictor 4cnet (e.g. on another world family's maps mixed in)."""
    finetune_from: Literal["map_net", "map_net_ft"] = "map_net"
    """map --finetune: the weights the fine-tune starts from (map_net_ft continues the
    shipped fine-tune; the result is map_net_ft either way)."""
    edge_weight: float = 0.0
    """map: weight of a Sobel edge term (mean |Sobel(map) - Sobel(truth)| over the
    unobserved cells, Eq. 12's edge loss on [0, 1] maps) added to the map network's loss."""
    near_weight: float = 0.0
    """map: weight of a second obstacle term, BCE + Dice over the unobserved cells within
    2 m of observed ones (`metrics.NEAR_RADIUS_M`), where predicted obstacles pay in the
    exploration loop."""
    calibrate_only: bool = False
    """reg/mpn/aem/taem/obstacle/map: refit the weights' threshold and metrics on val; no
    training."""
    run_dir: Path | None = None
    """Run folder (None: a new runs/out/train/<name>_<preset>__<time>/)."""
    resume: bool = False
    """Continue from the run's checkpoint (without --run-dir: this network's latest run)."""
    weights_dir: Path | None = None
    """Networks this one needs are read from here; --promote writes the result here (None:
    $FOURCNET_WEIGHTS, else the shipped weights)."""
    promote: bool = False
    """Copy the trained weights into --weights-dir (otherwise they stay in the run folder)."""
    limit: int | None = None
    """Use only the first N training samples."""
    mix: tuple[Path, ...] = ()
    """Map-trajectory datasets whose training samples join the training data (e.g. in-loop
    samples from `fourcnet data from-trials`, or D_MT of another family: data/garden
    data/trials); validation stays on the main dataset's maps."""
    mix_repeat: tuple[int, ...] = (1,)
    """How many times each mix dataset's samples are repeated (weights them up): one value
    for all of them or one per dataset."""


def _description() -> str:
    """Return the help's description: one paragraph per network, from its spec."""
    rows = [
        f"{s.net}: {s.help}; {s.dataset}, by default {s.steps} steps of {s.batch}, lr {s.lr:g}."
        for s in SPECS.values()
    ]
    head = (
        "Train one network into its run folder (--promote: also into --weights-dir). "
        "Train cmtp first, cn after `fourcnet data predicted`."
    )
    return "\n\n".join([head, *rows])


def main(argv: list[str], prog: str = "fourcnet train") -> int:
    """Run ``fourcnet train`` with ``argv`` (NET first); return the exit code.

    ``fourcnet train NET --help`` shows NET's defaults for --steps, --batch and --lr.
    """
    from testbed.core.cli import parse

    argv = legacy_precision(argv)
    default = None
    if argv and argv[0] in SPECS:  # NET's own defaults in its help
        s = SPECS[argv[0]]
        default = TrainArgs(s.net, steps=s.steps, batch=s.batch, lr=s.lr)  # type: ignore[arg-type]
    args = parse(TrainArgs, argv, prog=prog, description=_description(), default=default)
    return train(args)


def legacy_precision(argv: list[str]) -> list[str]:
    """Return ``argv`` with the earlier ``--no-bf16`` / ``--bf16`` flags spelt as
    ``--precision fp32`` / ``--precision bf16``."""
    alias = {"--no-bf16": ["--precision", "fp32"], "--bf16": ["--precision", "bf16"]}
    return [part for a in argv for part in alias.get(a, [a])]


# ------------------------------------------------------------------------------ checks
def check_flags(args: TrainArgs, spec: NetSpec) -> None:
    """Raise ConfigError naming the first flag that cannot work for ``args.net``."""
    for flag, v in (("--steps", args.steps), ("--batch", args.batch), ("--limit", args.limit)):
        if v is not None and v < 1:
            raise ConfigError(f"{flag} = {v}; it must be at least 1")
    if args.cn_depth is not None and args.cn_depth < 1:
        raise ConfigError(f"--cn-depth = {args.cn_depth}; it must be at least 1")
    if args.channels is not None and (not args.channels or min(args.channels) < 1):
        raise ConfigError(
            f"--channels {','.join(map(str, args.channels))!r}: give positive integers, "
            "e.g. 32,32,64,64"
        )
    if args.calibrate_only and spec.calibration is None:
        able = [s.net for s in SPECS.values() if s.calibration is not None]
        raise ConfigError(
            f"--calibrate-only applies to {', '.join(able[:-1])} and {able[-1]}, not {spec.net}"
        )
    if args.mix:
        mix_repeats(args)
    if args.finetune and spec.net != "map":
        raise ConfigError(f"--finetune applies to map, not {spec.net}")
    if args.finetune_from != "map_net" and not args.finetune:
        raise ConfigError("--finetune-from applies with --finetune; add --finetune")
    if args.edge_weight < 0 or not math.isfinite(args.edge_weight):
        raise ConfigError(f"--edge-weight = {args.edge_weight}: give a finite value >= 0")
    if args.edge_weight and spec.net != "map":
        raise ConfigError(f"--edge-weight applies to map, not {spec.net}")
    if args.near_weight < 0 or not math.isfinite(args.near_weight):
        raise ConfigError(f"--near-weight = {args.near_weight}: give a finite value >= 0")
    if args.near_weight and spec.net != "map":
        raise ConfigError(f"--near-weight applies to map, not {spec.net}")
    for name in ("loss", "channels", "cond", "cn_depth"):  # None = not given
        if getattr(args, name) is not None and name not in spec.flags:
            users = [s.net for s in SPECS.values() if name in s.flags]
            raise ConfigError(
                f"--{name.replace('_', '-')} applies to {' and '.join(users)}, not {spec.net}"
            )


def _source_data(args: TrainArgs, spec: NetSpec) -> Path:
    return args.pm_data if spec.dataset == "D_PM" else args.data


def needs_of(args: TrainArgs, spec: NetSpec, stem: str) -> tuple[str, ...]:
    """Return the weights training ``stem`` reads: the spec's, with a fine-tune's start
    (``--finetune-from``) in place of map_net."""
    needs = spec.needs[stem]
    if stem == "map_net_ft":
        needs = tuple(args.finetune_from if n == "map_net" else n for n in needs)
    return needs


def check_inputs(args: TrainArgs, spec: NetSpec, stem: str, source: Path) -> None:
    """Raise DatasetError or WeightsError naming the missing dataset or network and the
    command that makes it."""
    from predictor.data.store import load_manifest
    from predictor.presets import WEIGHTS

    load_manifest(_source_data(args, spec))
    for need in needs_of(args, spec, stem):
        path = source / f"{need}_{args.preset}.safetensors"
        if not path.is_file():
            raise WeightsError(
                f"training {stem} needs {path}, which does not exist; train it first with "
                f"`fourcnet train {WEIGHTS[need]} --weights-dir {source} --promote`"
            )


# ------------------------------------------------------------------------------ folders
def run_folder(args: TrainArgs, stem: str) -> Path:
    """Return the run folder: ``--run-dir``, the latest earlier run (``--resume``), or a new
    ``runs/out/train/<stem>_<preset>__<YYYYmmdd-HHMMSS>``; refuse to train over a checkpoint."""
    prefix = f"{stem}_{args.preset}__"
    if args.run_dir is not None:
        run_dir = Path(args.run_dir)
    elif args.resume:
        runs = sorted(p.parent for p in TRAIN_ROOT.glob(f"{prefix}*/checkpoint.pt"))
        if not runs:
            raise ConfigError(
                f"--resume: no earlier run of {stem}_{args.preset} under {TRAIN_ROOT}; "
                "give its --run-dir"
            )
        run_dir = runs[-1]
    else:
        run_dir = TRAIN_ROOT / f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}"
        k = 1
        while run_dir.exists():  # two runs in one second
            k += 1
            run_dir = TRAIN_ROOT / f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}-{k}"
    if (run_dir / "checkpoint.pt").is_file() and not (args.resume or args.calibrate_only):
        raise ConfigError(
            f"--run-dir {run_dir} holds a checkpoint of an earlier run; use --resume to "
            "continue it, or another --run-dir"
        )
    return ensure_dir(run_dir, "--run-dir")


def stage_weights(source: Path, dest: Path, stems: tuple[str, ...], preset: str) -> Path:
    """Return ``dest`` after copying weights ``stems`` of ``preset`` (tensor file and sidecar,
    where they exist) from ``source``; files already in ``dest`` are kept."""
    ensure_dir(dest, "--run-dir")
    for stem in stems:
        for suffix in (".safetensors", ".json"):
            src, dst = source / f"{stem}_{preset}{suffix}", dest / f"{stem}_{preset}{suffix}"
            if src.is_file() and not dst.exists():
                shutil.copy2(src, dst)
    return dest


def promote(wdir: Path, dest: Path, stem: str) -> list[Path]:
    """Return the files copied from the run's weights folder ``wdir`` into ``dest`` (tensor
    file, loss curve, then the sidecar, each through a temporary file and a rename)."""
    dest = ensure_dir(dest, "--weights-dir")
    copied = []
    for suffix in (".safetensors", "_loss.png", ".json"):  # the sidecar (with the hash) last
        src = wdir / f"{stem}{suffix}"
        if not src.is_file():
            continue
        tmp = dest / f".{stem}{suffix}.tmp-{os.getpid()}"
        try:
            shutil.copy2(src, tmp)
            os.replace(tmp, dest / src.name)
        except BaseException:
            tmp.unlink(missing_ok=True)
            raise
        copied.append(dest / src.name)
    return copied


# ------------------------------------------------------------------------------ the loop
def train(args: TrainArgs) -> int:
    """Train (or, with --calibrate-only, recalibrate) ``args.net`` as its spec says, into
    its run folder (``--promote``: also into --weights-dir); return the exit code.

    Under torchrun every process runs this; see the module docstring."""
    from predictor.train.loop import distributed

    with distributed(args.device):
        return _train(args)


def _train(args: TrainArgs) -> int:
    from predictor.train.loop import (
        TrainConfig,
        current_dist,
        on_main,
        resolve_device,
        resolve_precision,
    )

    spec = SPECS[args.net]
    check_flags(args, spec)
    dist = current_dist()
    device = resolve_device(args.device, dist.local_rank)
    resolve_precision(args.precision, device)  # a bf16 request on a GPU without it: now
    preset = get_preset(args.preset)
    cfg = TrainConfig(
        steps=spec.steps if args.steps is None else args.steps,
        batch=spec.batch if args.batch is None else args.batch,
        lr=spec.lr if args.lr is None else args.lr,
        seed=args.seed,
        precision=args.precision,
        device=args.device,
        max_minutes=args.minutes,
        val_every=args.val_every,
    )
    stem = spec.stem(args)
    name = f"{stem}_{preset.name}"
    source = weights_dir(args.weights_dir)
    if args.calibrate_only and not (source / f"{name}.safetensors").is_file():
        raise WeightsError(
            f"--calibrate-only: {source / name}.safetensors not found; train it first"
        )
    check_inputs(args, spec, stem, source)  # before any folder is made

    def folders() -> tuple[Path, Path]:  # rank 0 picks (the time in the name) and stages
        run_dir = run_folder(args, stem)
        own = (stem,) if args.calibrate_only else ()
        stems = (*needs_of(args, spec, stem), *spec.optional, *own)
        return run_dir, stage_weights(source, run_dir / "weights", stems, preset.name)

    run_dir, wdir = on_main(folders)
    try:
        _run(args, spec, cfg, stem, run_dir, wdir, str(device))
    except WeightsError as exc:
        raise WeightsError(
            f"{exc} (the run's weights folder {wdir} starts with copies from --weights-dir "
            f"{source})"
        ) from None
    if not dist.main:
        return 0
    if args.promote:
        files = promote(wdir, source, name)
        print(f"promoted {', '.join(p.name for p in files)} into {source}")
    else:
        print(
            f"weights in {wdir / name}.safetensors; {source} is unchanged (rerun with "
            "--promote to install them there)"
        )
    return 0


def _datasets(args: TrainArgs, spec: NetSpec):
    """Return ``(train dataset, training arrays, validation arrays)`` of the spec's data."""
    from predictor.data.store import DatasetError, MapDataset
    from predictor.train.data import ArrayData

    src = _source_data(args, spec)
    train_ds = MapDataset(src, "train")
    if len(train_ds) == 0:
        raise DatasetError(f"{src} has no training samples; regenerate it with more maps")
    val_ds = MapDataset(src, "val")
    if len(val_ds) == 0:
        raise DatasetError(
            f"{src} has no validation maps (the held-out maps are split alternately into "
            "test and val: regenerate it with at least 2 held-out maps)"
        )
    data = ArrayData.from_dataset(train_ds, args.limit)
    if args.mix and spec.dataset == "D_MT":
        for path, repeat in zip(args.mix, mix_repeats(args), strict=True):
            mix_ds = MapDataset(path, "train")
            if len(mix_ds) == 0:
                raise DatasetError(f"--mix {path} has no training samples")
            try:
                data = ArrayData.concat(data, ArrayData.from_dataset(mix_ds), repeat)
            except ValueError as exc:
                raise DatasetError(f"--mix {path}: {exc}") from None
    return train_ds, data, ArrayData.from_dataset(val_ds, 1000)


def mix_repeats(args: TrainArgs) -> tuple[int, ...]:
    """Return one repeat count per --mix dataset (a single --mix-repeat applies to all);
    raise ConfigError naming the flags when the counts do not fit."""
    reps = tuple(args.mix_repeat)
    if any(r < 1 for r in reps):
        raise ConfigError(f"--mix-repeat = {' '.join(map(str, reps))}: give 1 or more")
    if len(reps) == 1:
        return reps * len(args.mix)
    if len(reps) != len(args.mix):
        raise ConfigError(
            f"--mix-repeat has {len(reps)} values for {len(args.mix)} --mix datasets; give one "
            "value for all or one per dataset"
        )
    return reps


def _mix_meta(args: TrainArgs) -> dict:
    """Return the sidecar fields naming the --mix datasets (one: plain values, as before
    several were allowed; several: lists in --mix order)."""
    from predictor.weights import sha256

    if not args.mix:
        return {}
    reps = mix_repeats(args)
    paths = [str(p) for p in args.mix]
    shas = [sha256(Path(p) / "manifest.json") for p in args.mix]
    if len(paths) == 1:
        return {"mix": paths[0], "mix_manifest_sha256": shas[0], "mix_repeat": reps[0]}
    return {"mix": paths, "mix_manifest_sha256": shas, "mix_repeat": list(reps)}


def _run(
    args: TrainArgs, spec: NetSpec, cfg, stem: str, run_dir: Path, wdir: Path, device: str
) -> None:
    """Fit, calibrate and save ``stem`` into ``wdir`` (or only recalibrate it) on ``device``;
    under several processes every rank fits, rank 0 alone calibrates and saves."""
    import torch

    from predictor.models import config_dict, n_params
    from predictor.train import calibration
    from predictor.train.loop import current_dist
    from predictor.weights import save_weights, sha256

    preset = get_preset(args.preset)
    torch.manual_seed(args.seed)
    train_ds, data, val = _datasets(args, spec)
    job = Job(args, preset, cfg, data, val, run_dir, wdir, device, stem)
    if args.calibrate_only:
        if current_dist().main:  # nothing to train: rank 0 recalibrates
            _recalibrate(job, spec, stem)
        return
    src = _source_data(args, spec)
    meta = {
        "preset": preset.name,
        "dataset": train_ds.manifest.get("version"),
        "dataset_manifest_sha256": sha256(Path(src) / "manifest.json"),
        **_mix_meta(args),
        "dataset_seed": train_ds.manifest.get("seed"),
        "dataset_count": train_ds.manifest.get("counts", {}).get("total"),
        "train": dataclasses.asdict(cfg),
        "samples": len(data),
        "machine": platform.processor() or platform.machine(),
        "trained_with": trained_with(args, spec, stem, wdir, preset.name),
    }
    t0 = time.time()
    out = spec.fit(job)
    tr = out.trainer
    if not tr.dist.main:
        return
    meta["train"].update(device=tr.device.type, precision=tr.precision, ranks=tr.dist.world)
    if tr.device.type == "cuda":
        meta["train"]["gpu"] = torch.cuda.get_device_name(tr.device)
    config = config_dict(out.config)
    meta.update(out.meta)
    meta.update(
        {
            "steps": tr.step,
            "wall_time_s": tr.elapsed(),
            "params": n_params(out.net),
            # the last training row (validation rows carry val_* only)
            "final_loss": next((r["loss"] for r in reversed(tr.history) if "loss" in r), None),
            "held_out": out.held_out,
        }
    )
    if spec.calibration == "threshold":
        given = {stem: (out.net, {"config": config, **meta})}
        pred = spec.calibrator(stem, preset, args.seed, wdir, given, device)
        meta["threshold"], meta["threshold_oiou"] = calibration.calibrate(pred, val)
        meta["held_out"] = {**out.held_out, **calibration.held_out(pred, val, meta["threshold"])}
    elif spec.calibration == "head":
        meta["threshold"], meta["held_out"] = calibration.calibrate_head(
            out.net, job.traj, val, _mpn_if_present(job)
        )
    elif spec.calibration == "map":
        given = {stem: (out.net, {"config": config, **meta})}
        _calibrate_map(job, spec, stem, meta, given, out.held_out)
    side = save_weights(out.net, wdir / f"{stem}_{preset.name}", config, meta)  # the one save
    shutil.copy(run_dir / "loss.png", wdir / f"{stem}_{preset.name}_loss.png")
    print(
        f"wrote {side.with_suffix('.safetensors')} ({n_params(out.net) / 1e6:.2f} M params, "
        f"{tr.step} steps, {tr.elapsed():.0f} s of training across resumes, this run "
        f"{time.time() - t0:.0f} s); metrics {json.dumps(meta['held_out'])}"
    )


def trained_with(args: TrainArgs, spec: NetSpec, stem: str, wdir: Path, preset: str) -> dict:
    """Return ``{input stem: sha256}`` of the weights training ``stem`` read from its run's
    weights folder (the sidecar field `predictor.learned.check_trained_with` compares with
    the weights a network is later loaded beside)."""
    from predictor.weights import read_sidecar

    out = {}
    for need in (*needs_of(args, spec, stem), *spec.optional):
        path = wdir / f"{need}_{preset}.safetensors"
        if path.is_file():
            out[need] = read_sidecar(path)["sha256"]
    return out


MAP_MSE_TOLERANCE = 0.005
"""The map network's obstacle threshold may cost this share of its own map's MSE (its
obstacle output is less sharp than the separate head's: on the validation maps OIOU rises
from 0.222 to 0.238 for +0.24 % MSE at threshold 0.10, and no threshold keeps the MSE)."""


def _calibrate_map(job: Job, spec: NetSpec, stem: str, meta: dict, given, held: dict) -> None:
    """Fit the map network's two thresholds on the validation maps into ``meta``: the map's
    obstacle threshold (as unet-reg's), then the obstacle output's probability threshold
    against the network's own map (as the separate head's against the MPN's)."""
    from predictor.forward import map_forward
    from predictor.train import calibration

    pred = spec.calibrator(stem, job.preset, job.args.seed, job.wdir, given, job.device)
    meta["threshold"], meta["threshold_oiou"] = calibration.calibrate(pred, job.val)
    pred.threshold = meta["threshold"]
    meta["head_threshold"], head = calibration.calibrate_head(
        pred.map_net,
        job.traj,
        job.val,
        pred,
        logits=lambda n, t, b: map_forward(n, t, b)[1],
        mse_tolerance=MAP_MSE_TOLERANCE,
    )
    meta["held_out"] = {**held, **head}


def _mpn_if_present(job: Job):
    """Return the MPN's own-map predictor from the run's weights folder, or None."""
    from predictor.learned import weights_path

    if not weights_path("mpn", job.preset.name, job.wdir).is_file():
        return None
    return mpn_predictor(job.preset, job.args.seed, job.wdir, device=job.device)


def _recalibrate(job: Job, spec: NetSpec, stem: str) -> None:
    """Rewrite ``stem``'s sidecar with a threshold and held-out metrics from the validation
    maps (the tensor file is untouched)."""
    from predictor.train import calibration
    from predictor.weights import read_sidecar, update_sidecar

    path = job.wdir / f"{stem}_{job.preset.name}"
    meta = read_sidecar(path)
    val = job.val
    if spec.calibration == "head":
        net, _ = job.load(stem)
        meta["threshold"], meta["held_out"] = calibration.calibrate_head(
            net, job.traj, val, _mpn_if_present(job)
        )
    elif spec.calibration == "map":
        net, _ = job.load(stem)
        _calibrate_map(job, spec, stem, meta, {stem: (net, meta)}, {})
    else:
        pred = spec.calibrator(stem, job.preset, job.args.seed, job.wdir, {}, job.device)
        meta["threshold"], meta["threshold_oiou"] = calibration.calibrate(pred, val)
        kept = {k: v for k, v in meta.get("held_out", {}).items() if not k.endswith("unobserved")}
        meta["held_out"] = {**kept, **calibration.held_out(pred, val, meta["threshold"])}
    n = min(calibration.CALIBRATION_SAMPLES, len(val))
    meta["calibration"] = {"split": "val", "samples": n}
    update_sidecar(path, meta)
    print(f"{path}.json: threshold {meta['threshold']:.2f}, held out {meta['held_out']}")
