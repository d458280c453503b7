import math

import pytest
import torch

from predictor.consistency import (
    SIGMA_MAX,
    SIGMA_MIN,
    Denoiser,
    ct_loss,
    ema_update,
    karras_sigmas,
    mu_schedule,
    n_schedule,
    sample,
    sample_steps,
    scalings,
)
from predictor.losses import mse, pseudo_huber, sobel_edges, sobel_loss
from predictor.nn.resnet import Encoder
from predictor.nn.unet import UNet


def test_boundary_condition_scalings():
    c_skip, c_out, c_in = scalings(torch.tensor([SIGMA_MIN, 1.0, 80.0]))
    assert c_skip[0].item() == pytest.approx(1.0)
    assert c_out[0].item() == pytest.approx(0.0, abs=1e-12)
    # sigma = 1: c_skip = 0.25 / (0.998^2 + 0.25), c_out = 0.998 * 0.5 / sqrt(1.25)
    assert c_skip[1].item() == pytest.approx(0.25 / (0.998**2 + 0.25), rel=1e-6)
    assert c_out[1].item() == pytest.approx(0.998 * 0.5 / math.sqrt(1.25), rel=1e-6)
    assert c_in[2].item() == pytest.approx(1 / math.sqrt(80**2 + 0.25), rel=1e-6)


def test_karras_grid_and_curriculum_match_hand_values():
    s = karras_sigmas(3)
    mid = ((SIGMA_MIN ** (1 / 7) + SIGMA_MAX ** (1 / 7)) / 2) ** 7
    assert s.tolist() == pytest.approx([SIGMA_MIN, mid, SIGMA_MAX], rel=1e-5)
    # N(k) = ceil(sqrt(k/K ((s1+1)^2 - s0^2) + s0^2) - 1) + 1 with s0 = 2, s1 = 100
    assert n_schedule(0, 1000) == 2
    assert n_schedule(1000, 1000) == 101
    assert n_schedule(250, 1000) == math.ceil(math.sqrt(0.25 * (101**2 - 4) + 4) - 1) + 1 == 51
    assert mu_schedule(0, 1000) == pytest.approx(0.95)
    assert mu_schedule(1000, 1000) == pytest.approx(math.exp(2 * math.log(0.95) / 101))
    assert sample_steps(1) == [SIGMA_MAX]
    st = sample_steps(4)
    assert st[0] == pytest.approx(SIGMA_MAX) and all(
        a > b for a, b in zip(st, st[1:], strict=False)
    )


def _tiny_denoiser():
    torch.manual_seed(0)
    enc = Encoder(1, 10, 8, 16)
    net = UNet(3, 1, channels=(8, 8, 16), attn_levels=(1,), token_dim=enc.token_dim)
    return Denoiser(net), enc


def test_denoiser_is_identity_at_sigma_min_and_sampling_keeps_observed():
    d, enc = _tiny_denoiser()
    x = torch.rand(2, 1, 16, 16) * 2 - 1
    cond = torch.randn(2, 2, 16, 16)
    _, tok = enc(torch.zeros(2, 1, 16, 16))
    out = d(x, torch.full((2,), SIGMA_MIN), cond, tok)
    torch.testing.assert_close(out, x)
    observed = torch.rand(2, 1, 16, 16) * 2 - 1
    mask = (torch.rand(2, 1, 16, 16) > 0.5).float()
    g = torch.Generator().manual_seed(1)
    y = sample(d, cond, tok, observed, mask, sample_steps(3), generator=g)
    assert torch.equal(y[mask > 0.5], observed[mask > 0.5])
    assert y.abs().max() <= 1.0
    y2 = sample(
        d, cond, tok, observed, mask, sample_steps(3), generator=torch.Generator().manual_seed(1)
    )
    assert torch.equal(y, y2)  # seeded sampling is deterministic


def test_one_training_step_lowers_the_loss_on_a_fixed_batch():
    d, enc = _tiny_denoiser()
    target = Denoiser(UNet(3, 1, channels=(8, 8, 16), attn_levels=(1,), token_dim=enc.token_dim))
    target.load_state_dict(d.state_dict())
    x0 = torch.rand(8, 1, 16, 16) * 2 - 1
    cond = torch.randn(8, 2, 16, 16)
    opt = torch.optim.Adam(list(d.parameters()) + list(enc.parameters()), lr=1e-3)

    def loss_at(seed: int) -> torch.Tensor:
        _, tok = enc(torch.zeros(8, 1, 16, 16))
        return ct_loss(d, target, x0, cond, tok, 10, mse, torch.Generator().manual_seed(seed))

    before = loss_at(3).item()
    for _ in range(5):
        opt.zero_grad()
        loss_at(3).backward()
        opt.step()
    assert loss_at(3).item() < before
    ema_update(target, d, 0.5)
    p_t = next(target.parameters())
    assert torch.isfinite(p_t).all()


def test_losses_on_known_cases():
    a = torch.zeros(2, 1, 8, 8)
    b = torch.full((2, 1, 8, 8), 0.5)
    assert mse(a, b).tolist() == pytest.approx([0.25, 0.25])
    assert pseudo_huber(a, a).tolist() == pytest.approx([0.0, 0.0], abs=1e-7)
    assert sobel_loss(a, b).tolist() == pytest.approx([0.0, 0.0], abs=1e-5)  # both flat
    ramp = torch.arange(8.0).repeat(8, 1)[None, None]
    # Sobel x of a unit ramp is 8 in the interior (replicate padding halves it at the edges).
    assert sobel_edges(ramp)[0, 0, 3, 3].item() == pytest.approx(8.0, rel=1e-4)


def test_residual_denoiser_starts_at_the_prior_and_keeps_the_boundary_condition():
    from predictor.models import MPNConfig

    torch.manual_seed(0)
    d = MPNConfig(channels=(8, 8, 16), attn_levels=(1,), prior=True, residual=True).denoiser(16)
    x = torch.randn(2, 1, 16, 16)
    cond = torch.rand(2, 3, 16, 16) * 2 - 1  # observed, mask, prior (last channel)
    tokens = torch.randn(2, 4, 16)
    # F starts at zero, so at large sigma the estimate is (almost exactly) the prior ...
    out = d(x, torch.full((2,), SIGMA_MAX), cond, tokens)
    torch.testing.assert_close(out, cond[:, -1:], atol=1e-3, rtol=0)
    # ... and f(x, sigma_min) = x still holds.
    torch.testing.assert_close(d(x, torch.full((2,), SIGMA_MIN), cond, tokens), x)
