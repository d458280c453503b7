"""``fourcnet train NET``: train one network and write its weights + sidecar.

Order: ``cmtp`` (trajectory encoder) first, then ``reg`` / ``aem`` / ``taem`` / ``mpn`` (which
use the frozen trajectory encoder; ``mpn --variant 4cnet`` also uses unet-reg), then
``data predicted`` (D_PM from the MPN) and ``cn``. Each run has its own folder,
``runs/out/train/<name>_<preset>__<time>/`` (or ``--run-dir``): checkpoint, loss curves and
``weights/``, which starts with copies of the networks it needs from ``--weights-dir``
(default ``assets/weights``) and receives ``<name>_<preset>.safetensors`` + sidecar. Only
``--promote`` copies the result into ``--weights-dir``; without it the weights there, the
shipped ones included, stay byte-identical.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import os
import platform
import shutil
import time
from pathlib import Path

import torch

from predictor.data.store import DatasetError
from predictor.models import config_dict, get_preset, n_params
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig
from predictor.weights import WEIGHTS_DIR, WeightsError, save_weights, sha256
from testbed.core.config import ConfigError
from testbed.core.runio import ensure_dir

NETS = ("cmtp", "reg", "mpn", "cn", "aem", "taem", "obstacle")


def add_train_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``train`` to the ``fourcnet`` command."""
    p = sub.add_parser(
        "train", help="train a network (cmtp, reg, mpn, cn, aem, taem, obstacle = 4cnet's head)"
    )
    p.add_argument("net", choices=NETS)
    p.add_argument("--preset", default="small", choices=("small", "paper"))
    p.add_argument("--data", default="data/small", help="dataset folder (fourcnet data generate)")
    p.add_argument("--pm-data", default="data/small-pm", help="D_PM folder (for cn)")
    p.add_argument("--steps", type=int, default=None, help="optimiser steps")
    p.add_argument("--batch", type=int, default=None)
    p.add_argument("--lr", type=float, default=None)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--minutes", type=float, default=0.0, help="wall-clock limit (0 = none)")
    p.add_argument("--no-bf16", action="store_true", help="train in fp32")
    p.add_argument(
        "--variant",
        default="4cnet",
        choices=("4cnet", "paper"),
        help="mpn: 4cnet (refines a unet-reg prior) or paper (the paper's recipe)",
    )
    p.add_argument("--loss", default=None, help="mpn distance: lpips-sobel, mse, pseudo-huber")
    p.add_argument(
        "--channels",
        default=None,
        help="mpn ablation: U-Net channels per level, e.g. 32,32,64,64 (its length = depth)",
    )
    p.add_argument(
        "--cond",
        default=None,
        choices=("cross", "concat", "none"),
        help="mpn ablation: trajectory conditioning (none = no trajectory encoder)",
    )
    p.add_argument("--cn-depth", type=int, default=None, help="cn ablation: blocks per side")
    p.add_argument(
        "--calibrate-only",
        action="store_true",
        help="reg/mpn/aem/taem/obstacle: recalibrate the existing weights' obstacle threshold and "
        "held-out metrics on the validation split (no training)",
    )
    p.add_argument(
        "--run-dir",
        default=None,
        help="run folder (default: a new runs/out/train/<name>_<preset>__<time>/)",
    )
    p.add_argument(
        "--resume",
        action="store_true",
        help="continue from the run's checkpoint (default: the latest run of this network)",
    )
    p.add_argument(
        "--weights-dir",
        default=str(WEIGHTS_DIR),
        help="networks this one needs are read from here; --promote writes the result here",
    )
    p.add_argument(
        "--promote",
        action="store_true",
        help="copy the trained weights into --weights-dir (default: they stay in the run folder)",
    )
    p.add_argument("--limit", type=int, default=None, help="use only the first N samples")
    p.set_defaults(func=run_train)


