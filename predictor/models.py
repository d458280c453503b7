"""Architecture configs of the networks (the presets that combine them: `predictor.presets`).

Each config is a frozen dataclass (a docstring under every field) that builds its network;
the config is stored in the weights' sidecar and checked on load. Importing this module does
not import torch (the networks are imported when built), so the presets are cheap to read.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from torch import nn

    from predictor.consistency import Denoiser
    from predictor.nn.aem import AEMNet
    from predictor.nn.confidence import ConfidenceNet
    from predictor.nn.resnet import Encoder
    from predictor.nn.unet import UNet


@dataclass(frozen=True)
class EncoderConfig:
    """A CMTP encoder (map or trajectory): ResNet + two-layer projection head."""

    depth: int = 18
    """ResNet depth: 10, 18, 34 or 50 (paper: 50)."""
    width: int = 32
    """Channels of the first ResNet stage (paper: 64)."""
    embed_dim: int = 128
    """Projection (embedding) size of Eq. 7."""
    dropout: float = 0.3
    """Dropout in the projection head (paper: 0.3)."""
    stem_stride: int = 1
    """1 keeps small maps' resolution; 4 is the ImageNet stem (paper preset at 224)."""

    def build(self, in_channels: int = 1) -> Encoder:
        """Return the encoder network."""
        from predictor.nn.resnet import Encoder

        return Encoder(
            in_channels, self.depth, self.width, self.embed_dim, self.dropout, self.stem_stride
        )


@dataclass(frozen=True)
class MPNConfig:
    """The map prediction network: conditional U-Net wrapped as a consistency model."""

    channels: tuple[int, ...] = (32, 32, 64, 64, 128)
    """Channels per U-Net level (paper: 128, 128, 256, 256, 512); its length is the depth."""
    attn_levels: tuple[int, ...] = (1, 2, 3)
    """Levels with cross-attention to the trajectory tokens (paper: the middle three)."""
    cond: str = "cross"
    """Trajectory conditioning: cross (paper), concat or none (Table III ablations)."""
    norm: str = "group"
    """Normalisation in the conv blocks: group or batch."""
    prior: bool = False
    """Condition on (and refine) a frozen regression prediction; False = the paper's MPN."""
    residual: bool = False
    """With a prior: predict the residual from it (the model starts at the prior)."""

    def denoiser(self, token_dim: int) -> Denoiser:
        """Return the consistency model (Denoiser) around a fresh inner U-Net."""
        from predictor.consistency import Denoiser

        return Denoiser(self.build(token_dim), residual=self.prior and self.residual)

    def build(self, token_dim: int) -> UNet:
        """Return the inner U-Net (input: noisy map + observed image + mask [+ prior])."""
        from predictor.nn.unet import UNet

        in_ch = 4 if self.prior else 3
        return UNet(
            in_ch,
            1,
            self.channels,
            self.attn_levels,
            token_dim if self.cond != "none" else 0,
            self.cond,
            self.norm,
            True,
        )


@dataclass(frozen=True)
class RegConfig:
    """unet-reg: the MPN's U-Net trained as a direct full-map regressor (no noise input)."""

    channels: tuple[int, ...] = (32, 32, 64, 64, 128)
    """Channels per level, as the MPN."""
    attn_levels: tuple[int, ...] = (1, 2, 3)
    """Levels with cross-attention to the trajectory tokens."""
    norm: str = "group"
    """Normalisation in the conv blocks."""

    def build(self, token_dim: int) -> UNet:
        """Return the U-Net (input: observed image + mask; output: map logits)."""
        from predictor.nn.unet import UNet

        return UNet(2, 1, self.channels, self.attn_levels, token_dim, "cross", self.norm, False)


@dataclass(frozen=True)
class MapNetConfig(RegConfig):
    """4cnet's map network: unet-reg's U-Net with two outputs, the map's logits and the
    obstacle logits, trained together (one forward pass gives both; unet-reg and the separate
    obstacle head take two)."""

    def build(self, token_dim: int) -> UNet:
        """Return the U-Net (input: observed image + mask; output: map and obstacle logits)."""
        from predictor.nn.unet import UNet

        return UNet(2, 2, self.channels, self.attn_levels, token_dim, "cross", self.norm, False)


@dataclass(frozen=True)
class CNConfig:
    """The confidence network."""

    depth: int = 6
    """Conv blocks per side (paper: 6; Table IV: 2, 4)."""
    width: int = 16
    """Channels of the first block."""
    latent: int = 16
    """Bottleneck channels."""

    def build(self) -> ConfidenceNet:
        """Return the confidence network."""
        from predictor.nn.confidence import ConfidenceNet

        return ConfidenceNet(self.depth, self.width, self.latent)


@dataclass(frozen=True)
class AEMConfig:
    """AEM / T-AEM on a fixed square window."""

    window: int = 24
    """Target window edge in cells (paper: 80 at 224; 24 at 64 keeps the same share)."""
    width: int = 32
    """Channels of the first level."""
    trajectory: bool = False
    """T-AEM: add the trajectory embedding to the latent space."""

    def build(self, embed_dim: int = 0) -> AEMNet:
        """Return the AEM network."""
        from predictor.nn.aem import AEMNet

        return AEMNet(self.width, embed_dim if self.trajectory else 0)


def config_dict(cfg: object) -> dict:
    """Return a JSON-ready dict of a config dataclass (tuples as lists)."""

    def fix(v):
        if isinstance(v, tuple):
            return [fix(x) for x in v]
        if isinstance(v, dict):
            return {k: fix(x) for k, x in v.items()}
        return v

    return fix(asdict(cfg))


def n_params(net: nn.Module) -> int:
    """Return the number of parameters of ``net``."""
    return sum(p.numel() for p in net.parameters())
