import numpy as np
import pytest
import torch

from predictor.consistency import Denoiser, ct_loss
from predictor.losses import mse
from predictor.models import AEMConfig, CNConfig, MPNConfig, n_params
from predictor.nn.unet import CrossAttention, UNet
from predictor.presets import PRESETS
from predictor.tiling import predict_tiled, resample, window_starts
from predictor.train.cmtp import clip_loss


@pytest.mark.parametrize("name", ["small", "paper"])
def test_preset_shapes(name):
    p = PRESETS[name]
    s = p.cells
    b = 2 if name == "small" else 1  # one 224 x 224 map: the paper MPN's pass costs ~4 s each
    torch.manual_seed(0)
    enc = p.encoder.build(1)
    z, tokens = enc(torch.zeros(b, 1, s, s))
    assert z.shape == (b, p.encoder.embed_dim)
    assert torch.allclose(z.norm(dim=1), torch.ones(b), atol=1e-5)
    mpn = Denoiser(p.mpn.build(enc.token_dim))
    sigma = torch.tensor([1.0, 10.0][:b])
    out = mpn(torch.randn(b, 1, s, s), sigma, torch.zeros(b, 2, s, s), tokens)
    assert out.shape == (b, 1, s, s)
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
    x0 = torch.rand(1, 1, 224, 224) * 2 - 1  # one map: a batch of 2 doubles ~20 s on one core
    with torch.no_grad():
        _, tokens = enc(torch.zeros(1, 1, 224, 224))
    opt = torch.optim.Adam(online.parameters(), lr=1e-4)
    before = [q.detach().clone() for q in online.parameters()]
    loss = ct_loss(
        online,
        target,
        x0,
        torch.zeros(1, 2, 224, 224),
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
@torch.no_grad()
def test_conditioning_switch_decides_whether_tokens_matter(cond):
    levels = (8, 8, 16, 16)
    torch.manual_seed(0)
    net = UNet(3, 1, levels, (1, 2), token_dim=0 if cond == "none" else 32, cond=cond)
    x, sigma = torch.randn(2, 3, 16, 16), torch.ones(2)
    gen = torch.Generator().manual_seed(1)
    ta, tb = torch.randn(2, 5, 32, generator=gen), torch.randn(2, 5, 32, generator=gen)
    # A fresh consistency U-Net outputs exactly 0 (its output conv starts at zero).
    assert not net(x, sigma, ta).any()
    # Once the zero-initialised output convs hold weights, the trajectory tokens change the
    # output with cross-attention or concat conditioning and are ignored with "none".
    for m in net.modules():
        if isinstance(m, CrossAttention | UNet):
            torch.nn.init.normal_(m.out.weight, std=0.2, generator=gen)
    diff = float((net(x, sigma, ta) - net(x, sigma, tb)).abs().max())
    assert diff == 0.0 if cond == "none" else diff > 1e-3, diff


@torch.no_grad()
def test_depth_switches_change_the_networks():
    # Depth (Table III): L levels halve the map L - 1 times, so the sides must divide by
    # 2^(L-1): 12 x 12 runs at depth 2 and 3 and is refused at depth 4.
    for depth, ok in ((2, True), (3, True), (4, False)):
        unet = MPNConfig(channels=(8,) * depth, attn_levels=(1,), cond="none").build(0)
        if ok:
            assert unet(torch.randn(1, 3, 12, 12), torch.ones(1)).shape == (1, 1, 12, 12)
        else:
            with pytest.raises(ValueError, match="divisible by 8"):
                unet(torch.randn(1, 3, 12, 12), torch.ones(1))
    # CN depth (Table IV): more blocks, more parameters; confidences stay in [0, 1].
    cns = [CNConfig(depth=d, width=8).build().eval() for d in (2, 4)]
    assert n_params(cns[0]) < n_params(cns[1])
    for cn in cns:
        c = cn(torch.randn(1, 3, 16, 16))
        assert 0.0 <= float(c.min()) and float(c.max()) <= 1.0
    # T-AEM adds the trajectory embedding to its latent: a different embedding, a different
    # window (AEM without an embedding is tested at the predictor in test_conditioning.py).
    torch.manual_seed(0)
    gen = torch.Generator().manual_seed(1)
    taem = AEMConfig(window=24, width=8, trajectory=True).build(16).eval()
    w = torch.rand(1, 2, 24, 24, generator=gen)
    e = torch.nn.functional.normalize(torch.randn(2, 16, generator=gen), dim=1)
    assert float((taem(w, e[:1]) - taem(w, e[1:])).abs().max()) > 1e-5  # ~3e-4 at init


def test_contrastive_loss_prefers_matching_pairs():
    z = torch.nn.functional.normalize(torch.randn(8, 16), dim=1)
    aligned = clip_loss(z, z)
    shuffled = clip_loss(z, z[torch.randperm(8, generator=torch.Generator().manual_seed(1))])
    assert aligned < shuffled


def test_tiling_windows_cover_with_overlap_and_keep_observed():
    assert window_starts(64, 64) == [0]
    starts = window_starts(128, 64)
    assert (
        starts[0] == 0
        and starts[-1] == 64
        and all(b - a <= 51 for a, b in zip(starts, starts[1:], strict=False))
    )
    calls = []
    windows = []

    def fn(o, m, t, window):
        calls.append(o.shape)
        windows.append(window)
        return np.full(o.shape, 0.5, np.float32), np.full(o.shape, 0.25, np.float32)

    obs = np.random.default_rng(0).random((2, 300, 300)).astype(np.float32)
    mask = np.zeros((2, 300, 300), bool)
    mask[:, 100:150, 50:200] = True
    img, conf = predict_tiled(fn, obs, mask, np.zeros_like(obs), 0.1, 64, 15.0)
    assert img.shape == (2, 300, 300) and all(c[1:] == (64, 64) for c in calls)
    assert len(calls) == len(window_starts(128, 64)) ** 2
    assert windows == list(range(len(calls)))  # each window is told its own index
    np.testing.assert_array_equal(img[mask], obs[mask])
    assert np.allclose(img[~mask], 0.5) and np.allclose(conf[~mask], 0.25)
    assert (conf[mask] == 1).all()
    traj = np.zeros((1, 150, 150), np.float32)
    traj[0, 70, 70] = 1
    assert resample(traj, (64, 64), "max").sum() >= 1  # a lone trajectory cell survives
