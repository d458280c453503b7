"""AEM (paper ref [14]) and T-AEM: a ResNet encoder-decoder with skips on a fixed window.

Input: the observed image and the target mask (cells to predict) of a square window;
output: the window's map. T-AEM adds the trajectory embedding (from the CMTP trajectory
encoder) to the latent space. The window is fixed (80 x 80 at 224, scaled with the preset);
whole maps are predicted by a sliding-window cascade (``predictor.learned``).
"""

from __future__ import annotations

import copy

import torch
from torch import nn
from torch.nn.utils.fusion import fuse_conv_bn_eval

from predictor.nn.resnet import BasicBlock


class AEMNet(nn.Module):
    """``aem(x [B, 2, W, W], embedding [B, D] | None) -> map [B, 1, W, W]`` in [0, 1]."""

    def __init__(self, width: int = 32, embed_dim: int = 0, levels: int = 3) -> None:
        super().__init__()
        self.stem = nn.Sequential(
            nn.Conv2d(2, width, 3, 1, 1), nn.BatchNorm2d(width), nn.ReLU(inplace=True)
        )
        chans = [width * 2**i for i in range(levels + 1)]
        self.down = nn.ModuleList(
            nn.Sequential(
                BasicBlock(chans[i], chans[i + 1], 2), BasicBlock(chans[i + 1], chans[i + 1])
            )
            for i in range(levels)
        )
        self.embed = nn.Linear(embed_dim, chans[-1]) if embed_dim else None
        self.up = nn.ModuleList()
        for i in range(levels, 0, -1):
            self.up.append(
                nn.ModuleDict(
                    {
                        "up": nn.ConvTranspose2d(chans[i], chans[i - 1], 2, 2),
                        "block": BasicBlock(2 * chans[i - 1], chans[i - 1]),
                    }
                )
            )
        self.head = nn.Conv2d(width, 1, 1)
        self.multiple = 2**levels

    def forward(self, x: torch.Tensor, embedding: torch.Tensor | None = None) -> torch.Tensor:
        """Return the predicted window in [0, 1]."""
        if x.shape[-1] % self.multiple:
            raise ValueError(f"AEM window must be divisible by {self.multiple}, got {x.shape}")
        h = self.stem(x)
        skips = [h]
        for d in self.down:
            h = d(h)
            skips.append(h)
        if self.embed is not None:
            if embedding is None:
                raise ValueError("T-AEM needs the trajectory embedding")
            h = h + self.embed(embedding)[:, :, None, None]
        for j, u in enumerate(self.up):
            h = u["up"](h)
            h = u["block"](torch.cat([h, skips[-2 - j]], dim=1))
        return torch.sigmoid(self.head(h))

    def for_inference(self) -> AEMNet:
        """Return an eval-mode copy with every batch norm folded into its convolution, in
        channels-last memory: the same outputs (to float rounding, about 1e-6), about 1.4x
        faster on a CPU thread (`benchmarks/predictor_speed.py`). Inputs may stay NCHW."""
        net = copy.deepcopy(self).eval()
        net.stem[0] = fuse_conv_bn_eval(net.stem[0], net.stem[1])
        net.stem[1] = nn.Identity()
        for m in net.modules():
            if isinstance(m, BasicBlock):
                m.fold_batch_norm()
        return net.to(memory_format=torch.channels_last)
