"""Shift-tolerant LPIPS (Ghildyal & Liu 2022, ``stlpips-pytorch``, BSD-2) without torchvision.

The ``lpips`` package downloads its AlexNet backbone at construction, which fails offline;
``stlpips-pytorch`` ships the full shift-tolerant AlexNet + linear heads in its wheel, but
imports torchvision, torchsummary and IPython at top level (none of which this project
installs). This module rebuilds the same network here and loads the wheel's weight file
directly (``weights/vST0.0/alex_shift_tolerant.pth``), so nothing else is imported. Install
the wheel with ``pip install --no-deps stlpips-pytorch`` (without ``--no-deps`` pip would
replace the CPU torch with a CUDA build). A test checks this module against the original.
"""

from __future__ import annotations

import importlib.util
from pathlib import Path

import torch
from torch import nn
from torch.nn import functional as F

_CHANNELS = (64, 192, 384, 256, 256)


def stlpips_weights_path() -> Path:
    """Return the shipped shift-tolerant AlexNet weight file; raise naming the fix if absent."""
    spec = importlib.util.find_spec("stlpips_pytorch")
    if spec is None or spec.origin is None:
        raise FileNotFoundError(
            "stlpips-pytorch is not installed; install it with "
            "`pip install --no-deps stlpips-pytorch` (make install does this)"
        )
    path = Path(spec.origin).parent / "weights" / "vST0.0" / "alex_shift_tolerant.pth"
    if not path.is_file():
        raise FileNotFoundError(f"{path} is missing; reinstall stlpips-pytorch (--no-deps)")
    return path


class BlurDown(nn.Module):
    """Anti-aliased stride-2 downsampling: reflect pad 2, [1 2 1]^2 / 16 blur (pad_more)."""

    def __init__(self, channels: int) -> None:
        super().__init__()
        a = torch.tensor([1.0, 2.0, 1.0])
        f = a[:, None] * a[None, :]
        self.register_buffer("filt", (f / f.sum())[None, None].repeat(channels, 1, 1, 1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the blurred, 2x-subsampled input."""
        return F.conv2d(
            F.pad(x, (2, 2, 2, 2), mode="reflect"), self.filt, stride=2, groups=x.shape[1]
        )


class ShiftTolerantAlex(nn.Module):
    """The 'shift_tolerant' AlexNet trunk of stlpips: five feature taps."""

    def __init__(self) -> None:
        super().__init__()
        self.slice1 = nn.Sequential(nn.Conv2d(3, 64, 11, 1, 2), BlurDown(64), nn.ReLU())
        self.slice2 = nn.Sequential(
            nn.MaxPool2d(3, 1), BlurDown(64), nn.Conv2d(64, 192, 5, 1, 2), nn.ReLU()
        )
        self.slice3 = nn.Sequential(
            nn.MaxPool2d(3, 1), BlurDown(192), nn.Conv2d(192, 384, 3, 1, 1), nn.ReLU()
        )
        self.slice4 = nn.Sequential(nn.Conv2d(384, 256, 3, 1, 1), nn.ReLU())
        self.slice5 = nn.Sequential(nn.Conv2d(256, 256, 3, 1, 1), nn.ReLU())

    def forward(self, x: torch.Tensor) -> list[torch.Tensor]:
        """Return the five ReLU feature maps."""
        out = []
        for s in (self.slice1, self.slice2, self.slice3, self.slice4, self.slice5):
            x = s(x)
            out.append(x)
        return out


# The original's module indices, so its state dict loads as is.
_KEYMAP = {
    "net.slice1.0": "net.slice1.0",
    "net.slice1.1": "net.slice1.1",
    "net.slice2.4": "net.slice2.1",
    "net.slice2.5": "net.slice2.2",
    "net.slice3.8": "net.slice3.1",
    "net.slice3.9": "net.slice3.2",
    "net.slice4.11": "net.slice4.0",
    "net.slice5.13": "net.slice5.0",
}


class STLPIPS(nn.Module):
    """``loss(a, b) -> [B]`` shift-tolerant LPIPS distance of images in [-1, 1] (1 or 3 ch)."""

    def __init__(self, weights: Path | None = None) -> None:
        super().__init__()
        self.register_buffer("shift", torch.tensor([-0.030, -0.088, -0.188])[None, :, None, None])
        self.register_buffer("scale", torch.tensor([0.458, 0.448, 0.450])[None, :, None, None])
        self.net = ShiftTolerantAlex()
        self.lins = nn.ModuleList(nn.Conv2d(c, 1, 1, bias=False) for c in _CHANNELS)
        path = weights or stlpips_weights_path()
        sd = torch.load(path, map_location="cpu", weights_only=True)
        mapped = {}
        for k, v in sd.items():
            if k.startswith("lin"):
                mapped[f"lins.{k[3]}.weight"] = v
            elif k.startswith("scaling_layer"):
                continue
            else:
                prefix, leaf = k.rsplit(".", 1)
                mapped[f"{_KEYMAP[prefix]}.{leaf}"] = v
        missing, unexpected = self.load_state_dict(mapped, strict=False)
        if unexpected or [m for m in missing if m not in ("shift", "scale")]:
            raise ValueError(
                f"{path}: unexpected STLPIPS weights (missing {missing}, "
                f"unexpected {unexpected}); reinstall stlpips-pytorch 0.0.2"
            )
        self.eval()
        for p in self.parameters():
            p.requires_grad_(False)

    def forward(self, a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
        """Return the per-sample distance ``[B]`` between images ``a`` and ``b`` in [-1, 1]."""
        if a.shape[1] == 1:
            a, b = a.expand(-1, 3, -1, -1), b.expand(-1, 3, -1, -1)
        fa = self.net((a - self.shift) / self.scale)
        fb = self.net((b - self.shift) / self.scale)
        total = 0.0
        for x, y, lin in zip(fa, fb, self.lins, strict=True):
            x = x / (x.pow(2).sum(1, keepdim=True).sqrt() + 1e-10)
            y = y / (y.pow(2).sum(1, keepdim=True).sqrt() + 1e-10)
            total = total + lin((x - y) ** 2).mean(dim=(2, 3))
        return total[:, 0]
