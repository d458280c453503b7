"""Contrastive map-trajectory pretraining (CMTP, paper Sec. IV.B.1 and VI.A, Eq. 7).

A map encoder sees the ground-truth map, a trajectory encoder the binary trajectory image of
the same sample; matching pairs in a batch are pulled together, the rest pushed apart, by a
symmetric cross-entropy over cosine similarities divided by a temperature. Only the
trajectory encoder is kept for inference. Samples with no other robots carry no trajectory
and are left out.
"""

from __future__ import annotations

import copy
from pathlib import Path

import numpy as np
import torch
from torch.nn import functional as F

from predictor.models import config_dict
from predictor.presets import Preset
from predictor.train.data import ArrayData
from predictor.train.loop import TrainConfig, Trainer
from testbed.core.config import ConfigError

TEMPERATURE = 0.07


def clip_loss(zm: torch.Tensor, zt: torch.Tensor, temperature: float = TEMPERATURE) -> torch.Tensor:
    """Return Eq. 7: symmetric InfoNCE of L2-normalised map and trajectory embeddings."""
    logits = zt @ zm.T / temperature
    target = torch.arange(len(zm), device=zm.device)
    return 0.5 * (F.cross_entropy(logits, target) + F.cross_entropy(logits.T, target))


@torch.no_grad()
def retrieval(map_enc, traj_enc, data: ArrayData, n: int = 500, seed: int = 0) -> dict[str, float]:
    """Return top-1/top-5 retrieval accuracy (trajectory -> map and map -> trajectory).

    One sample per map: samples of the same map share its ground truth, so duplicates would
    tie with the true match. Runs on the encoders' device.
    """
    rng = np.random.default_rng(seed)
    idx = one_per_map(data, np.flatnonzero(data.n_robots > 0))
    idx = rng.choice(idx, size=min(n, len(idx)), replace=False)
    b = data.sample(idx, rng, csp=data.trajectories.shape[1] - 1)
    dev = next(map_enc.parameters()).device
    b = {k: v.to(dev) for k, v in b.items()}
    map_enc.eval()
    traj_enc.eval()
    zm = torch.cat([map_enc(b["truth"][i : i + 100])[0] for i in range(0, len(idx), 100)])
    zt = torch.cat([traj_enc(b["traj"][i : i + 100])[0] for i in range(0, len(idx), 100)])
    map_enc.train()
    traj_enc.train()
    sim = zt @ zm.T
    target = torch.arange(len(idx), device=dev)
    out = {}
    for name, s in (("traj_to_map", sim), ("map_to_traj", sim.T)):
        rank = (s > s[target, target][:, None]).sum(1)
        out[f"{name}_top1"] = float((rank < 1).float().mean())
        out[f"{name}_top5"] = float((rank < 5).float().mean())
    out["chance_top1"] = 1.0 / len(idx)
    return out


def one_per_map(data: ArrayData, idx: np.ndarray) -> np.ndarray:
    """Return the first of ``idx`` for each map (samples of one map share its ground truth,
    so a retrieval over duplicates would tie with the true match), in sample order."""
    if data.map_id is None:
        return idx
    _, first = np.unique(data.map_id[idx], return_index=True)
    return idx[np.sort(first)]


