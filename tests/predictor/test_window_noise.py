"""The MPN's sampling noise: each sliding window draws its own, and a call is reproducible."""

from __future__ import annotations

import numpy as np
import pytest

from predictor.fourcnet import MPNFourCNet
from predictor.learned import load_network, window_seed


@pytest.fixture(scope="module")
def nets() -> dict:
    """Return the shipped networks the MPN's map needs, loaded once (stem -> net, sidecar)."""
    enc = load_network("traj_encoder")
    dim = enc[0].token_dim
    return {"traj_encoder": enc, **{s: load_network(s, token_dim=dim) for s in ("mpn", "unet_reg")}}


def _mpn(nets: dict, seed: int, samples: int | None = None) -> MPNFourCNet:
    """Return the shipped MPN's own map (no CN, no head): its output is the sampled map."""
    return MPNFourCNet("mpn", seed=seed, use_cn=False, stem="mpn", obstacle_head=False,
                       samples=samples, given=nets)


@pytest.fixture()
def mpn(nets) -> MPNFourCNet:
    return _mpn(nets, 5)


def test_window_seeds_differ_per_window_and_keep_the_per_call_seed() -> None:
    seeds = {window_seed(5, call, w) for call in range(50) for w in range(16)}
    assert len(seeds) == 50 * 16  # no two (call, window) pairs share a stream
    assert window_seed(5, 3, 0) == 5 * 1_000_003 + 3  # one-window calls keep their noise
    assert all(0 <= s < 2**64 for s in seeds)


def test_each_window_gets_its_own_noise(mpn: MPNFourCNet, monkeypatch) -> None:
    # A map three windows wide with nothing observed: every window sees the same input, so
    # any difference between their outputs comes from their noise.
    outputs: dict[int, np.ndarray] = {}
    model = mpn._model

    def spy(obs, mask, traj, window):
        img, conf = model(obs, mask, traj, window)
        outputs[window] = img
        return img, conf

    monkeypatch.setattr(mpn, "_model", spy)
    shape = (1, 64, 160)
    mpn.predict(np.zeros(shape, np.float32), np.zeros(shape, bool), np.zeros(shape, np.float32))
    assert sorted(outputs) == [0, 1, 2]
    for a, b in ((0, 1), (0, 2), (1, 2)):
        assert np.abs(outputs[a] - outputs[b]).max() > 1e-3, (a, b)


def test_the_same_call_gives_the_same_result(nets: dict) -> None:
    rng = np.random.default_rng(0)
    mask = np.zeros((1, 64, 110), bool)  # two windows
    mask[:, 20:40, 10:100] = True
    obs = np.where(mask, rng.random(mask.shape), 0).astype(np.float32)
    traj = np.zeros_like(obs)
    traj[:, 30, 5:105] = 1

    def first_call(seed: int) -> np.ndarray:
        return _mpn(nets, seed, samples=1).predict(obs, mask, traj).image

    same = first_call(5)
    np.testing.assert_array_equal(same, first_call(5))
    assert np.abs(same - first_call(6))[~mask].max() > 1e-3  # another seed, other noise
    np.testing.assert_array_equal(same[mask], obs[mask])
