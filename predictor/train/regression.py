"""Direct regressors: ``unet-reg`` (full map) and AEM / T-AEM (fixed window, paper ref [14]).

Both predict the map image in [0, 1] and are trained with MSE on the cells to predict (the
unobserved ones); observed cells are given. The trajectory encoder is frozen (CMTP).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch

from predictor.forward import map_forward, obstacle_logits, reg_forward
from predictor.losses import sobel_edges
from predictor.metrics import NEAR_RADIUS_M
from predictor.presets import Preset
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig, Trainer, held_out_batches, held_out_mean


def masked_mse(pred: torch.Tensor, truth: torch.Tensor, region: torch.Tensor) -> torch.Tensor:
    """Return the mean squared error over ``region`` cells (1 = counted)."""
    return ((pred - truth) ** 2 * region).sum() / region.sum().clamp_min(1.0)


def masked_edge_l1(pred: torch.Tensor, truth: torch.Tensor, region: torch.Tensor) -> torch.Tensor:
    """Return the mean |Sobel(pred) - Sobel(truth)| over ``region`` cells (Eq. 12's edge
    loss restricted to the predicted cells; the Sobel magnitudes of [0, 1] maps)."""
    d = (sobel_edges(pred) - sobel_edges(truth)).abs()
    return (d * region).sum() / region.sum().clamp_min(1.0)


def near_band(mask: torch.Tensor, radius_cells: float) -> torch.Tensor:
    """Return float ``[B, 1, H, W]``: 1 on unobserved cells within ``radius_cells`` (a disc)
    of an observed cell of ``mask [B, 1, H, W]``, else 0."""
    r = int(np.floor(radius_cells))
    if r < 1:
        return torch.zeros_like(mask)
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    disc = torch.from_numpy((yy**2 + xx**2 <= radius_cells**2).astype(np.float32))
    disc = disc.to(mask.device, mask.dtype)[None, None]
    near = torch.nn.functional.conv2d(mask, disc, padding=r) > 0.5
    return near.to(mask.dtype) * (1 - mask)


def _train_unet(
    name: str,
    loss_fn,
    train_data: ArrayData,
    preset: Preset,
    traj_enc,
    cfg: TrainConfig,
    run_dir: Path,
    init=None,
    resume: bool = False,
    progress: bool = True,
    stem: str = "unet_reg",
    warm_start=None,
    val: ArrayData | None = None,
):
    """Train a full-map U-Net built by weights ``stem``'s config (unet-reg's shape, or the
    map network's) on ``loss_fn(net, batch, autocast) -> (loss, logged parts | None)``;
    return ``(net, trainer)``. With ``init``, the network starts from its weights:
    ``warm_start(net, init)``, by default a plain copy of the state dict. With ``val``, the
    same loss on its fixed held-out batches is logged every ``val_every`` steps
    (``val_loss`` and the parts in loss.csv and loss.png)."""
    torch.manual_seed(cfg.seed)
    net = preset.weights_config(stem).build(traj_enc.token_dim)
    if init is not None:
        if warm_start is None:
            net.load_state_dict(init.state_dict())
        else:
            warm_start(net, init)
    tr = Trainer(name, {"net": net}, cfg, run_dir)
    traj_enc.eval().to(tr.device)
    if resume:
        tr.resume()
    pool, fwd = tr.shard(np.arange(len(train_data))), tr.wrapped["net"]

    def step() -> float:
        b = tr.to_device(train_data.sample(tr.draw(pool, cfg.batch), tr.rng))
        loss, parts = loss_fn(fwd, b, tr.autocast)
        return tr.optimise(loss, parts)

    held = held_out_batches(val, cfg.batch, cfg.seed, tr.device, tr.dist.main)

    def validate() -> dict[str, float]:
        def one(b):
            loss, parts = loss_fn(net, b, tr.autocast)
            return {"loss": loss, **(parts or {})}

        return held_out_mean([net], held, one)

    tr.run(step, validate if held else None, progress=progress)
    net.eval()
    return net, tr


def train_reg(
    train_data: ArrayData,
    preset: Preset,
    traj_enc,
    cfg: TrainConfig,
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    val: ArrayData | None = None,
):
    """Train unet-reg; return ``(net, trainer)`` (``val``: see `_train_unet`)."""

    def loss(net, b, autocast) -> torch.Tensor:
        with autocast():
            pred = reg_forward(net, traj_enc, b)
            return masked_mse(pred.float(), b["truth"], 1 - b["mask"]), None

    return _train_unet(
        "unet-reg", loss, train_data, preset, traj_enc, cfg, run_dir, None, resume, progress,
        val=val,
    )


def random_windows(
    b: dict[str, torch.Tensor], window: int, rng: np.random.Generator
) -> dict[str, torch.Tensor]:
    """Return window crops of a batch, each placed on a random unobserved cell."""
    n, _, s, _ = b["truth"].shape
    out: dict[str, list[torch.Tensor]] = {k: [] for k in ("truth", "observed", "mask")}
    for i in range(n):
        un = np.argwhere(b["mask"][i, 0].numpy() < 0.5)
        if len(un):
            r, c = un[rng.integers(len(un))]
        else:
            r, c = rng.integers(0, s, 2)
        r0 = int(np.clip(r - window // 2, 0, s - window))
        c0 = int(np.clip(c - window // 2, 0, s - window))
        for k in out:
            out[k].append(b[k][i, :, r0 : r0 + window, c0 : c0 + window])
    return {k: torch.stack(v) for k, v in out.items()}


def train_aem(
    train_data: ArrayData,
    preset: Preset,
    traj_enc,
    cfg: TrainConfig,
    run_dir: Path,
    trajectory: bool,
    resume: bool = False,
    progress: bool = True,
    val: ArrayData | None = None,
):
    """Train AEM (or T-AEM with ``trajectory``); return ``(net, trainer)``. With ``val``,
    the masked MSE on fixed windows of its held-out samples (one window each, drawn once)
    is logged every ``val_every`` steps as ``val_loss``."""
    torch.manual_seed(cfg.seed)
    acfg = preset.weights_config("taem" if trajectory else "aem")
    net = acfg.build(preset.encoder.embed_dim)  # the embedding is used with trajectory only
    tr = Trainer("taem" if trajectory else "aem", {"net": net}, cfg, run_dir)
    if resume:
        tr.resume()
    traj_enc.eval().to(tr.device)
    pool, fwd = tr.shard(np.arange(len(train_data))), tr.wrapped["net"]

    def windows(b, rng) -> dict[str, torch.Tensor]:
        emb = None
        if trajectory:
            with torch.no_grad():
                emb, _ = traj_enc(tr.to_device({"traj": b["traj"]})["traj"])
        w = tr.to_device(random_windows(b, acfg.window, rng))  # crops on the CPU
        return {**w, "emb": emb} if emb is not None else w

    def window_loss(net, w) -> torch.Tensor:
        target = 1 - w["mask"]
        with tr.autocast():
            pred = net(torch.cat([w["observed"], target], 1), w.get("emb")).float()
            return masked_mse(pred, w["truth"], target)

    def step() -> float:
        b = train_data.sample(tr.draw(pool, cfg.batch), tr.rng)
        return tr.optimise(window_loss(fwd, windows(b, tr.rng)))

    # Held-out windows: CPU batches, cropped once with a generator of their own.
    wrng = np.random.default_rng(cfg.seed)
    cpu = torch.device("cpu")
    held = [windows(b, wrng) for b in held_out_batches(val, cfg.batch, cfg.seed, cpu, tr.dist.main)]

    def validate() -> dict[str, float]:
        return held_out_mean([net], held, lambda w: {"loss": window_loss(net, w)})

    tr.run(step, validate if held else None, progress=progress)
    net.eval()
    return net, tr


def bce_dice(logits: torch.Tensor, target: torch.Tensor, region: torch.Tensor) -> torch.Tensor:
    """Return BCE + soft Dice (1 - Dice) over ``region`` cells: the obstacle head's loss."""
    bce = torch.nn.functional.binary_cross_entropy_with_logits(logits, target, reduction="none")
    bce = (bce * region).sum() / region.sum().clamp_min(1.0)
    p = torch.sigmoid(logits) * region
    t = target * region
    dice = (2 * (p * t).sum() + 1.0) / (p.sum() + t.sum() + 1.0)
    return bce + (1.0 - dice)


