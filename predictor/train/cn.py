"""Training of the confidence network on D_PM (paper Sec. VI.C, Eq. 14).

Target: per-cell correctness of the MPN's prediction against ground truth, 1 where the cell
is right: same obstacle class (threshold 0.8) and, for terrain, within TOLERANCE of the true
image value (0.05 = 25 mm of height at z_max 0.3 m). Loss: MSE between confidence and target
over every cell, as Eq. 14.
"""

from __future__ import annotations

from pathlib import Path

import torch

from predictor.models import ModelPreset
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig, Trainer

TOLERANCE = 0.05
OBSTACLE = 0.8


def correctness(
    pred: torch.Tensor, truth: torch.Tensor, threshold: float = OBSTACLE
) -> torch.Tensor:
    """Return 1 where the predicted cell is right (obstacle class and height tolerance)."""
    po, to = pred > threshold, truth > OBSTACLE
    close = (pred - truth).abs() <= TOLERANCE
    return ((po == to) & (to | close)).float()


def train_cn(
    pm_data: ArrayData,
    preset: ModelPreset,
    cfg: TrainConfig,
    run_dir: Path,
    threshold: float = OBSTACLE,
    resume: bool = False,
    progress: bool = True,
):
    """Train the CN on samples carrying ``predicted`` maps; return ``(net, trainer)``."""
    if pm_data.predicted is None:
        raise ValueError("CN training needs D_PM (samples with predicted maps)")
    torch.manual_seed(cfg.seed)
    net = preset.cn.build()
    tr = Trainer("cn", {"net": net}, cfg, run_dir)
    if resume:
        tr.resume()

    def step() -> float:
        idx = tr.rng.integers(0, len(pm_data), cfg.batch)
        b = pm_data.sample(idx, tr.rng)
        target = correctness(b["predicted"], b["truth"], threshold)
        with tr.autocast():
            conf = net(torch.cat([b["predicted"], b["traj"], b["mask"]], 1)).float()
            loss = ((conf - target) ** 2).mean()
        return tr.optimise(loss)

    tr.run(step, progress=progress)
    net.eval()
    return net, tr
