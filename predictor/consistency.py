"""Consistency models (Song et al. 2023) for map prediction: the paper's Eq. 8-10.

k-diffusion layout: ``Denoiser`` wraps an inner ``net(x, sigma, tokens)`` and applies the
boundary-condition scalings; schedules are plain functions; samplers take the denoiser, the
sigma list and the condition. Maps live in ``x = 2 * image - 1`` (so ``sigma_data = 0.5``).

The training variant is consistency *training* (CT) as in Song et al. 2023 and the public
``consistency_models`` code: an online network and an EMA target network, the Karras sigma
grid with N(k) boundaries growing from s0 = 2 to s1 = 100, and the target EMA rate
``mu(k) = exp(s0 * ln(mu0) / N(k))`` with mu0 = 0.95.
"""

from __future__ import annotations

import math
from collections.abc import Callable

import torch
from torch import nn

SIGMA_MIN = 0.002
SIGMA_MAX = 80.0
SIGMA_DATA = 0.5
RHO = 7.0


def karras_sigmas(
    n: int, sigma_min: float = SIGMA_MIN, sigma_max: float = SIGMA_MAX, rho: float = RHO
) -> torch.Tensor:
    """Return ``n`` Karras noise levels ascending from sigma_min to sigma_max (EDM Eq. 5)."""
    if n < 2:
        raise ValueError(f"karras_sigmas needs n >= 2, got {n}")
    i = torch.arange(n, dtype=torch.float64) / (n - 1)
    s = (sigma_min ** (1 / rho) + i * (sigma_max ** (1 / rho) - sigma_min ** (1 / rho))) ** rho
    return s.float()


def n_schedule(k: int, total: int, s0: int = 2, s1: int = 100) -> int:
    """Return N(k), the number of discretisation boundaries at step k of ``total`` (CT)."""
    frac = min(max(k / max(total, 1), 0.0), 1.0)
    return int(math.ceil(math.sqrt(frac * ((s1 + 1) ** 2 - s0**2) + s0**2) - 1)) + 1


def mu_schedule(k: int, total: int, mu0: float = 0.95, s0: int = 2, s1: int = 100) -> float:
    """Return mu(k) = exp(s0 ln(mu0) / N(k)), the EMA rate of the target network (CT)."""
    return math.exp(s0 * math.log(mu0) / n_schedule(k, total, s0, s1))


