"""Consistency training of the map prediction network (paper Sec. VI.B, Eq. 9-13).

The online U-Net learns by consistency training against its EMA target (rate mu(k)) over a
Karras sigma grid whose size N(k) grows from 2 to 101 boundaries. Conditions: the observed
image and mask in [-1, 1] (and, for the shipped ``4cnet`` variant, a frozen unet-reg
prediction); trajectory tokens from the frozen CMTP trajectory encoder.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch

from predictor.consistency import ct_loss, ema_update, mu_schedule, n_schedule, sample, sample_steps
from predictor.forward import from_signed, mpn_cond, reg_forward, to_signed
from predictor.losses import make_loss
from predictor.models import MPNConfig
from predictor.presets import Preset
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig, Trainer, held_out_batches, held_out_mean
from predictor.train.regression import masked_mse


def train_mpn(
    train_data: ArrayData,
    preset: Preset,
    mcfg: MPNConfig,
    traj_enc,
    cfg: TrainConfig,
    run_dir: Path,
    loss: str = "lpips-sobel",
    reg_net=None,
    resume: bool = False,
    progress: bool = True,
    val: ArrayData | None = None,
):
    """Train the MPN; return ``(online denoiser, ema target, trainer)``.

    With ``val``, every ``val_every`` steps the EMA target (the network that is saved) maps
    its fixed held-out batches in one step from fixed noise, and the masked MSE of that map
    on the unobserved cells ([0, 1] units) is logged as ``val_mse``; with a prior, the
    prior's own masked MSE on the same cells is logged beside it as ``val_prior_mse``, so
    the curve shows what the MPN adds over its prior."""
    torch.manual_seed(cfg.seed)
    if mcfg.prior and reg_net is None:
        raise ValueError("an MPN with prior=True needs the trained unet-reg (reg_net)")
    online = mcfg.denoiser(traj_enc.token_dim)
    target = copy.deepcopy(online)
    for p in target.parameters():
        p.requires_grad_(False)
    distance = make_loss(loss)
    tr = Trainer("mpn", {"online": online}, cfg, run_dir, extra_state={"target": target})
    if resume:
        tr.resume()
    traj_enc.eval().to(tr.device)
    if reg_net is not None:
        reg_net.eval().to(tr.device)
    if isinstance(distance, torch.nn.Module):  # Eq. 13's perceptual network
        distance.to(tr.device)
    pool, fwd = tr.shard(np.arange(len(train_data))), tr.wrapped["online"]

    def step() -> float:
        b = tr.to_device(train_data.sample(tr.draw(pool, cfg.batch), tr.rng))
        with torch.no_grad():
            _, tokens = traj_enc(b["traj"])
            prior = reg_forward(reg_net, traj_enc, b) if mcfg.prior else None
        # The N(k) / mu(k) curriculum runs over the whole budget: steps, or wall minutes when
        # a time limit is set, whichever ends first (the same on every rank, so the EMA
        # targets stay equal).
        frac = tr.progress()
        n_bound = n_schedule(round(1000 * frac), 1000)
        with tr.autocast():
            value = ct_loss(
                fwd,
                target,
                to_signed(b["truth"]),
                mpn_cond(b, prior),
                tokens,
                n_bound,
                distance,
                tr.gen,
            )
        out = tr.optimise(value, {"N": float(n_bound)})
        ema_update(target, online, mu_schedule(round(1000 * frac), 1000))
        return out

    held = held_out_batches(val, cfg.batch, cfg.seed, tr.device, tr.dist.main)
    for b in held:  # the frozen encoder's tokens and prior, computed once
        with torch.no_grad():
            b["tokens"] = traj_enc(b["traj"])[1]
            if mcfg.prior:
                b["prior"] = reg_forward(reg_net, traj_enc, b, b["tokens"])

    def validate() -> dict[str, float]:
        gen = torch.Generator().manual_seed(cfg.seed)  # the same noise at every validation

        def one(b) -> dict[str, torch.Tensor]:
            region = 1 - b["mask"]
            with tr.autocast():
                est = sample(
                    target, mpn_cond(b, b.get("prior")), b["tokens"], to_signed(b["observed"]),
                    b["mask"], sample_steps(1), gen,
                )
            out = {"mse": masked_mse(from_signed(est.float()), b["truth"], region)}
            if "prior" in b:
                out["prior_mse"] = masked_mse(b["prior"], b["truth"], region)
            return out

        return held_out_mean([target], held, one)

    tr.run(step, validate if held else None, progress=progress)
    online.eval()
    target.eval()
    return online, target, tr