DEFAULTS = {  # steps, batch, lr per network for the small preset
    "cmtp": (3000, 64, 3e-4),
    "reg": (4000, 32, 5e-4),
    "mpn": (6000, 32, 2e-4),
    "cn": (2500, 32, 5e-4),
    "aem": (3000, 32, 5e-4),
    "taem": (3000, 32, 5e-4),
    "obstacle": (3000, 32, 3e-4),  # fine-tunes unet-reg's weights
}


THRESHOLDS = tuple(round(0.4 + 0.05 * i, 2) for i in range(11))  # 0.40 ... 0.90
CALIBRATION_SAMPLES = 200


def _predictor(ns: argparse.Namespace, name: str, wdir: Path):
    from predictor import learned

    res = 15.0 / get_preset(ns.preset).cells
    if name == "unet_reg":
        return learned.RegressionPredictor(ns.preset, res, ns.seed, wdir)
    if name in ("aem", "taem"):
        return learned.AEMPredictor(name == "taem", ns.preset, res, ns.seed, wdir)
    return learned.FourCNet(
        "4cnet" if name == "mpn" else "4cnet-paper",
        ns.preset,
        res,
        ns.seed,
        use_cn=False,
        root=wdir,
        obstacle_head=False,  # the MPN's own map and threshold
    )


def _val_predictions(ns, name, val: ArrayData, wdir: Path):
    import numpy as np

    n = min(CALIBRATION_SAMPLES, len(val))
    idx = np.arange(n)
    truth = val.truth[idx].astype(np.float32) / 255.0
    mask = val.observed[idx]
    traj = val.trajectories[idx, -1].astype(np.float32)
    pred = _predictor(ns, name, wdir).predict(np.where(mask, truth, 0.0), mask, traj)
    return pred.image, truth, mask, traj


def calibrate(ns, name: str, val: ArrayData, wdir: Path) -> tuple[float, float]:
    """Return the obstacle threshold maximising mean OIOU on unobserved validation cells.

    Every learned method gets the same procedure (0.40 ... 0.90 in steps of 0.05, the first
    200 validation samples); the threshold is stored in its sidecar and used everywhere.
    """
    import numpy as np

    from predictor import metrics

    img, truth, mask, _ = _val_predictions(ns, name, val, wdir)
    scores = [float(np.nanmean(metrics.oiou(img, truth, ~mask, t))) for t in THRESHOLDS]
    best = int(np.argmax(scores))
    return THRESHOLDS[best], scores[best]


HEAD_THRESHOLDS = tuple(round(0.1 + 0.05 * i, 2) for i in range(17))  # 0.10 ... 0.90


def calibrate_head(ns, net, traj, val: ArrayData, wdir: Path) -> tuple[float, dict]:
    """Return the obstacle head's probability threshold and its held-out figures.

    On the first 200 validation samples (CSP 100 %): with the MPN's map in ``wdir``, the
    threshold maximising the combined map's mean OIOU (``learned.head_combine``) among those
    whose MSE is no worse than the MPN's own map; without an MPN, the one maximising the
    head's own OIOU. Unobserved region throughout.
    """
    import numpy as np

    from predictor import metrics
    from predictor.forward import obstacle_logits
    from predictor.learned import _tensors, head_combine, weights_path

    n = min(CALIBRATION_SAMPLES, len(val))
    truth = val.truth[:n].astype(np.float32) / 255.0
    mask = val.observed[:n]
    traj_img = val.trajectories[:n, -1].astype(np.float32)
    obs = np.where(mask, truth, 0.0)
    with torch.no_grad():
        b = _tensors(obs, mask, traj_img)
        prob = torch.sigmoid(obstacle_logits(net, traj, b))
    if not weights_path("mpn", ns.preset, wdir).is_file():
        p = prob[:, 0].numpy()
        scores = [float(np.nanmean(metrics.oiou(p, truth, ~mask, t))) for t in HEAD_THRESHOLDS]
        best = int(np.argmax(scores))
        return HEAD_THRESHOLDS[best], {"head_oiou_unobserved": scores[best], "samples": n}
    mpn = _predictor(ns, "mpn", wdir)  # the MPN's own map, without any head
    base = mpn.predict(obs, mask, traj_img).image
    own = metrics.evaluate(base, truth, mask, traj_img, mpn.threshold)
    own_mse = float(np.nanmean(own["mse_unobserved"]))
    best_t, best = None, None
    for t in HEAD_THRESHOLDS:
        img = head_combine(torch.from_numpy(base)[:, None], prob, b["traj"], t, mpn.threshold)[
            :, 0
        ].numpy()
        img = np.where(mask, obs, img)
        vals = metrics.evaluate(img, truth, mask, traj_img, mpn.threshold)
        res = {k: float(np.nanmean(v)) for k, v in vals.items() if k.endswith("unobserved")}
        if res["mse_unobserved"] <= own_mse and (
            best is None or res["oiou_unobserved"] > best["oiou_unobserved"]
        ):
            best_t, best = t, res
    if best is None:  # no threshold keeps the MSE: the highest one changes the fewest cells
        best_t, best = HEAD_THRESHOLDS[-1], {}
    own = {f"mpn_{k}": float(np.nanmean(v)) for k, v in own.items() if k.endswith("unobserved")}
    return best_t, {**best, **own, "samples": n}