def train(
    train_data: ArrayData,
    val_data: ArrayData,
    preset: Preset,
    cfg: TrainConfig,
    run_dir: Path,
    resume: bool = False,
    progress: bool = True,
    encoder=None,
):
    """Train both encoders (``encoder``: their architecture config, None = the preset's
    pooled one); return ``(traj_encoder, metrics, trainer)``.

    Under several processes each rank draws from its shard of the samples with other robots,
    and the retrieval metrics are computed on rank 0 alone (empty elsewhere)."""
    torch.manual_seed(cfg.seed)
    enc = preset.encoder if encoder is None else encoder
    map_enc = enc.build(1)
    traj_enc = enc.build(1)
    # The pair with the best held-out retrieval so far (early stopping, as the paper's CMTP:
    # its best validation loss came at epoch 15 of 56); kept in the checkpoint.
    best = {"best_map": copy.deepcopy(map_enc), "best_traj": copy.deepcopy(traj_enc)}
    tr = Trainer("cmtp", {"map": map_enc, "traj": traj_enc}, cfg, run_dir, extra_state=best)
    if resume:
        tr.resume()
    pool = tr.shard(np.flatnonzero(train_data.n_robots > 0))
    if len(pool) < cfg.batch:
        share = " per process" if tr.dist.active else ""
        raise ConfigError(
            f"cmtp: --batch {cfg.batch} is more than the {len(pool)} training samples with "
            f"other robots{share} (a batch holds distinct samples); lower --batch"
        )
    fwd_map, fwd_traj = tr.wrapped["map"], tr.wrapped["traj"]

    def step() -> float:
        idx = tr.rng.choice(pool, size=cfg.batch, replace=False)
        b = train_data.sample(idx, tr.rng)
        truth, traj = dihedral(b["truth"], b["traj"], tr.rng.integers(0, 8, len(idx)))
        truth, traj = tr.to_device({"truth": truth, "traj": traj}).values()
        with tr.autocast():
            zm, _ = fwd_map(truth)
            zt, _ = fwd_traj(traj)
            loss = clip_loss(zm.float(), zt.float())
        return tr.optimise(loss)

    def validate() -> dict[str, float]:
        m = retrieval(map_enc, traj_enc, val_data, 300)
        if m[SCORE[0]] + m[SCORE[1]] > best_score(tr.history):
            best["best_map"].load_state_dict(map_enc.state_dict())
            best["best_traj"].load_state_dict(traj_enc.state_dict())
        return m

    tr.run(step, validate, progress)
    if tr.dist.main:
        final = retrieval(map_enc, traj_enc, val_data, 300)
        if final[SCORE[0]] + final[SCORE[1]] < best_score(tr.history):
            map_enc.load_state_dict(best["best_map"].state_dict())
            traj_enc.load_state_dict(best["best_traj"].state_dict())
    metrics = retrieval(map_enc, traj_enc, val_data, 1000) if tr.dist.main else {}
    if tr.dist.main:
        metrics["selected_step"] = selected_step(tr.history, final, tr.step)
    traj_enc.eval()
    return traj_enc, {**metrics, "encoder": config_dict(enc)}, tr


SCORE = ("traj_to_map_top5", "map_to_traj_top5")
"""Held-out retrieval the early stopping maximises: top-5 both ways, summed."""


def _val_scores(history: list[dict]) -> list[tuple[float, int]]:
    """Return ``(score, step)`` of every logged validation row of a run's history."""
    a, b = (f"val_{k}" for k in SCORE)
    return [(h[a] + h[b], h["step"]) for h in history if h.get(a) is not None]


def best_score(history: list[dict]) -> float:
    """Return the best logged validation score (`SCORE`) of a run's history, or -1."""
    return max((score for score, _ in _val_scores(history)), default=-1.0)


def selected_step(history: list[dict], final: dict[str, float], last: int) -> int:
    """Return the step of the encoders kept: the last one unless an earlier validation
    scored better (the first such step on ties)."""
    top = best_score(history)
    if final[SCORE[0]] + final[SCORE[1]] >= top:
        return last
    return int(next(step for score, step in _val_scores(history) if score == top))


def dihedral(
    a: torch.Tensor, b: torch.Tensor, k: np.ndarray
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return ``a`` and ``b`` ``[B, C, S, S]`` with sample i of both turned by the same one of
    the eight symmetries of the square (``k[i]``: rotations by 90 degrees x k % 4, mirrored
    when k >= 4). A map and the trajectories driven on it stay a matching pair, so CMTP
    sees eight times as many pairs."""
    out_a, out_b = a.clone(), b.clone()
    for i, ki in enumerate(np.asarray(k)):
        x, y = a[i], b[i]
        if ki >= 4:
            x, y = x.flip(-1), y.flip(-1)
        out_a[i] = torch.rot90(x, int(ki) % 4, dims=(-2, -1))
        out_b[i] = torch.rot90(y, int(ki) % 4, dims=(-2, -1))
    return out_a, out_b
