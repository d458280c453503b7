"""Training of the confidence network on D_PM (paper Sec. VI.C, Eq. 14).

Target: per-cell correctness of the MPN's prediction against ground truth, 1 where the cell
is right: same obstacle class (threshold 0.8) and, for terrain, within
`metrics.HEIGHT_TOLERANCE` of the true image value (0.05 = 25 mm of height at z_max 0.3 m).
Loss: MSE between confidence and target over every cell, as Eq. 14.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from scipy import ndimage

from predictor.metrics import OBSTACLE_THRESHOLD, auroc, wrong_cells
from predictor.models import CNConfig
from predictor.presets import Preset
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig, Trainer, held_out_batches, held_out_mean


def correctness(
    pred: torch.Tensor, truth: torch.Tensor, threshold: float = OBSTACLE_THRESHOLD
) -> torch.Tensor:
    """Return 1 where the predicted cell is right (obstacle class and height tolerance):
    the complement of `metrics.wrong_cells`, which Table I's AUROC ranks."""
    return (~wrong_cells(pred, truth, threshold)).float()


def train_cn(
    pm_data: ArrayData,
    preset: Preset,
    cfg: TrainConfig,
    run_dir: Path,
    threshold: float = OBSTACLE_THRESHOLD,
    resume: bool = False,
    progress: bool = True,
    cn: CNConfig | None = None,
    val: ArrayData | None = None,
):
    """Train the CN on samples carrying ``predicted`` maps; return ``(net, trainer)``.

    ``cn`` overrides the preset's CN architecture (Table IV ablations: depth 2, 4, 6). With
    ``val`` (held-out D_PM samples), Eq. 14's loss on its fixed batches is logged every
    ``val_every`` steps as ``val_loss``."""
    if pm_data.predicted is None:
        raise ValueError("CN training needs D_PM (samples with predicted maps)")
    torch.manual_seed(cfg.seed)
    net = (cn or preset.cn).build()
    tr = Trainer("cn", {"net": net}, cfg, run_dir)
    if resume:
        tr.resume()
    pool, fwd = tr.shard(np.arange(len(pm_data))), tr.wrapped["net"]

    def loss_of(net, b) -> torch.Tensor:
        target = correctness(b["predicted"], b["truth"], threshold)
        with tr.autocast():
            conf = net(torch.cat([b["predicted"], b["traj"], b["mask"]], 1)).float()
            return ((conf - target) ** 2).mean()

    def step() -> float:
        b = tr.to_device(pm_data.sample(tr.draw(pool, cfg.batch), tr.rng))
        return tr.optimise(loss_of(fwd, b))

    held = held_out_batches(val, cfg.batch, cfg.seed, tr.device, tr.dist.main)

    def validate() -> dict[str, float]:
        return held_out_mean([net], held, lambda b: {"loss": loss_of(net, b)})

    tr.run(step, validate if held else None, progress=progress)
    net.eval()
    return net, tr


@torch.no_grad()
def cn_metrics(
    net, data: ArrayData, threshold: float = OBSTACLE_THRESHOLD, n: int = 300
) -> dict[str, float]:
    """Return the CN's held-out MSE (Eq. 14) and how well uncertainty ranks wrong cells.

    AUROC of (1 - confidence) against "the prediction is wrong" on unobserved cells, next to
    the same AUROC for a confidence-free baseline: distance to the nearest observed cell.
    The network runs on its own device; the figures are computed on the CPU.
    """
    idx = np.arange(min(n, len(data)))
    b = data.sample(idx, np.random.default_rng(0), csp=data.trajectories.shape[1] - 1)
    target = correctness(b["predicted"], b["truth"], threshold)
    dev = next(net.parameters()).device
    conf = torch.cat(
        [
            net(
                torch.cat(
                    [b["predicted"][i : i + 50], b["traj"][i : i + 50], b["mask"][i : i + 50]], 1
                ).to(dev)
            ).cpu()
            for i in range(0, len(idx), 50)
        ]
    )
    un = (b["mask"] < 0.5).numpy()
    wrong = (target < 0.5).numpy()
    dist = np.stack([ndimage.distance_transform_edt(u[0]) for u in un])[:, None]
    return {
        "cn_mse": float(((conf - target) ** 2).mean()),
        "wrong_share_unobserved": float(wrong[un].mean()),
        "auroc_uncertainty": auroc(1 - conf.numpy()[un], wrong[un]),
        "auroc_distance_baseline": auroc(dist[un], wrong[un]),
    }