def held_out(ns, name: str, val: ArrayData, wdir: Path, threshold: float) -> dict:
    """Return mean held-out metrics (unobserved region) at the calibrated threshold."""
    import numpy as np

    from predictor import metrics

    img, truth, mask, traj = _val_predictions(ns, name, val, wdir)
    vals = metrics.evaluate(img, truth, mask, traj, threshold)
    return {k: float(np.nanmean(v)) for k, v in vals.items() if k.endswith("unobserved")}


def _recalibrate(ns: argparse.Namespace, name: str, val: ArrayData, wdir: Path) -> int:
    """Rewrite ``name``'s sidecar with a threshold and held-out metrics from ``val``."""
    from predictor.weights import read_sidecar, update_sidecar

    stem = wdir / f"{name}_{ns.preset}"
    meta = read_sidecar(stem)
    if ns.net == "obstacle":
        from predictor.learned import _load, load_traj_encoder
        from predictor.models import RegConfig

        traj, _ = load_traj_encoder(ns.preset, wdir)
        net, _ = _load(name, ns.preset, lambda c: c.build(traj.token_dim), RegConfig, wdir)
        meta["threshold"], meta["held_out"] = calibrate_head(ns, net, traj, val, wdir)
    else:
        meta["threshold"], meta["threshold_oiou"] = calibrate(ns, name, val, wdir)
        kept = {k: v for k, v in meta.get("held_out", {}).items() if not k.endswith("unobserved")}
        meta["held_out"] = {**kept, **held_out(ns, name, val, wdir, meta["threshold"])}
    meta["calibration"] = {"split": "val", "samples": min(CALIBRATION_SAMPLES, len(val))}
    update_sidecar(stem, meta)
    print(f"{stem}.json: threshold {meta['threshold']:.2f}, held out {meta['held_out']}")
    return 0


TRAIN_ROOT = Path("runs/out/train")  # default parent of run folders
# Networks (weights stems without the preset) a run reads besides its own: training inputs and
# the predictors its calibration builds. They are copied into the run's weights folder.
NEEDS = {
    "traj_encoder": (),
    "unet_reg": ("traj_encoder",),
    "aem": ("traj_encoder",),
    "taem": ("traj_encoder",),
    "obstacle_head": ("traj_encoder", "unet_reg", "mpn"),
    "mpn": ("traj_encoder", "unet_reg"),
    "mpn_paper": ("traj_encoder",),
    "cn": ("traj_encoder", "mpn"),
}


def weights_name(ns: argparse.Namespace) -> str:
    """Return the weights stem (without the preset) that ``fourcnet train NET`` writes."""
    return {
        "cmtp": "traj_encoder",
        "reg": "unet_reg",
        "cn": "cn",
        "aem": "aem",
        "taem": "taem",
        "obstacle": "obstacle_head",
        "mpn": "mpn" if ns.variant == "4cnet" else "mpn_paper",
    }[ns.net]


