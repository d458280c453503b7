"""The confidence network (CN, paper Sec. IV.B.3): a residual fully convolutional autoencoder.

Input ``[predicted image, trajectory image, observed mask]``; output per-cell confidence in
[0, 1] (1 = the prediction is right). Encoder: ``depth`` residual conv blocks, the first
three halving the resolution, then a 1x1 latent bottleneck; the decoder mirrors it with
transposed convolutions (paper: depth 6; Table IV also tries 2 and 4).
"""

from __future__ import annotations

import torch
from torch import nn


class ResBlock(nn.Module):
    """conv-BN-ReLU-conv-BN with a shortcut; ``transpose`` upsamples 2x when stride is 2."""

    def __init__(self, cin: int, cout: int, stride: int, transpose: bool = False) -> None:
        super().__init__()
        if transpose and stride == 2:
            first: nn.Module = nn.ConvTranspose2d(cin, cout, 4, 2, 1)
            short: nn.Module = nn.ConvTranspose2d(cin, cout, 2, 2)
        else:
            first = nn.Conv2d(cin, cout, 3, stride, 1)
            short = (
                nn.Identity() if cin == cout and stride == 1 else nn.Conv2d(cin, cout, 1, stride)
            )
        self.body = nn.Sequential(
            first,
            nn.BatchNorm2d(cout),
            nn.ReLU(inplace=True),
            nn.Conv2d(cout, cout, 3, 1, 1),
            nn.BatchNorm2d(cout),
        )
        self.short = short

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the block output."""
        return torch.relu(self.body(x) + self.short(x))


class ConfidenceNet(nn.Module):
    """``cn(x [B, 3, H, W]) -> confidence [B, 1, H, W]`` in [0, 1]."""

    def __init__(self, depth: int = 6, width: int = 32, latent: int = 16) -> None:
        super().__init__()
        if depth < 1:
            raise ValueError(f"ConfidenceNet depth must be >= 1, got {depth}")
        downs = min(3, depth)
        chans = [min(width * 2 ** min(i, 3), 8 * width) for i in range(depth)]
        enc, cin = [], 3
        for i, c in enumerate(chans):
            enc.append(ResBlock(cin, c, 2 if i < downs else 1))
            cin = c
        self.encoder = nn.Sequential(*enc)
        self.to_latent = nn.Conv2d(cin, latent, 1)
        dec, cin = [], latent
        for i, c in reversed(list(enumerate(chans))):
            dec.append(ResBlock(cin, c, 2 if i < downs else 1, transpose=True))
            cin = c
        self.decoder = nn.Sequential(*dec)
        self.head = nn.Conv2d(cin, 1, 3, 1, 1)
        self.multiple = 2**downs

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return confidence in [0, 1]."""
        if x.shape[-1] % self.multiple or x.shape[-2] % self.multiple:
            raise ValueError(f"ConfidenceNet needs H, W divisible by {self.multiple}")
        return torch.sigmoid(self.head(self.decoder(self.to_latent(self.encoder(x)))))
