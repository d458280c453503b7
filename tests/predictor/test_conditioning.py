"""Trajectory conditioning: different trajectories change the outputs.

Two trajectory images (a row and a column of driven cells through the unobserved part of a
map) must give different trajectory embeddings (the CMTP encoder), different MPN maps and
different T-AEM maps; identical inputs must give identical outputs. "Different map" means
some unobserved cell moves by at least ``CHANGE`` (2.5 grey levels of 255).

Two sets of networks are checked:

- fresh, deterministically initialised small networks: the architecture and the predictors'
  plumbing (the trajectory reaches the network). The MPN's cross-attention (and the U-Net's
  last conv) start at zero, so an untrained MPN ignores the trajectory by construction; those
  layers are re-initialised from a seeded generator (`_wake`) before checking.
- the shipped small weights (``assets/weights``). The shipped MPN barely responds to its
  trajectory tokens and T-AEM barely to its embedding: those two checks are strict xfails
  that carry the measured change, so a retrain that fixes conditioning makes them fail
  (XPASS) until the mark is removed.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor import fourcnet, learned
from predictor.consistency import SIGMA_MAX, Denoiser
from predictor.forward import from_signed, mpn_cond, reg_forward
from predictor.models import AEMConfig, EncoderConfig, MPNConfig
from predictor.nn.unet import CrossAttention, UNet
from tests.predictor.synthetic import map_images

CELLS = 64  # the small preset's model window: one window per map here
CHANGE = 0.01  # a map "changes" when some unobserved cell moves by this much ([0, 1] units)


@pytest.fixture(scope="module")
def scene() -> dict[str, np.ndarray]:
    """Return one synthetic map observed on its left 24 columns and two trajectories."""
    truth = map_images(np.random.default_rng(0), 1, CELLS)[0]
    mask = np.zeros((CELLS, CELLS), bool)
    mask[:, :24] = True
    row = np.zeros((CELLS, CELLS), np.float32)
    row[40, 4:60] = 1.0  # a robot drove west-east across the unobserved part
    col = np.zeros((CELLS, CELLS), np.float32)
    col[4:60, 44] = 1.0  # ... or north-south through it
    return {
        "obs": np.where(mask, truth, 0.0).astype(np.float32)[None],
        "mask": mask[None],
        "a": row[None],
        "b": col[None],
    }


def _max_change(x: np.ndarray, y: np.ndarray, mask: np.ndarray) -> float:
    """Return the largest |x - y| over the unobserved cells."""
    return float(np.abs(np.asarray(x) - np.asarray(y))[~np.asarray(mask)].max())


def _traj(scene: dict, key: str) -> torch.Tensor:
    """Return trajectory ``key`` of the scene as a ``[1, 1, S, S]`` tensor."""
    return torch.from_numpy(scene[key])[:, None]


# ---------------------------------------------------------------- fresh networks


def _wake(net: torch.nn.Module, seed: int = 0, std: float = 0.2) -> torch.nn.Module:
    """Give the zero-initialised output convs (cross-attention out, U-Net out) seeded weights."""
    gen = torch.Generator().manual_seed(seed)
    for m in net.modules():
        convs = [m.out] if isinstance(m, CrossAttention | UNet) else []
        for conv in convs:
            torch.nn.init.normal_(conv.weight, std=std, generator=gen)
            torch.nn.init.normal_(conv.bias, std=std, generator=gen)
    return net


def _he(net: torch.nn.Module, seed: int) -> torch.nn.Module:
    """Return ``net`` in eval mode with seeded He (Kaiming) normal weights, as torchvision's
    ResNets use. torch's default conv init shrinks activations layer by layer: a fresh
    encoder would give sparse trajectory images tokens of ~1e-5, and a fresh T-AEM would let
    its skips drown the embedding, so neither could show what the architecture passes on."""
    gen = torch.Generator().manual_seed(seed)
    for m in net.modules():
        if isinstance(m, torch.nn.Conv2d | torch.nn.ConvTranspose2d | torch.nn.Linear):
            torch.nn.init.kaiming_normal_(m.weight, nonlinearity="relu", generator=gen)
    return net.eval()


@pytest.fixture(scope="module")
def fresh_encoder() -> torch.nn.Module:
    """Return a small seeded trajectory encoder in eval mode (no dropout, fixed BatchNorm)."""
    return _he(EncoderConfig(depth=10, width=8, embed_dim=16, stem_stride=2).build(1), 0)


def _fresh_mpn(token_dim: int, cond: str = "cross") -> Denoiser:
    torch.manual_seed(1)
    cfg = MPNConfig(channels=(8, 8, 16, 16), attn_levels=(1, 2), cond=cond)
    return cfg.denoiser(token_dim if cond != "none" else 0).eval()


def _mpn_predict(encoder, mpn, scene: dict, key: str) -> np.ndarray:
    """Return a fresh 4CNet-MPN predictor's map (seed 0, first call) for trajectory ``key``."""
    nets = {"traj_encoder": (encoder, {}), "mpn": (mpn, {"config": {"prior": False}})}
    p = fourcnet.MPNFourCNet("mpn", seed=0, use_cn=False, stem="mpn", obstacle_head=False,
                            given=nets)
    return p.predict(scene["obs"], scene["mask"], scene[key]).image


