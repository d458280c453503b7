import numpy as np
import pytest
import torch

from predictor.consistency import Denoiser, ct_loss, karras_sigmas
from predictor.losses import mse
from predictor.models import PRESETS, AEMConfig, CNConfig, MPNConfig, n_params
from predictor.nn.unet import UNet
from predictor.tiling import predict_tiled, resample, window_starts
from predictor.train.cmtp import clip_loss


@pytest.mark.parametrize("name", ["small", "paper"])
def test_preset_shapes(name):
    p = PRESETS[name]
    s = p.cells
    torch.manual_seed(0)
    enc = p.encoder.build(1)
    z, tokens = enc(torch.zeros(2, 1, s, s))
    assert z.shape == (2, p.encoder.embed_dim)
    assert torch.allclose(z.norm(dim=1), torch.ones(2), atol=1e-5)
    mpn = Denoiser(p.mpn.build(enc.token_dim))
    out = mpn(torch.randn(2, 1, s, s), torch.tensor([1.0, 10.0]), torch.zeros(2, 2, s, s), tokens)
    assert out.shape == (2, 1, s, s)
    cn = p.cn.build()
    assert cn(torch.zeros(1, 3, s, s)).shape == (1, 1, s, s)
    a = p.aem.build()
    w = p.aem.window
    assert a(torch.zeros(1, 2, w, w)).shape == (1, 1, w, w)
    if name == "paper":
        assert p.mpn.channels == (128, 128, 256, 256, 512) and p.encoder.depth == 50
        assert s == 224 and w == 80
        assert n_params(mpn) > 20e6


def test_paper_preset_takes_one_training_step():
    p = PRESETS["paper"]
    torch.manual_seed(0)
    enc = p.encoder.build(1)
    online = Denoiser(p.mpn.build(enc.token_dim))
    target = Denoiser(p.mpn.build(enc.token_dim))
    target.load_state_dict(online.state_dict())
    x0 = torch.rand(2, 1, 224, 224) * 2 - 1
    with torch.no_grad():
        _, tokens = enc(torch.zeros(2, 1, 224, 224))
    opt = torch.optim.Adam(online.parameters(), lr=1e-4)
    before = [q.detach().clone() for q in online.parameters()]
    loss = ct_loss(
        online,
        target,
        x0,
        torch.zeros(2, 2, 224, 224),
        tokens,
        3,
        mse,
        torch.Generator().manual_seed(0),
    )
    opt.zero_grad()
    loss.backward()
    opt.step()
    assert torch.isfinite(loss)
    assert any(not torch.equal(a, b) for a, b in zip(before, online.parameters(), strict=True))


@pytest.mark.parametrize("cond", ["cross", "concat", "none"])
def test_ablation_switches_build_and_run(cond):
    levels = (8, 8, 16, 16)
    net = UNet(3, 1, levels, (1, 2), token_dim=0 if cond == "none" else 32, cond=cond)
    tokens = None if cond == "none" else torch.randn(2, 5, 32)
    assert net(torch.randn(2, 3, 16, 16), torch.ones(2), tokens).shape == (2, 1, 16, 16)
    for depth in (2, 4):
        assert MPNConfig(channels=(8,) * depth, attn_levels=(1,), cond="none").build(0)(
            torch.randn(1, 3, 16, 16), torch.ones(1)
        ).shape == (1, 1, 16, 16)
        assert CNConfig(depth=depth, width=8).build()(torch.zeros(1, 3, 16, 16)).shape == (
            1,
            1,
            16,
            16,
        )
    with pytest.raises(ValueError, match="divisible"):
        UNet(3, 1, (8, 8, 8), (), cond="none")(torch.randn(1, 3, 10, 10), torch.ones(1))
    assert AEMConfig(window=24, width=8, trajectory=True).build(16)(
        torch.zeros(1, 2, 24, 24), torch.zeros(1, 16)
    ).shape == (1, 1, 24, 24)


def test_contrastive_loss_prefers_matching_pairs():
    z = torch.nn.functional.normalize(torch.randn(8, 16), dim=1)
    aligned = clip_loss(z, z)
    shuffled = clip_loss(z, z[torch.randperm(8, generator=torch.Generator().manual_seed(1))])
    assert aligned < shuffled
    assert karras_sigmas(5).shape == (5,)


def test_tiling_windows_cover_with_overlap_and_keep_observed():
    assert window_starts(64, 64) == [0]
    starts = window_starts(128, 64)
    assert (
        starts[0] == 0
        and starts[-1] == 64
        and all(b - a <= 51 for a, b in zip(starts, starts[1:], strict=False))
    )
    calls = []

    def fn(o, m, t):
        calls.append(o.shape)
        return np.full(o.shape, 0.5, np.float32), np.full(o.shape, 0.25, np.float32)

    obs = np.random.default_rng(0).random((2, 300, 300)).astype(np.float32)
    mask = np.zeros((2, 300, 300), bool)
    mask[:, 100:150, 50:200] = True
    img, conf = predict_tiled(fn, obs, mask, np.zeros_like(obs), 0.1, 64, 15.0)
    assert img.shape == (2, 300, 300) and all(c[1:] == (64, 64) for c in calls)
    assert len(calls) == len(window_starts(128, 64)) ** 2
    np.testing.assert_array_equal(img[mask], obs[mask])
    assert np.allclose(img[~mask], 0.5) and np.allclose(conf[~mask], 0.25)
    assert (conf[mask] == 1).all()
    traj = np.zeros((1, 150, 150), np.float32)
    traj[0, 70, 70] = 1
    assert resample(traj, (64, 64), "max").sum() >= 1  # a lone trajectory cell survives