def train_obstacle_head(
    train_data: ArrayData,
    preset: Preset,
    traj_enc,
    cfg: TrainConfig,
    run_dir: Path,
    init=None,
    resume: bool = False,
    progress: bool = True,
    val: ArrayData | None = None,
):
    """Train the obstacle head (unet-reg's U-Net, warm-started from ``init``) with BCE + Dice
    on the unobserved cells; return ``(net, trainer)`` (``val``: see `_train_unet`).

    Regression trained with MSE hedges at obstacles (its map is a conditional mean); a head
    trained for overlap decides them, which is what OIOU and the planner's obstacle test see.
    """

    def loss(net, b, autocast) -> torch.Tensor:
        target = (b["truth"] > 0.9).float()  # obstacle cells are 255 in the truth image
        with autocast():
            logits = obstacle_logits(net, traj_enc, b)
        return bce_dice(logits.float(), target, 1 - b["mask"]), None

    return _train_unet(
        "obstacle-head", loss, train_data, preset, traj_enc, cfg, run_dir, init, resume, progress,
        val=val,
    )


MAP_NET_OBSTACLE_WEIGHT = 0.05
"""Weight of BCE + Dice against the map's masked MSE in the map network's loss: the held-out
MSE of a [0, 1] map is about 0.04 and BCE + Dice about 0.8, so both terms start equal."""