def test_fresh_encoder_embeds_different_trajectories_differently(fresh_encoder, scene):
    # Asserts: embeddings and tokens of the row and the column differ; the same image twice
    # gives bit-identical embeddings and tokens.
    with torch.no_grad():
        za, ta = fresh_encoder(_traj(scene, "a"))
        zb, tb = fresh_encoder(_traj(scene, "b"))
        za2, ta2 = fresh_encoder(_traj(scene, "a"))
    assert float((za - zb).norm()) > 1e-3
    assert float((ta - tb).abs().max()) > 1e-3
    assert torch.equal(za, za2) and torch.equal(ta, ta2)


def test_untrained_mpn_ignores_the_trajectory_until_its_attention_output_is_set(
    fresh_encoder, scene
):
    # Asserts: with the default init (cross-attention out = 0) the MPN's output is exactly
    # the same for both trajectories, even once the U-Net's output conv is non-zero; it
    # differs once the cross-attention outputs are non-zero. So any trajectory effect of a
    # trained MPN is learned, and it flows only through the cross-attention.
    mpn = _fresh_mpn(fresh_encoder.token_dim)
    with torch.no_grad():
        _, ta = fresh_encoder(_traj(scene, "a"))
        _, tb = fresh_encoder(_traj(scene, "b"))
    x = torch.randn(1, 1, CELLS, CELLS, generator=torch.Generator().manual_seed(3))
    sigma = torch.tensor([1.0])
    cond = torch.randn(1, 2, CELLS, CELLS, generator=torch.Generator().manual_seed(4))
    with torch.no_grad():
        assert torch.equal(mpn(x, sigma, cond, ta), mpn(x, sigma, cond, tb))
        torch.nn.init.normal_(
            mpn.net.out.weight, std=0.2, generator=torch.Generator().manual_seed(5)
        )
        assert torch.equal(mpn(x, sigma, cond, ta), mpn(x, sigma, cond, tb))
        _wake(mpn)
        assert float((mpn(x, sigma, cond, ta) - mpn(x, sigma, cond, tb)).abs().max()) > CHANGE


@pytest.mark.parametrize("cond", ["cross", "concat", "none"])
def test_fresh_mpn_predictor_map_follows_the_trajectory(fresh_encoder, scene, cond):
    # Asserts, through the FourCNet predictor (tokens computed from the trajectory image it is
    # given): cross-attention and concat conditioning change unobserved cells by >= CHANGE
    # for the row vs the column; the "none" ablation gives the same map for both; observed
    # cells come back unchanged; the same inputs and seed give the same map.
    mpn = _wake(_fresh_mpn(fresh_encoder.token_dim, cond))
    a = _mpn_predict(fresh_encoder, mpn, scene, "a")
    b = _mpn_predict(fresh_encoder, mpn, scene, "b")
    np.testing.assert_array_equal(a, _mpn_predict(fresh_encoder, mpn, scene, "a"))
    np.testing.assert_array_equal(a[scene["mask"]], scene["obs"][scene["mask"]])
    if cond == "none":
        np.testing.assert_array_equal(a, b)
    else:
        assert _max_change(a, b, scene["mask"]) >= CHANGE


def test_fresh_taem_map_follows_the_trajectory_and_aem_does_not(fresh_encoder, scene):
    # Asserts, through AEMPredictor's sliding-window cascade: T-AEM's map differs between the
    # two trajectories by >= CHANGE; AEM (no embedding) gives the same map for both; the same
    # inputs give the same map.
    taem = _he(AEMConfig(window=24, width=8, trajectory=True).build(16), 2)
    aem = _he(AEMConfig(window=24, width=8, trajectory=False).build(16), 2)
    maps = {}
    for name, net, traj in (("taem", taem, True), ("aem", aem, False)):
        nets = {"traj_encoder": (fresh_encoder, {}), name: (net, {})}
        p = learned.AEMPredictor(trajectory=traj, given=nets)
        maps[name] = [p.predict(scene["obs"], scene["mask"], scene[k]).image for k in "aba"]
    a, b, a2 = maps["taem"]
    assert _max_change(a, b, scene["mask"]) >= CHANGE
    np.testing.assert_array_equal(a, a2)
    np.testing.assert_array_equal(maps["aem"][0], maps["aem"][1])


# ---------------------------------------------------------------- shipped weights