def run_folder(ns: argparse.Namespace, name: str) -> Path:
    """Return the run folder: ``--run-dir``, the latest earlier run (``--resume``), or a new
    ``runs/out/train/<name>_<preset>__<YYYYmmdd-HHMMSS>``; refuse to train over a checkpoint."""
    prefix = f"{name}_{ns.preset}__"
    if ns.run_dir is not None:
        run_dir = Path(ns.run_dir)
    elif ns.resume:
        runs = sorted(p.parent for p in TRAIN_ROOT.glob(f"{prefix}*/checkpoint.pt"))
        if not runs:
            raise ConfigError(
                f"--resume: no earlier run of {name}_{ns.preset} under {TRAIN_ROOT}; "
                "give its --run-dir"
            )
        run_dir = runs[-1]
    else:
        run_dir = TRAIN_ROOT / f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}"
        k = 1
        while run_dir.exists():  # two runs in one second
            k += 1
            run_dir = TRAIN_ROOT / f"{prefix}{time.strftime('%Y%m%d-%H%M%S')}-{k}"
    if (run_dir / "checkpoint.pt").is_file() and not (ns.resume or ns.calibrate_only):
        raise ConfigError(
            f"--run-dir {run_dir} holds a checkpoint of an earlier run; use --resume to "
            "continue it, or another --run-dir"
        )
    return ensure_dir(run_dir, "--run-dir")


def stage_weights(source: Path, dest: Path, name: str, preset: str, own: bool) -> Path:
    """Return ``dest`` after copying the networks ``name`` needs (and, when ``own``, its own
    weights, for --calibrate-only) from ``source``; files already in ``dest`` are kept."""
    ensure_dir(dest, "--run-dir")
    stems = (*NEEDS[name], name) if own else NEEDS[name]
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


def _check_flags(ns: argparse.Namespace) -> None:
    """Raise ConfigError naming the first train flag that cannot work."""
    for flag, v in (("--steps", ns.steps), ("--batch", ns.batch), ("--limit", ns.limit)):
        if v is not None and v < 1:
            raise ConfigError(f"{flag} = {v}; it must be at least 1")
    if ns.cn_depth is not None and ns.cn_depth < 1:
        raise ConfigError(f"--cn-depth = {ns.cn_depth}; it must be at least 1")
    if ns.calibrate_only and ns.net not in ("reg", "mpn", "aem", "taem", "obstacle"):
        raise ConfigError(
            f"--calibrate-only applies to reg, mpn, aem, taem and obstacle, not {ns.net}"
        )
    if ns.channels:
        try:
            chans = [int(c) for c in ns.channels.split(",")]
        except ValueError:
            chans = []
        if not chans or min(chans) < 1:
            raise ConfigError(
                f"--channels {ns.channels!r}: give positive integers, e.g. 32,32,64,64"
            )


def _check_inputs(ns: argparse.Namespace, name: str, source: Path) -> None:
    """Raise DatasetError or WeightsError naming the missing dataset or network and the
    command that makes it."""
    from predictor.data.store import load_manifest

    load_manifest(Path(ns.pm_data if ns.net == "cn" else ns.data))
    makers = {"traj_encoder": "cmtp", "unet_reg": "reg", "mpn": "mpn"}
    for stem in NEEDS[name]:
        if name == "obstacle_head" and stem == "mpn":
            continue  # optional: calibrates the head against the MPN's map when present
        path = source / f"{stem}_{ns.preset}.safetensors"
        if not path.is_file():
            raise WeightsError(
                f"training {name} needs {path}, which does not exist; train it first with "
                f"`fourcnet train {makers[stem]} --weights-dir {source} --promote`"
            )


