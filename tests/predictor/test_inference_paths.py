"""The shipped learned predictors' inference paths: the row cache, AEM's lock-step cascade
and window cache, the 4cnet pipeline against its consistency-MPN variant, and the device
argument."""

from __future__ import annotations

import numpy as np
import pytest

from predictor import registry
from testbed.core.config import ConfigError


def _maps(b: int, n: int = 150, seed: int = 0):
    rng = np.random.default_rng(seed)
    img = (0.6 * rng.random((b, n, n))).astype(np.float32)
    img[:, 40:60, 70:90] = 1.0
    mask = np.zeros((b, n, n), bool)
    for i in range(b):
        r, c = 20 + 30 * i, 30 + 20 * i
        mask[i, r : r + 40, c : c + 50] = True
    traj = np.zeros((b, n, n), np.float32)
    traj[:, 100, 10:120] = 1.0
    return img, mask, traj


@pytest.mark.parametrize("name", ["4cnet", "aem"])
def test_row_cache_gives_the_same_maps_and_skips_unchanged_rows(name):
    obs, mask, traj = _maps(2)
    cached = registry.make(name, resolution=0.1)
    first = cached.predict(obs, mask, traj)
    again = cached.predict(obs, mask, traj)
    assert cached.cache_hits == 2  # both robots' rows came from the cache the second time
    np.testing.assert_array_equal(first.image, again.image)
    fresh = registry.make(name, resolution=0.1)
    fresh.CACHE_ROWS = 0  # evicts every row at once: no hits
    other = fresh.predict(obs, mask, traj)
    other = fresh.predict(obs, mask, traj)
    assert fresh.cache_hits == 0
    np.testing.assert_array_equal(first.image, other.image)
    # one robot's map changes: only its row is predicted again
    mask2 = mask.copy()
    mask2[1, 120:130, 120:130] = True
    before = cached.rows_predicted
    cached.predict(obs, mask2, traj)
    assert cached.rows_predicted - before == 1


@pytest.mark.parametrize("name", ["aem", "taem"])
def test_aem_reuses_the_windows_a_new_observation_did_not_change(name):
    # A 30 m map (300 x 300 at 0.1 m): a robot sees a little more in one corner between two
    # planning cycles. Windows whose input did not change come from the window cache, and
    # the map equals a fresh predictor's.
    obs, mask, traj = _maps(1, n=300)
    p = registry.make(name, resolution=0.1)
    p.predict(obs, mask, traj)
    first = p.windows_predicted
    assert first > 0
    mask2 = mask.copy()
    mask2[0, 60:72, 30:80] = True  # a strip just beyond what was seen
    again = p.predict(obs, mask2, traj).image
    assert 0 < p.windows_predicted - first < first  # some windows predicted again, not all
    fresh = registry.make(name, resolution=0.1).predict(obs, mask2, traj).image
    np.testing.assert_allclose(again, fresh, atol=1e-5)
    np.testing.assert_array_equal(again[mask2], obs[mask2])


@pytest.mark.parametrize("name", ["aem", "taem"])
def test_aem_lock_step_cascade_equals_one_robot_at_a_time(name):
    obs, mask, traj = _maps(3)
    p = registry.make(name, resolution=0.1)
    together = p.predict(obs, mask, traj).image
    for i in range(3):
        alone = registry.make(name, resolution=0.1).predict(
            obs[i : i + 1], mask[i : i + 1], traj[i : i + 1]
        )
        np.testing.assert_allclose(alone.image[0], together[i], atol=1e-5)
    # the prediction fills the unobserved cells and keeps the observed ones
    np.testing.assert_array_equal(together[mask], obs[mask])
    assert together[~mask].std() > 0


def test_aem_slides_over_a_30_m_map_without_stretching_it():
    obs, mask, traj = _maps(1, n=300)
    out = registry.make("aem", resolution=0.1).predict(obs, mask, traj)
    assert out.image.shape == (1, 300, 300)
    np.testing.assert_array_equal(out.image[mask], obs[mask])


