"""``fourcnet train NET``: train one network and write its weights + sidecar.

Order: ``cmtp`` (trajectory encoder) first, then ``reg`` / ``aem`` / ``taem`` / ``mpn`` (which
use the frozen trajectory encoder; ``mpn --variant 4cnet`` also uses unet-reg), then
``data predicted`` (D_PM from the MPN) and ``cn``. Weights go to
``assets/weights/<name>_<preset>.safetensors``; run folders (checkpoints, loss curves) to
``runs/out/train/<net>_<preset>/``.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import platform
import shutil
import time
from pathlib import Path

import torch

from predictor.models import config_dict, get_preset, n_params
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig
from predictor.weights import WEIGHTS_DIR, save_weights, sha256

NETS = ("cmtp", "reg", "mpn", "cn", "aem", "taem")


def add_train_commands(sub: argparse._SubParsersAction) -> None:
    """Add ``train`` to the ``fourcnet`` command."""
    p = sub.add_parser("train", help="train a network (cmtp, reg, mpn, cn, aem, taem)")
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
    p.add_argument("--run-dir", default=None)
    p.add_argument("--resume", action="store_true", help="continue from the run's checkpoint")
    p.add_argument("--weights-dir", default=str(WEIGHTS_DIR))
    p.add_argument("--limit", type=int, default=None, help="use only the first N samples")
    p.set_defaults(func=run_train)


DEFAULTS = {  # steps, batch, lr per network for the small preset
    "cmtp": (3000, 64, 3e-4),
    "reg": (4000, 32, 5e-4),
    "mpn": (6000, 32, 2e-4),
    "cn": (2500, 32, 5e-4),
    "aem": (3000, 32, 5e-4),
    "taem": (3000, 32, 5e-4),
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


def held_out(ns, name: str, val: ArrayData, wdir: Path, threshold: float) -> dict:
    """Return mean held-out metrics (unobserved region) at the calibrated threshold."""
    import numpy as np

    from predictor import metrics

    img, truth, mask, traj = _val_predictions(ns, name, val, wdir)
    vals = metrics.evaluate(img, truth, mask, traj, threshold)
    return {k: float(np.nanmean(v)) for k, v in vals.items() if k.endswith("unobserved")}


def run_train(ns: argparse.Namespace) -> int:
    """Train ``ns.net`` and write its weights; return the exit code."""
    from predictor.data.store import MapDataset
    from predictor.learned import load_traj_encoder

    preset = get_preset(ns.preset)
    steps, batch, lr = DEFAULTS[ns.net]
    cfg = TrainConfig(
        steps=ns.steps or steps,
        batch=ns.batch or batch,
        lr=ns.lr or lr,
        seed=ns.seed,
        bf16=not ns.no_bf16,
        max_minutes=ns.minutes,
    )
    name = {
        "cmtp": "traj_encoder",
        "reg": "unet_reg",
        "cn": "cn",
        "aem": "aem",
        "taem": "taem",
        "mpn": "mpn" if ns.variant == "4cnet" else "mpn_paper",
    }[ns.net]
    run_dir = Path(ns.run_dir or f"runs/out/train/{name}_{ns.preset}")
    wdir = Path(ns.weights_dir)
    torch.manual_seed(ns.seed)
    src = ns.pm_data if ns.net == "cn" else ns.data
    train_ds = MapDataset(src, "train")
    data = ArrayData.from_dataset(train_ds, ns.limit)
    val = ArrayData.from_dataset(MapDataset(src, "test"), 1000)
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
        elif ns.net == "mpn":
            from predictor.learned import _load
            from predictor.models import RegConfig
            from predictor.train.mpn import train_mpn

            mcfg = dataclasses.replace(
                preset.mpn, prior=ns.variant == "4cnet", residual=ns.variant == "4cnet"
            )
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
            net, tr = train_cn(data, preset, cfg, run_dir, thr, resume=ns.resume)
            config = config_dict(preset.cn)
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