def run_train(ns: argparse.Namespace) -> int:
    """Train ``ns.net`` into its run folder (``--promote``: also into --weights-dir); return
    the exit code."""
    _check_flags(ns)
    steps, batch, lr = DEFAULTS[ns.net]
    cfg = TrainConfig(
        steps=steps if ns.steps is None else ns.steps,
        batch=batch if ns.batch is None else ns.batch,
        lr=lr if ns.lr is None else ns.lr,
        seed=ns.seed,
        bf16=not ns.no_bf16,
        max_minutes=ns.minutes,
    )
    name = weights_name(ns)
    stem = f"{name}_{ns.preset}"
    source = Path(ns.weights_dir)
    if ns.calibrate_only and not (source / f"{stem}.safetensors").is_file():
        raise WeightsError(
            f"--calibrate-only: {source / stem}.safetensors not found; train it first"
        )
    _check_inputs(ns, name, source)  # before any folder is made
    run_dir = run_folder(ns, name)
    wdir = stage_weights(source, run_dir / "weights", name, ns.preset, ns.calibrate_only)
    try:
        code = _train(ns, cfg, name, run_dir, wdir)
    except WeightsError as exc:
        raise WeightsError(
            f"{exc} (the run's weights folder {wdir} starts with copies from --weights-dir "
            f"{source})"
        ) from None
    if ns.promote:
        files = promote(wdir, source, stem)
        print(f"promoted {', '.join(p.name for p in files)} into {source}")
    else:
        print(
            f"weights in {wdir / stem}.safetensors; {source} is unchanged (rerun with "
            "--promote to install them there)"
        )
    return code