def test_shipped_4cnet_skips_the_mpn_and_4cnet_cm_samples_it_on_the_prior():
    from predictor.fourcnet import MapNetFourCNet, MPNFourCNet, SeparateHeadFourCNet

    obs, mask, traj = _maps(2)
    shipped = registry.make("4cnet", resolution=0.1)
    assert isinstance(shipped, MapNetFourCNet) and shipped.deterministic
    assert shipped.map_stem == "map_net_ft" and shipped.cn is not None
    # 4cnet-sep is the unet-reg prior + obstacle head; 4cnet-cm puts the MPN between them.
    base = registry.make("4cnet-sep", resolution=0.1)
    cm = registry.make("4cnet-cm", resolution=0.1)
    assert isinstance(base, SeparateHeadFourCNet) and base.deterministic
    assert isinstance(cm, MPNFourCNet) and not cm.deterministic
    assert cm.stem == "mpn" and cm.prior_net is not None and cm.head is not None
    a, b = base.predict(obs, mask, traj), cm.predict(obs, mask, traj)
    unobs = ~mask
    diff = np.abs(a.image[unobs] - b.image[unobs]).mean()
    # the consistency MPN refines the prior only slightly (docs/training.md): the two maps
    # differ, but by a few hundredths of the image range on average
    assert 0.0 < diff < 0.05
    assert a.confidence is not None and a.confidence.shape == obs.shape


def test_a_cuda_device_on_a_machine_without_one_is_refused_by_name():
    import torch

    if torch.cuda.is_available():
        pytest.skip("this machine has CUDA: the refusal cannot happen")
    with pytest.raises(ConfigError, match=r"--device cuda: .*sees no CUDA GPU.*--device cpu"):
        registry.make("unet-reg", resolution=0.1, device="cuda")
    p = registry.make("unet-reg", resolution=0.1, device="auto")
    assert p.device.type == "cpu"


def test_aem_inference_copy_folds_batch_norm_with_the_same_outputs():
    import torch

    p = registry.make("taem", resolution=0.1)
    x = torch.rand(5, 2, 24, 24)
    emb = torch.randn(5, p.preset.encoder.embed_dim)
    with torch.no_grad():
        want = p.net(x, emb)
        got = p.fast(x, emb)
    assert not any(isinstance(m, torch.nn.BatchNorm2d) for m in p.fast.modules())
    assert any(isinstance(m, torch.nn.BatchNorm2d) for m in p.net.modules())  # untouched
    torch.testing.assert_close(got, want, atol=1e-5, rtol=1e-4)


def test_cascade_levels_give_the_one_window_at_a_time_result(monkeypatch):
    from predictor import learned

    obs, mask, traj = _maps(2)
    levelled = registry.make("aem", resolution=0.1).predict(obs, mask, traj).image
    cascade_levels = learned.cascade_levels

    def one_at_a_time(wins, order, w):
        return [[wins[int(k)]] for k in order]

    monkeypatch.setattr(learned, "cascade_levels", one_at_a_time)
    sequential = registry.make("aem", resolution=0.1).predict(obs, mask, traj).image
    np.testing.assert_allclose(levelled, sequential, atol=1e-5)
    # levels are independent sets: no two windows of a level overlap
    starts = (0, 19, 38, 57, 76, 95, 104)  # a 30 x 30 m map on the small grid (128 cells)
    wins = [(r, c) for r in starts for c in starts]
    order = np.random.default_rng(0).permutation(len(wins))
    levels = cascade_levels(wins, order, 24)
    assert sum(len(lv) for lv in levels) == len(wins) and len(levels) < len(wins)
    for lv in levels:
        for a in range(len(lv)):
            for b in range(a + 1, len(lv)):
                assert abs(lv[a][0] - lv[b][0]) >= 24 or abs(lv[a][1] - lv[b][1]) >= 24
