"""A tiny consistency model learns a two-mode distribution.

The project's own pieces do the work: ``ct_loss`` (consistency training against an EMA
target), the N(k) / mu(k) curriculum (``n_schedule``, ``mu_schedule``), ``ema_update``, the
boundary-condition ``Denoiser`` and the one-step sampler ``sample``. Only the inner network is the
test's: a small MLP on 1-D "maps" ``[B, 1, 1, 1]`` (no condition channels, no tokens). The
data are +1 or -1 with equal probability; a model that regressed to the mean would put its
samples near 0, so landing near both modes is what a working consistency model does.
"""

from __future__ import annotations

import copy
import math

import pytest
import torch
from torch import nn

from predictor.consistency import (
    Denoiser,
    ct_loss,
    ema_update,
    mu_schedule,
    n_schedule,
    sample,
    sample_steps,
)
from predictor.losses import pseudo_huber

STEPS = 1000  # about 2-4 s on one core
BATCH = 256
S1 = 20  # the curriculum's last N: 20 boundaries suffice in 1-D (the MPN's 100 would be slow)
MU0 = 0.5  # a fast target EMA so consistency propagates up the sigma grid in few steps
SAMPLES = 2000
NEAR = 0.3  # "near a mode": within this distance of +1 or -1


class ToyNet(nn.Module):
    """``net(x, sigma, tokens) -> [B, 1, 1, 1]``: an MLP on the scaled value and Fourier
    features of ``ln(sigma) / 4`` (the U-Net's noise embedding, without the U-Net)."""

    def __init__(self, hidden: int = 64, freqs: int = 8) -> None:
        super().__init__()
        self.register_buffer("freqs", torch.exp(torch.linspace(0, math.log(100.0), freqs)))
        self.body = nn.Sequential(
            nn.Linear(1 + 2 * freqs, hidden),
            nn.SiLU(),
            nn.Linear(hidden, hidden),
            nn.SiLU(),
            nn.Linear(hidden, hidden),
            nn.SiLU(),
            nn.Linear(hidden, 1),
        )

    def forward(self, x: torch.Tensor, sigma: torch.Tensor, tokens=None) -> torch.Tensor:
        """Return F for inputs ``x [B, 1, 1, 1]`` (already scaled by c_in) at ``sigma [B]``."""
        c = (torch.log(sigma) / 4)[:, None] * self.freqs[None]
        h = torch.cat([x.flatten(1), torch.sin(c), torch.cos(c)], 1)
        return self.body(h)[:, :, None, None]


def _one_step_samples(model: Denoiser, seed: int) -> torch.Tensor:
    """Return ``SAMPLES`` one-step samples (sigma_max noise, one denoising step)."""
    zeros = torch.zeros(SAMPLES, 1, 1, 1)
    gen = torch.Generator().manual_seed(seed)
    cond = torch.zeros(SAMPLES, 0, 1, 1)
    return sample(model, cond, None, zeros, zeros, sample_steps(1), gen).flatten()


def _shares(y: torch.Tensor) -> tuple[float, float]:
    """Return the shares of samples within NEAR of +1 and of -1."""
    plus = float(((y - 1).abs() < NEAR).float().mean())
    return plus, float(((y + 1).abs() < NEAR).float().mean())


@pytest.fixture(scope="module")
def trained() -> tuple[Denoiser, Denoiser, Denoiser]:
    """Return (untrained copy, online, EMA target) after STEPS seeded CT steps on one core."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # one thread: the same sums in the same order on any machine
    try:
        torch.manual_seed(0)
        online = Denoiser(ToyNet())
        untrained = copy.deepcopy(online)
        target = copy.deepcopy(online).requires_grad_(False)
        opt = torch.optim.Adam(online.parameters(), lr=1e-2)
        sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, STEPS)
        gen = torch.Generator().manual_seed(1)
        cond = torch.zeros(BATCH, 0, 1, 1)
        for k in range(STEPS):
            x0 = torch.randint(0, 2, (BATCH, 1, 1, 1), generator=gen).float() * 2 - 1
            n_bound = n_schedule(k, STEPS, s1=S1)
            loss = ct_loss(online, target, x0, cond, None, n_bound, pseudo_huber, gen)
            opt.zero_grad()
            loss.backward()
            opt.step()
            sched.step()
            ema_update(target, online, mu_schedule(k, STEPS, mu0=MU0, s1=S1))
        return untrained, online, target
    finally:
        torch.set_num_threads(threads)


def test_untrained_model_samples_near_zero_not_near_the_modes(trained) -> None:
    # The output layer's F is small at init and c_skip(sigma_max) ~ 4e-5: one-step samples
    # sit near 0, so the learned test below is not passed by the architecture alone.
    y = _one_step_samples(trained[0], seed=2)
    plus, minus = _shares(y)
    assert plus + minus < 0.05, (plus, minus)


@pytest.mark.parametrize("which", [1, 2], ids=["online", "ema-target"])
def test_trained_model_samples_both_modes_in_one_step(trained, which: int) -> None:
    # Measured (torch 2.13, seed 0): 0.45 / 0.42 of samples near +1 / -1, 0.87 in all;
    # seeds 0-5 all gave 0.86-0.88 in all and at least 0.35 per mode.
    y = _one_step_samples(trained[which], seed=2)
    plus, minus = _shares(y)
    assert plus >= 0.2 and minus >= 0.2, (plus, minus)  # both modes, neither collapsed
    assert plus + minus >= 0.8, (plus, minus)  # mode-seeking, not the mean (0)
    assert y.abs().max() <= 1.0  # the sampler clamps to the map range
    # Seeded sampling is deterministic: the same generator seed gives the same samples.
    assert torch.equal(y, _one_step_samples(trained[which], seed=2))
    assert not torch.equal(y, _one_step_samples(trained[which], seed=3))
