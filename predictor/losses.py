"""Training losses: Eq. 11-13 (perceptual + Sobel edge) and weight-free alternatives.

Each loss is ``loss(pred, target) -> [B]`` on maps in [-1, 1] so the consistency trainer can
use any of them as its distance.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
from torch import nn
from torch.nn import functional as F

LOSSES = ("lpips-sobel", "mse", "pseudo-huber", "mse-sobel")

_SOBEL_X = torch.tensor([[-1.0, 0.0, 1.0], [-2.0, 0.0, 2.0], [-1.0, 0.0, 1.0]])


def sobel_edges(x: torch.Tensor) -> torch.Tensor:
    """Return the Sobel gradient magnitude ``[B, 1, H, W]`` of ``[B, 1, H, W]`` maps."""
    k = torch.stack([_SOBEL_X, _SOBEL_X.T])[:, None].to(x)
    g = F.conv2d(F.pad(x, (1, 1, 1, 1), mode="replicate"), k)
    return torch.sqrt(g.pow(2).sum(1, keepdim=True) + 1e-12)


def sobel_loss(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Return Eq. 12's edge loss: mean |Sobel(pred) - Sobel(target)| per sample ``[B]``."""
    return (sobel_edges(pred) - sobel_edges(target)).abs().mean(dim=(1, 2, 3))


def pseudo_huber(pred: torch.Tensor, target: torch.Tensor, c: float = 0.03) -> torch.Tensor:
    """Return the pseudo-Huber distance sqrt(|d|^2 + c^2) - c per sample ``[B]``."""
    d = (pred - target).flatten(1)
    return torch.sqrt(d.pow(2).mean(1) + c**2) - c


def mse(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Return the per-sample mean squared error ``[B]``."""
    return (pred - target).pow(2).mean(dim=(1, 2, 3))


class PerceptualSobel(nn.Module):
    """Eq. 13: ``a * LPIPS + b * Sobel`` with a = 0.1, b = 0.04 (shift-tolerant LPIPS)."""

    def __init__(self, a: float = 0.1, b: float = 0.04) -> None:
        super().__init__()
        from predictor.perceptual import STLPIPS

        self.lpips = STLPIPS()
        self.a, self.b = a, b

    def forward(self, pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
        """Return the per-sample loss ``[B]``."""
        return self.a * self.lpips(pred, target) + self.b * sobel_loss(pred, target)


def make_loss(name: str) -> Callable[[torch.Tensor, torch.Tensor], torch.Tensor]:
    """Return the loss called ``name`` (see LOSSES); raise naming the choices."""
    if name == "lpips-sobel":
        return PerceptualSobel()
    if name == "mse":
        return mse
    if name == "pseudo-huber":
        return pseudo_huber
    if name == "mse-sobel":
        return lambda p, t: mse(p, t) + 0.04 * sobel_loss(p, t)
    raise ValueError(f"unknown loss {name!r}; choose one of {', '.join(LOSSES)}")