def _train(ns: argparse.Namespace, cfg: TrainConfig, name: str, run_dir: Path, wdir: Path) -> int:
    """Train (or, with --calibrate-only, recalibrate) ``name`` into ``wdir``; return 0."""
    from predictor.data.store import MapDataset
    from predictor.learned import load_traj_encoder

    preset = get_preset(ns.preset)
    torch.manual_seed(ns.seed)
    src = ns.pm_data if ns.net == "cn" else ns.data
    train_ds = MapDataset(src, "train")
    if len(train_ds) == 0:
        raise DatasetError(f"{src} has no training samples; regenerate it with more maps")
    data = ArrayData.from_dataset(train_ds, ns.limit)
    val_ds = MapDataset(src, "val")
    if len(val_ds) == 0:
        raise DatasetError(
            f"{src} has no validation maps (the held-out maps are split alternately into "
            "test and val: regenerate it with at least 2 held-out maps)"
        )
    val = ArrayData.from_dataset(val_ds, 1000)
    if ns.calibrate_only:
        return _recalibrate(ns, name, val, wdir)
    meta = {
        "preset": ns.preset,
        "dataset": train_ds.manifest.get("version"),
        "dataset_manifest_sha256": sha256(Path(src) / "manifest.json"),
        "dataset_seed": train_ds.manifest.get("seed"),
        "dataset_count": train_ds.manifest.get("counts", {}).get("total"),
        "train": dataclasses.asdict(cfg),
        "samples": len(data),
        "machine": platform.processor() or platform.machine(),
    }
    t0 = time.time()
    if ns.net == "cmtp":
        from predictor.train import cmtp

        net, metrics, tr = cmtp.train(data, val, preset, cfg, run_dir, ns.resume)
        config = config_dict(preset.encoder)
        metrics.pop("encoder", None)
    else:
        traj, _ = load_traj_encoder(ns.preset, wdir)
        if ns.net == "reg":
            from predictor.train.regression import train_reg

            net, tr = train_reg(data, preset, traj, cfg, run_dir, ns.resume)
            config = config_dict(preset.reg)
        elif ns.net in ("aem", "taem"):
            from predictor.train.regression import train_aem

            net, tr = train_aem(data, preset, traj, cfg, run_dir, ns.net == "taem", ns.resume)
            config = config_dict(dataclasses.replace(preset.aem, trajectory=ns.net == "taem"))
        elif ns.net == "obstacle":
            from predictor.learned import _load
            from predictor.models import RegConfig
            from predictor.train.regression import train_obstacle_head

            init, _ = _load(
                "unet_reg", ns.preset, lambda c: c.build(traj.token_dim), RegConfig, wdir
            )
            net, tr = train_obstacle_head(data, preset, traj, cfg, run_dir, init, ns.resume)
            config = config_dict(preset.reg)
            meta["init"] = "unet_reg"
            meta["loss"] = "bce+dice"
        elif ns.net == "mpn":
            from predictor.learned import _load
            from predictor.models import RegConfig
            from predictor.train.mpn import train_mpn

            mcfg = dataclasses.replace(
                preset.mpn, prior=ns.variant == "4cnet", residual=ns.variant == "4cnet"
            )
            if ns.channels:
                chans = tuple(int(c) for c in ns.channels.split(","))  # checked in _check_flags
                attn = tuple(i for i in mcfg.attn_levels if i < len(chans) - 1) or (len(chans) - 1,)
                mcfg = dataclasses.replace(mcfg, channels=chans, attn_levels=attn)
            if ns.cond:
                mcfg = dataclasses.replace(mcfg, cond=ns.cond)
            reg = None
            if mcfg.prior:
                reg, _ = _load(
                    "unet_reg", ns.preset, lambda c: c.build(traj.token_dim), RegConfig, wdir
                )
            loss = ns.loss or ("mse" if ns.variant == "4cnet" else "lpips-sobel")
            _, net, tr = train_mpn(data, preset, mcfg, traj, cfg, run_dir, loss, reg, ns.resume)
            config = config_dict(mcfg)
            meta["loss"] = loss
        else:
            from predictor.train.cn import train_cn
            from predictor.weights import read_sidecar

            # The CN judges the MPN's cells with the MPN's own calibrated threshold.
            thr = float(read_sidecar(wdir / f"mpn_{ns.preset}").get("threshold", 0.8))
            ccfg = preset.cn
            if ns.cn_depth:
                ccfg = dataclasses.replace(ccfg, depth=ns.cn_depth)
            net, tr = train_cn(data, preset, cfg, run_dir, thr, resume=ns.resume, cn=ccfg)
            config = config_dict(ccfg)
            meta["mpn_threshold"] = thr
        metrics = {}
        if ns.net == "cn":
            from predictor.train.cn import cn_metrics

            metrics = cn_metrics(net, val, meta["mpn_threshold"])
    meta.update(
        {
            "steps": tr.step,
            "wall_time_s": tr.elapsed(),
            "params": n_params(net),
            "final_loss": tr.history[-1]["loss"] if tr.history else None,
            "held_out": metrics,
        }
    )
    if ns.net == "mpn":
        # Sampling defaults the predictor reads from the sidecar: the shipped variant averages
        # 4 one-step samples (the mean estimates the conditional mean, the spread is kept as a
        # sampled uncertainty); the paper variant samples in 4 steps (paper: 30; see
        # docs/training.md for quality against steps).
        meta.update(
            {"steps_default": 1, "samples_default": 4}
            if ns.variant == "4cnet"
            else {"steps_default": 4, "samples_default": 1}
        )
    side = save_weights(net, wdir / f"{name}_{ns.preset}", config, meta)
    if ns.net == "obstacle":
        meta["threshold"], meta["held_out"] = calibrate_head(ns, net, traj, val, wdir)
        side = save_weights(net, wdir / f"{name}_{ns.preset}", config, meta)
        metrics = meta["held_out"]
    if ns.net in ("reg", "mpn", "aem", "taem"):
        meta["threshold"], meta["threshold_oiou"] = calibrate(ns, name, val, wdir)
        meta["held_out"] = {**metrics, **held_out(ns, name, val, wdir, meta["threshold"])}
        side = save_weights(net, wdir / f"{name}_{ns.preset}", config, meta)
        metrics = meta["held_out"]
    shutil.copy(run_dir / "loss.png", wdir / f"{name}_{ns.preset}_loss.png")
    print(
        f"wrote {side.with_suffix('.safetensors')} ({n_params(net) / 1e6:.2f} M params, "
        f"{tr.step} steps, {time.time() - t0:.0f} s); metrics {json.dumps(metrics)}"
    )
    return 0