@pytest.fixture(scope="module")
def shipped() -> dict[str, tuple[torch.nn.Module, dict]]:
    """Return the shipped trajectory encoder, unet-reg, MPN and T-AEM with their sidecars."""
    enc = learned.load_traj_encoder()
    dim = enc[0].token_dim
    nets = {"traj_encoder": enc}
    for stem in ("unet_reg", "mpn", "taem"):
        nets[stem] = learned.load_network(stem, token_dim=dim)
    return nets


def _shipped_mpn_predict(nets: dict, scene: dict, key: str) -> np.ndarray:
    """Return the shipped MPN's own map (the MPN refining unet-reg; no CN, no head)."""
    p = fourcnet.MPNFourCNet("mpn", seed=0, use_cn=False, stem="mpn", obstacle_head=False,
                            given=nets)
    return p.predict(scene["obs"], scene["mask"], scene[key]).image


def test_shipped_encoder_embeds_different_trajectories_differently(shipped, scene):
    # Asserts: the shipped CMTP encoder's embeddings of the row and the column are > 0.1
    # apart (unit vectors; measured 0.14-0.74 over 18 trajectory pairs on 3 maps); the same
    # image twice gives identical embeddings and tokens.
    enc = shipped["traj_encoder"][0]
    with torch.no_grad():
        za, ta = enc(_traj(scene, "a"))
        zb, _ = enc(_traj(scene, "b"))
        za2, ta2 = enc(_traj(scene, "a"))
    assert float((za - zb).norm()) > 0.1
    assert torch.equal(za, za2) and torch.equal(ta, ta2)


def test_shipped_mpn_map_follows_the_trajectory_through_its_prior(shipped, scene):
    # Asserts: the shipped MPN's own map differs between the row and the column by >= CHANGE
    # (measured 0.017-0.042 over 18 pairs; same seed, so the same sampler noise). The change
    # comes from the unet-reg prior the MPN refines (the prior alone moves by the same
    # amount, asserted here too), not from the MPN's own conditioning (next test). Same
    # inputs, same map: the fresh-network test above checks it on the same code path.
    a = _shipped_mpn_predict(shipped, scene, "a")
    b = _shipped_mpn_predict(shipped, scene, "b")
    assert _max_change(a, b, scene["mask"]) >= CHANGE
    reg = learned.RegressionPredictor(given=shipped)
    prior = [reg.predict(scene["obs"], scene["mask"], scene[k]).image for k in "ab"]
    assert _max_change(*prior, scene["mask"]) >= CHANGE


@pytest.mark.xfail(
    strict=True,
    reason="the shipped MPN barely uses its trajectory tokens: with prior, noise and sigma "
    "fixed, the row vs the column moves the one-step map by at most 1.4e-4 (measured "
    "4.6e-5-1.4e-4 over 18 trajectory pairs on 3 maps), below CHANGE = 0.01",
)
def test_shipped_mpn_itself_follows_the_trajectory(shipped, scene):
    # Asserts: the shipped MPN's one-step estimate (sigma_max, the sampler's only step) with
    # the same noise, observation and unet-reg prior differs by >= CHANGE when only the
    # trajectory tokens differ (row vs column).
    enc, mpn, reg = (shipped[k][0] for k in ("traj_encoder", "mpn", "unet_reg"))
    mask = torch.from_numpy(scene["mask"]).float()[:, None]
    b = {
        "observed": torch.from_numpy(scene["obs"])[:, None],
        "mask": mask,
        "traj": _traj(scene, "a"),
    }
    x = SIGMA_MAX * torch.randn(1, 1, CELLS, CELLS, generator=torch.Generator().manual_seed(0))
    sigma = torch.full((1,), SIGMA_MAX)
    with torch.no_grad():
        cond = mpn_cond(b, reg_forward(reg, enc, b))
        out = [from_signed(mpn(x, sigma, cond, enc(_traj(scene, k))[1])) for k in "ab"]
    assert _max_change(out[0][0, 0].numpy(), out[1][0, 0].numpy(), scene["mask"][0]) >= CHANGE


@pytest.mark.xfail(
    strict=True,
    reason="the shipped T-AEM barely uses its trajectory embedding: the row vs the column "
    "moves its map by 6.1e-3 here, below CHANGE = 0.01 (2.8e-3-1.2e-2 over 18 row/column "
    "pairs on 3 maps, 5 of them >= CHANGE)",
)
def test_shipped_taem_map_follows_the_trajectory(shipped, scene):
    # Asserts: the shipped T-AEM's map differs between the row and the column by >= CHANGE.
    p = learned.AEMPredictor(trajectory=True, given=shipped)
    a, b = (p.predict(scene["obs"], scene["mask"], scene[k]).image for k in "ab")
    assert _max_change(a, b, scene["mask"]) >= CHANGE
