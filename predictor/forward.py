"""Forward passes shared by inference (`predictor.learned`) and training (`predictor.train`).

Inference never imports `predictor.train`; the training code imports these.
"""

from __future__ import annotations

import torch


def to_signed(x: torch.Tensor) -> torch.Tensor:
    """Return a [0, 1] map as the consistency model's [-1, 1] space."""
    return 2.0 * x - 1.0


def from_signed(x: torch.Tensor) -> torch.Tensor:
    """Return a [-1, 1] map as a [0, 1] image."""
    return ((x + 1.0) / 2.0).clamp(0.0, 1.0)


def mpn_cond(b: dict[str, torch.Tensor], prior: torch.Tensor | None) -> torch.Tensor:
    """Return the condition channels: observed image and mask in [-1, 1] (+ prior)."""
    obs = torch.where(b["mask"] > 0.5, to_signed(b["observed"]), torch.zeros_like(b["mask"]))
    parts = [obs, to_signed(b["mask"])]
    if prior is not None:
        parts.append(to_signed(prior))
    return torch.cat(parts, 1)


def reg_forward(
    net, traj_enc, b: dict[str, torch.Tensor], tokens: torch.Tensor | None = None
) -> torch.Tensor:
    """Return unet-reg's map in [0, 1] with observed cells re-imposed.

    ``tokens``: the trajectory encoder's spatial tokens of ``b["traj"]`` when the caller has
    them already (one encoder pass serves the prior, the MPN and the obstacle head).
    """
    if tokens is None:
        with torch.no_grad():
            _, tokens = traj_enc(b["traj"])
    out = torch.sigmoid(net(torch.cat([b["observed"], b["mask"]], 1), None, tokens).float())
    return torch.where(b["mask"] > 0.5, b["observed"], out)


def obstacle_logits(
    net, traj_enc, b: dict[str, torch.Tensor], tokens: torch.Tensor | None = None
) -> torch.Tensor:
    """Return the obstacle head's per-cell logits ``[B, 1, S, S]`` (same inputs as unet-reg;
    ``tokens`` as in `reg_forward`)."""
    if tokens is None:
        with torch.no_grad():
            _, tokens = traj_enc(b["traj"])
    return net(torch.cat([b["observed"], b["mask"]], 1), None, tokens).float()


def map_forward(
    net, traj_enc, b: dict[str, torch.Tensor], tokens: torch.Tensor | None = None
) -> tuple[torch.Tensor, torch.Tensor]:
    """Return 4cnet's map network outputs: ``(map in [0, 1] with observed cells re-imposed,
    obstacle logits)``, both ``[B, 1, S, S]`` (same inputs as unet-reg; ``tokens`` as in
    `reg_forward`)."""
    if tokens is None:
        with torch.no_grad():
            _, tokens = traj_enc(b["traj"])
    out = net(torch.cat([b["observed"], b["mask"]], 1), None, tokens).float()
    img = torch.where(b["mask"] > 0.5, b["observed"], torch.sigmoid(out[:, :1]))
    return img, out[:, 1:2]