def map_net_init(net, reg) -> None:
    """Warm-start 4cnet's map network from unet-reg ``reg``: the trunk and the map output are
    unet-reg's; the obstacle output starts as a steep copy of the map logit centred on 0.6
    (unet-reg's calibrated obstacle threshold), so the first decisions are unet-reg's."""
    state = reg.state_dict()
    own = net.state_dict()
    for k, v in state.items():
        if not k.startswith("out."):
            own[k].copy_(v)
    gain, centre = 4.0, float(np.log(0.6 / 0.4))
    with torch.no_grad():
        own["out.weight"][0].copy_(state["out.weight"][0])
        own["out.bias"][0].copy_(state["out.bias"][0])
        own["out.weight"][1].copy_(gain * state["out.weight"][0])
        own["out.bias"][1].copy_(gain * (state["out.bias"][0] - centre))
    net.load_state_dict(own)


def train_map_net(
    train_data: ArrayData,
    preset: Preset,
    traj_enc,
    cfg: TrainConfig,
    run_dir: Path,
    init=None,
    resume: bool = False,
    progress: bool = True,
    stem: str = "map_net",
    edge_weight: float = 0.0,
    near_weight: float = 0.0,
    val: ArrayData | None = None,
):
    """Train 4cnet's map network ``stem`` (map + obstacle logits; map_net warm-started from
    unet-reg ``init``, map_net_ft a copy of the map network ``init``) with masked MSE on the
    map plus `MAP_NET_OBSTACLE_WEIGHT` x (BCE + Dice) on the obstacle logits, both over the
    unobserved cells, plus ``edge_weight`` x `masked_edge_l1` of the map, plus
    ``near_weight`` x (BCE + Dice) over the `near_band` (unobserved cells within
    `NEAR_RADIUS_M` of observed ones: the obstacles that pay in the loop); return
    ``(net, trainer)``."""
    near_cells = NEAR_RADIUS_M * preset.cells / preset.world_size

    def loss(net, b, autocast):
        region = 1 - b["mask"]
        with autocast():
            img, logits = map_forward(net, traj_enc, b)
        target = (b["truth"] > 0.9).float()  # obstacle cells are 255 in the truth image
        mse = masked_mse(img.float(), b["truth"], region)
        obstacle = bce_dice(logits.float(), target, region)
        parts = {"mse": float(mse.detach()), "bce_dice": float(obstacle.detach())}
        total = mse + MAP_NET_OBSTACLE_WEIGHT * obstacle
        if edge_weight:
            edge = masked_edge_l1(img.float(), b["truth"], region)
            parts["edge"] = float(edge.detach())
            total = total + edge_weight * edge
        if near_weight:
            near = bce_dice(logits.float(), target, near_band(b["mask"], near_cells))
            parts["near"] = float(near.detach())
            total = total + near_weight * near
        return total, parts

    return _train_unet(
        "map-net", loss, train_data, preset, traj_enc, cfg, run_dir, init, resume, progress,
        stem=stem,
        # map_net_ft starts as a plain copy of its start (warm_start None).
        warm_start=map_net_init if stem == "map_net" else None,
        val=val,
    )