def scalings(
    sigma: torch.Tensor, sigma_data: float = SIGMA_DATA, sigma_min: float = SIGMA_MIN
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Return (c_skip, c_out, c_in) of Eq. 8 so that f(x, sigma_min) = x exactly."""
    c_skip = sigma_data**2 / ((sigma - sigma_min) ** 2 + sigma_data**2)
    c_out = (sigma - sigma_min) * sigma_data / (sigma**2 + sigma_data**2) ** 0.5
    c_in = 1 / (sigma**2 + sigma_data**2) ** 0.5
    return c_skip, c_out, c_in


class Denoiser(nn.Module):
    """The consistency function f(x, sigma | cond) = c_skip x + c_out F(c_in x, cond, sigma).

    ``cond`` channels (observed image, mask, optionally a regression prior) are concatenated to
    the scaled noisy map before the inner net; ``tokens`` are the trajectory encoder's output.
    With ``residual``, the last cond channel is a prior p and the model refines it:
    f = p + c_skip (x - p) + c_out F, which keeps f(x, sigma_min) = x and starts (F = 0) at
    the prior at large sigma.
    """

    def __init__(
        self,
        net: nn.Module,
        sigma_data: float = SIGMA_DATA,
        sigma_min: float = SIGMA_MIN,
        residual: bool = False,
    ) -> None:
        super().__init__()
        self.net = net
        self.sigma_data = sigma_data
        self.sigma_min = sigma_min
        self.residual = residual

    def forward(
        self,
        x: torch.Tensor,
        sigma: torch.Tensor,
        cond: torch.Tensor,
        tokens: torch.Tensor | None = None,
    ) -> torch.Tensor:
        """Return the denoised map estimate for noisy ``x [B,1,H,W]`` at ``sigma [B]``."""
        c_skip, c_out, c_in = (
            c[:, None, None, None] for c in scalings(sigma, self.sigma_data, self.sigma_min)
        )
        f = self.net(torch.cat([x * c_in, cond], dim=1), sigma, tokens)
        if self.residual:
            prior = cond[:, -1:]
            return prior + c_skip * (x - prior) + c_out * f.float()
        return c_skip * x + c_out * f.float()


def ct_loss(
    online: Denoiser,
    target: Denoiser,
    x0: torch.Tensor,
    cond: torch.Tensor,
    tokens: torch.Tensor | None,
    n_bound: int,
    distance: Callable[[torch.Tensor, torch.Tensor], torch.Tensor],
    generator: torch.Generator | None = None,
) -> torch.Tensor:
    """Return the consistency-training loss (Eq. 9-10) for clean maps ``x0`` in [-1, 1].

    A boundary index n is drawn uniformly in [0, N-2]; x_{n+1} = x0 + sigma_{n+1} z and
    x_n = x0 + sigma_n z share the noise z; the online net at sigma_{n+1} is pulled towards the
    target net at sigma_n (no gradient through the target). ``distance(a, b) -> [B]``.
    """
    sig = karras_sigmas(n_bound).to(x0.device)
    b = x0.shape[0]
    n = torch.randint(0, n_bound - 1, (b,), generator=generator)
    z = torch.randn(x0.shape, generator=generator).to(x0.device)
    s_hi, s_lo = sig[n + 1], sig[n]
    pred = online(x0 + s_hi[:, None, None, None] * z, s_hi, cond, tokens)
    with torch.no_grad():
        tgt = target(x0 + s_lo[:, None, None, None] * z, s_lo, cond, tokens)
    return distance(pred, tgt).mean()


@torch.no_grad()
def ema_update(target: nn.Module, online: nn.Module, mu: float) -> None:
    """Set target <- mu * target + (1 - mu) * online, parameters and buffers."""
    for t, o in zip(target.parameters(), online.parameters(), strict=True):
        t.mul_(mu).add_(o.detach(), alpha=1 - mu)
    for t, o in zip(target.buffers(), online.buffers(), strict=True):
        t.copy_(o)


def sample_steps(
    steps: int, sigma_min: float = SIGMA_MIN, sigma_max: float = SIGMA_MAX, rho: float = RHO
) -> list[float]:
    """Return the descending sigma list of multistep sampling: sigma_max, ..., > sigma_min."""
    if steps < 1:
        raise ValueError(f"sampling needs steps >= 1, got {steps}")
    if steps == 1:
        return [sigma_max]
    grid = karras_sigmas(steps + 1, sigma_min, sigma_max, rho).flip(0)
    return [float(s) for s in grid[:-1]]


@torch.no_grad()
def sample(
    denoiser: Denoiser,
    cond: torch.Tensor,
    tokens: torch.Tensor | None,
    observed: torch.Tensor,
    mask: torch.Tensor,
    sigmas: list[float],
    generator: torch.Generator | None = None,
    callback: Callable[[dict], None] | None = None,
) -> torch.Tensor:
    """Return maps in [-1, 1] by multistep consistency sampling (Song et al. 2023, Alg. 1).

    Start from sigma_max noise, denoise in one step, and for each further sigma re-noise the
    estimate to that level and denoise again. After every step the observed cells
    (``mask`` 1) are re-imposed from ``observed`` (in [-1, 1]), so they come back unchanged.
    """
    shape = observed.shape
    x = torch.randn(shape, generator=generator).to(observed.device) * sigmas[0]
    est = observed
    for i, s in enumerate(sigmas):
        if i > 0:
            z = torch.randn(shape, generator=generator).to(observed.device)
            x = est + math.sqrt(max(s**2 - SIGMA_MIN**2, 0.0)) * z
        sig = torch.full((shape[0],), s, device=observed.device)
        est = denoiser(x, sig, cond, tokens).clamp(-1, 1)
        est = torch.where(mask > 0.5, observed, est)
        if callback is not None:
            callback({"i": i, "sigma": s, "x": x, "denoised": est})
    return est
