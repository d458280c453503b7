"""The map prediction network's U-Net (paper Fig. 2, Sec. IV.B.2).

Convolutional blocks (conv + norm + ReLU, twice) on each side, ``len(channels)`` levels
(paper: 5, channels [128, 128, 256, 256, 512] and the mirror), a noise-level embedding that
scales and shifts every block (FiLM), and conditioning on the trajectory encoder's tokens by
cross-attention in the chosen levels of encoder and decoder (paper: the middle three).
Ablations (Table III): fewer levels, ``cond="concat"`` (trajectory embedding tiled and
concatenated instead of attended to) and ``cond="none"`` (no trajectory encoder).
"""

from __future__ import annotations

import math

import torch
from torch import nn

COND_MODES = ("cross", "concat", "none")


def _norm(kind: str, c: int) -> nn.Module:
    if kind == "batch":
        return nn.BatchNorm2d(c)
    if kind == "group":
        return nn.GroupNorm(min(8, c), c)
    raise ValueError(f"norm must be 'group' or 'batch', got {kind!r}")


class SigmaEmbedding(nn.Module):
    """Fourier features of ``c_noise = ln(sigma) / 4`` (Karras et al. 2022) through an MLP."""

    def __init__(self, dim: int) -> None:
        super().__init__()
        self.register_buffer("freqs", torch.exp(torch.linspace(0, math.log(100.0), dim // 2)))
        self.mlp = nn.Sequential(nn.Linear(dim, dim), nn.SiLU(), nn.Linear(dim, dim))

    def forward(self, sigma: torch.Tensor) -> torch.Tensor:
        """Return ``[B, dim]`` embeddings of noise levels ``[B]``."""
        c = (torch.log(sigma.clamp_min(1e-8)) / 4).float()[:, None] * self.freqs[None]
        return self.mlp(torch.cat([torch.sin(c), torch.cos(c)], dim=1))


class ConvBlock(nn.Module):
    """(conv 3x3 + norm + ReLU) x 2, the second modulated by the noise embedding."""

    def __init__(self, cin: int, cout: int, emb_dim: int, norm: str) -> None:
        super().__init__()
        self.conv1 = nn.Conv2d(cin, cout, 3, padding=1)
        self.n1 = _norm(norm, cout)
        self.conv2 = nn.Conv2d(cout, cout, 3, padding=1)
        self.n2 = _norm(norm, cout)
        self.film = nn.Linear(emb_dim, 2 * cout) if emb_dim else None

    def forward(self, x: torch.Tensor, emb: torch.Tensor | None) -> torch.Tensor:
        """Return the block output."""
        h = torch.relu(self.n1(self.conv1(x)))
        h = self.n2(self.conv2(h))
        if self.film is not None and emb is not None:
            scale, shift = self.film(emb)[:, :, None, None].chunk(2, dim=1)
            h = h * (1 + scale) + shift
        return torch.relu(h)


class CrossAttention(nn.Module):
    """Pixels attend to trajectory tokens: queries from the map, keys/values from tokens."""

    def __init__(self, channels: int, token_dim: int, heads: int = 4) -> None:
        super().__init__()
        self.norm = nn.GroupNorm(min(8, channels), channels)
        self.heads = heads if channels % heads == 0 else 1
        self.q = nn.Conv2d(channels, channels, 1)
        self.kv = nn.Linear(token_dim, 2 * channels)
        self.out = nn.Conv2d(channels, channels, 1)
        nn.init.zeros_(self.out.weight)  # starts as identity: conditioning is learned in
        nn.init.zeros_(self.out.bias)

    def forward(self, x: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Return ``x`` plus attention over ``tokens [B, T, token_dim]``."""
        b, c, h, w = x.shape
        q = self.q(self.norm(x))
        k, v = self.kv(tokens).chunk(2, dim=-1)
        q = q.reshape(b, self.heads, c // self.heads, h * w).transpose(2, 3)
        k = k.reshape(b, -1, self.heads, c // self.heads).transpose(1, 2)
        v = v.reshape(b, -1, self.heads, c // self.heads).transpose(1, 2)
        a = nn.functional.scaled_dot_product_attention(q, k, v)  # [b, heads, hw, c/heads]
        a = a.transpose(2, 3).reshape(b, c, h, w)
        return x + self.out(a)


class ConcatCond(nn.Module):
    """Ablation: tile the pooled trajectory embedding and concatenate it (then a 1x1 conv)."""

    def __init__(self, channels: int, token_dim: int) -> None:
        super().__init__()
        self.proj = nn.Linear(token_dim, channels)
        self.mix = nn.Conv2d(2 * channels, channels, 1)

    def forward(self, x: torch.Tensor, tokens: torch.Tensor) -> torch.Tensor:
        """Return ``x`` mixed with the tiled mean token."""
        e = self.proj(tokens.mean(dim=1))[:, :, None, None].expand_as(x)
        return x + self.mix(torch.cat([x, e], dim=1))


class UNet(nn.Module):
    """``net(x, sigma, tokens) -> [B, out_channels, H, W]`` (k-diffusion's inner signature)."""

    def __init__(
        self,
        in_channels: int,
        out_channels: int = 1,
        channels: tuple[int, ...] = (32, 32, 64, 64, 128),
        attn_levels: tuple[int, ...] = (1, 2, 3),
        token_dim: int = 0,
        cond: str = "cross",
        norm: str = "group",
        sigma_embed: bool = True,
        emb_dim: int = 128,
        heads: int = 4,
    ) -> None:
        super().__init__()
        if cond not in COND_MODES:
            raise ValueError(f"UNet cond must be one of {COND_MODES}, got {cond!r}")
        if cond != "none" and token_dim <= 0:
            raise ValueError("UNet with trajectory conditioning needs token_dim > 0")
        levels = len(channels)
        self.cond = cond
        self.emb = SigmaEmbedding(emb_dim) if sigma_embed else None
        e = emb_dim if sigma_embed else 0
        self.inp = nn.Conv2d(in_channels, channels[0], 3, padding=1)
        self.down = nn.ModuleList()
        self.pool = nn.ModuleList()
        cin = channels[0]
        for i, c in enumerate(channels):
            self.down.append(ConvBlock(cin, c, e, norm))
            if i < levels - 1:
                self.pool.append(nn.Conv2d(c, c, 3, stride=2, padding=1))
            cin = c
        self.up = nn.ModuleList()
        self.upsample = nn.ModuleList()
        for i in range(levels - 2, -1, -1):
            self.upsample.append(
                nn.Sequential(
                    nn.Upsample(scale_factor=2, mode="nearest"),
                    nn.Conv2d(cin, channels[i], 3, padding=1),
                )
            )
            self.up.append(ConvBlock(2 * channels[i], channels[i], e, norm))
            cin = channels[i]
        self.out = nn.Conv2d(channels[0], out_channels, 1)
        if sigma_embed:
            # A consistency model's F starts at 0, so f starts at its boundary-condition skip.
            nn.init.zeros_(self.out.weight)
            nn.init.zeros_(self.out.bias)
        self.attn_levels = tuple(a for a in attn_levels if a < levels)
        make = (
            (lambda c: CrossAttention(c, token_dim, heads))
            if cond == "cross"
            else (lambda c: ConcatCond(c, token_dim))
        )
        use = cond != "none"
        self.attn_down = nn.ModuleDict(
            {str(i): make(channels[i]) for i in self.attn_levels} if use else {}
        )
        self.attn_up = nn.ModuleDict(
            {str(i): make(channels[i]) for i in self.attn_levels} if use else {}
        )
        self.levels = levels

    def forward(
        self, x: torch.Tensor, sigma: torch.Tensor | None = None, tokens: torch.Tensor | None = None
    ) -> torch.Tensor:
        """Return the network output for input ``x``, noise level ``sigma [B]``, ``tokens``."""
        size = 2 ** (self.levels - 1)
        if x.shape[-1] % size or x.shape[-2] % size:
            raise ValueError(
                f"UNet with {self.levels} levels needs H, W divisible by {size}, "
                f"got {tuple(x.shape[-2:])}"
            )
        emb = self.emb(sigma) if self.emb is not None and sigma is not None else None
        h = self.inp(x)
        skips = []
        for i, block in enumerate(self.down):
            h = block(h, emb)
            if str(i) in self.attn_down and tokens is not None:
                h = self.attn_down[str(i)](h, tokens)
            if i < self.levels - 1:
                skips.append(h)
                h = self.pool[i](h)
        for j, (ups, block) in enumerate(zip(self.upsample, self.up, strict=True)):
            i = self.levels - 2 - j
            h = block(torch.cat([ups(h), skips[i]], dim=1), emb)
            if str(i) in self.attn_up and tokens is not None:
                h = self.attn_up[str(i)](h, tokens)
        return self.out(h)
