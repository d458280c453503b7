"""ResNets written here (torchvision does not import beside the CPU torch on this machine).

He et al. 2016: basic blocks for depths 18/34, bottlenecks for 50. ``width`` scales every
stage (64 in the paper's networks); ``stem_stride`` 1 keeps small maps (64 x 64) from
shrinking to nothing, 4 is the ImageNet stem (conv stride 2 + max-pool).
"""

from __future__ import annotations

import torch
from torch import nn

_LAYERS = {10: (1, 1, 1, 1), 18: (2, 2, 2, 2), 34: (3, 4, 6, 3), 50: (3, 4, 6, 3)}


class BasicBlock(nn.Module):
    """Two 3x3 convolutions with an identity (or 1x1 projection) shortcut."""

    expansion = 1

    def __init__(self, cin: int, cout: int, stride: int = 1) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, stride, 1, bias=False)
        self.bn1 = nn.BatchNorm2d(cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, 1, 1, bias=False)
        self.bn2 = nn.BatchNorm2d(cout)
        self.short = (
            nn.Identity()
            if stride == 1 and cin == cout
            else nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
        )

    def fold_batch_norm(self) -> None:
        """Fold each (eval-mode) batch norm into the convolution before it (inference only)."""
        from torch.nn.utils.fusion import fuse_conv_bn_eval

        self.conv1, self.bn1 = fuse_conv_bn_eval(self.conv1, self.bn1), nn.Identity()
        self.conv2, self.bn2 = fuse_conv_bn_eval(self.conv2, self.bn2), nn.Identity()
        if isinstance(self.short, nn.Sequential):
            self.short = fuse_conv_bn_eval(self.short[0], self.short[1])

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the block output."""
        y = torch.relu(self.bn1(self.conv1(x)))
        return torch.relu(self.bn2(self.conv2(y)) + self.short(x))


class Bottleneck(nn.Module):
    """1x1 - 3x3 - 1x1 bottleneck with 4x expansion (ResNet-50)."""

    expansion = 4

    def __init__(self, cin: int, cmid: int, stride: int = 1) -> None:
        super().__init__()
        cout = cmid * 4
        self.body = nn.Sequential(
            nn.Conv2d(cin, cmid, 1, bias=False),
            nn.BatchNorm2d(cmid),
            nn.ReLU(inplace=True),
            nn.Conv2d(cmid, cmid, 3, stride, 1, bias=False),
            nn.BatchNorm2d(cmid),
            nn.ReLU(inplace=True),
            nn.Conv2d(cmid, cout, 1, bias=False),
            nn.BatchNorm2d(cout),
        )
        self.short = (
            nn.Identity()
            if stride == 1 and cin == cout
            else nn.Sequential(nn.Conv2d(cin, cout, 1, stride, bias=False), nn.BatchNorm2d(cout))
        )

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the block output."""
        return torch.relu(self.body(x) + self.short(x))


class ResNet(nn.Module):
    """A ResNet trunk: ``forward`` returns the last stage's feature map ``[B, C, h, w]``."""

    def __init__(
        self, in_channels: int, depth: int = 18, width: int = 64, stem_stride: int = 1
    ) -> None:
        super().__init__()
        if depth not in _LAYERS:
            raise ValueError(f"ResNet depth must be one of {sorted(_LAYERS)}, got {depth}")
        block = Bottleneck if depth >= 50 else BasicBlock
        stem: list[nn.Module] = [
            nn.Conv2d(
                in_channels,
                width,
                7 if stem_stride > 1 else 3,
                2 if stem_stride > 1 else 1,
                3 if stem_stride > 1 else 1,
                bias=False,
            ),
            nn.BatchNorm2d(width),
            nn.ReLU(inplace=True),
        ]
        if stem_stride >= 4:
            stem.append(nn.MaxPool2d(3, 2, 1))
        self.stem = nn.Sequential(*stem)
        stages = []
        cin = width
        for i, n in enumerate(_LAYERS[depth]):
            c = width * 2**i
            blocks = []
            for j in range(n):
                blocks.append(block(cin, c, 2 if (j == 0 and i > 0) else 1))
                cin = c * block.expansion
            stages.append(nn.Sequential(*blocks))
        self.stages = nn.Sequential(*stages)
        self.out_channels = cin

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """Return the feature map of the last stage."""
        return self.stages(self.stem(x))


class Encoder(nn.Module):
    """ResNet + global pooling + two-layer projection head (CMTP encoders, Eq. 7).

    ``forward`` returns ``(embedding [B, D] L2-normalised, tokens [B, h*w, C])``; the tokens
    (the last feature map, flattened) are what the MPN's cross-attention attends to.
    """

    def __init__(
        self,
        in_channels: int,
        depth: int,
        width: int,
        embed_dim: int,
        dropout: float = 0.3,
        stem_stride: int = 1,
    ) -> None:
        super().__init__()
        self.trunk = ResNet(in_channels, depth, width, stem_stride)
        c = self.trunk.out_channels
        self.head = nn.Sequential(
            nn.Linear(c, c),
            nn.ReLU(inplace=True),
            nn.Dropout(dropout),
            nn.Linear(c, embed_dim),
        )
        self.token_dim = c

    def forward(self, x: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Return the normalised embedding and the spatial tokens."""
        f = self.trunk(x)
        tokens = f.flatten(2).transpose(1, 2)
        z = self.head(f.mean(dim=(2, 3)))
        return nn.functional.normalize(z, dim=-1), tokens
