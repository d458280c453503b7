"""Map prediction metrics: known answers, region restriction, batching, FSIM against piq."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from numpy.testing import assert_allclose

from predictor import fsim as fsim_mod
from predictor import metrics
from tests.predictor.piq_shim import load_piq
from tests.predictor.synthetic import map_images, smooth_images

piq = load_piq()
INSTALL_REFERENCES = (
    "`make install`, or `.venv/bin/pip install --no-deps -r requirements-nodeps.txt`"
)


@pytest.fixture
def reference_piq():
    """Return piq, the FSIM reference; fail (not skip) naming the install command if absent:
    `make install` installs it, so a missing reference is a broken setup, not an option."""
    if piq is None:
        pytest.fail(
            f"piq (the reference FSIM) is not installed; install it with {INSTALL_REFERENCES}"
        )
    return piq


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(7)


def test_identical_maps_score_perfectly(rng: np.random.Generator) -> None:
    truth = map_images(rng, 3, 48)
    traj = np.zeros_like(truth)
    traj[:, 5, :] = 1.0
    traj[truth > 0.8] = 0.0  # trajectories run on free ground
    out = metrics.evaluate(truth, truth, np.zeros(truth.shape, bool), traj)
    for label in ("unobserved", "map"):
        assert_allclose(out[f"mse_{label}"], 0.0)
        assert_allclose(out[f"oiou_{label}"], 1.0)
        assert_allclose(out[f"fsim_{label}"], 1.0, atol=1e-6)
        assert_allclose(out[f"vts_{label}"], 1.0)


def test_constant_offset_gives_known_mse() -> None:
    truth = np.full((2, 10, 10), 0.3, np.float32)
    assert_allclose(metrics.mse(truth + 0.1, truth), [25.5**2] * 2, rtol=1e-5)  # 650.25


def test_half_the_obstacles_gives_oiou_half() -> None:
    truth = np.zeros((1, 8, 8), np.float32)
    truth[0, 2, 0:4] = 1.0
    pred = truth.copy()
    pred[0, 2, 2:4] = 0.3
    assert_allclose(metrics.oiou(pred, truth), [0.5])
    # A false obstacle enlarges the union: 2 / (4 + 1).
    pred[0, 6, 6] = 0.9
    assert_allclose(metrics.oiou(pred, truth), [0.4])


def test_oiou_uses_the_method_threshold_and_defines_the_empty_union() -> None:
    truth = np.zeros((1, 4, 4), np.float32)
    truth[0, 0, 0] = 1.0
    pred = np.zeros_like(truth)
    pred[0, 0, 0] = 0.75
    assert_allclose(metrics.oiou(pred, truth), [0.0])  # 0.75 is free at the default 0.8
    assert_allclose(metrics.oiou(pred, truth, threshold=0.7), [1.0])
    free = np.zeros_like(truth)
    assert_allclose(metrics.oiou(free, free), [1.0])
    assert np.isnan(metrics.oiou(free, free, empty=np.nan)).all()


def test_vts_three_of_four_trajectory_cells_free() -> None:
    pred = np.full((1, 5, 5), 0.3, np.float32)
    traj = np.zeros_like(pred)
    traj[0, 1, 1:5] = 1.0
    pred[0, 1, 4] = 1.0
    assert_allclose(metrics.vts(pred, traj), [0.75])
    assert_allclose(metrics.vts(pred, traj, threshold=1.0), [1.0])  # <= threshold is free
    assert np.isnan(metrics.vts(pred, np.zeros_like(traj))).all()


def test_region_variants_ignore_cells_outside(rng: np.random.Generator) -> None:
    truth = map_images(rng, 2, 40)
    pred = np.clip(truth + 0.05 * smooth_images(rng, 2, 40, 2.0), 0, 1)
    region = np.zeros(truth.shape, bool)
    region[:, :, 20:] = True
    traj = np.zeros_like(truth)
    traj[:, 10, :] = 1.0
    other = pred.copy()
    other[~region] = rng.random(int((~region).sum()))
    for name, args in (
        ("mse", (truth,)),
        ("oiou", (truth,)),
        ("vts", (traj,)),
    ):
        f = getattr(metrics, name)
        assert_allclose(f(other, *args, region), f(pred, *args, region))
        assert not np.allclose(f(other, *args), f(pred, *args))
    # FSIM's PC and gradients see the whole image, so a region score only depends on the
    # region's cells up to the filters' reach; the region mean itself drops outside cells.
    s, pcm = fsim_mod.fsim_maps(torch.from_numpy(pred), torch.from_numpy(truth))
    w = torch.from_numpy(region).float()
    manual = ((s * pcm * w).sum((1, 2)) / (pcm * w).sum((1, 2))).double().numpy()
    assert_allclose(metrics.fsim(pred, truth, region), manual, rtol=1e-6)
    assert_allclose(metrics.fsim(pred, truth, np.ones_like(region)), metrics.fsim(pred, truth))


def test_empty_region_gives_nan(rng: np.random.Generator) -> None:
    truth = map_images(rng, 2, 32)
    empty = np.zeros(truth.shape, bool)
    assert np.isnan(metrics.mse(truth, truth, empty)).all()
    assert np.isnan(metrics.fsim(truth, truth, empty)).all()
    assert_allclose(metrics.oiou(truth, truth, empty), 1.0)


def test_batch_shapes_and_broadcasting(rng: np.random.Generator) -> None:
    truth = map_images(rng, 1, 32)[0]
    pred = np.stack([truth, np.clip(truth + 0.1, 0, 1), np.zeros_like(truth)])
    mask = np.zeros(truth.shape, bool)
    mask[:, :16] = True
    traj = np.zeros(truth.shape, np.float32)
    traj[3, :] = 1
    out = metrics.evaluate(pred, truth, mask, traj, threshold=0.8)
    assert sorted(out) == sorted(
        f"{m}_{r}" for m in ("mse", "oiou", "fsim", "vts") for r in ("unobserved", "map")
    )
    for v in out.values():
        assert v.shape == (3,)
    assert out["mse_map"][0] == 0 and out["mse_map"][1] > 0
    assert out["fsim_map"][0] > out["fsim_map"][1] > out["fsim_map"][2]
    # Per-sample values equal the same metric computed one sample at a time.
    for b in range(3):
        one = metrics.evaluate(pred[b], truth, mask, traj)
        for key, v in one.items():
            assert_allclose(v, out[key][b : b + 1], rtol=1e-5, err_msg=key)
    # 2-D calls (as testbed.app.trial's callers may make) still give a scalar-like value.
    assert np.ndim(metrics.mse(pred[1], truth)) == 0
    assert "vts_map" not in metrics.evaluate(pred, truth, mask)
    assert "fsim_map" not in metrics.evaluate(pred, truth, mask, fsim_metric=False)


def test_fsim_is_symmetric_and_decreases_with_distortion(rng: np.random.Generator) -> None:
    x = map_images(rng, 1, 64)
    noise = smooth_images(rng, 1, 64, 1.0) - 0.5
    scores = [metrics.fsim(np.clip(x + a * noise, 0, 1), x)[0] for a in (0.0, 0.1, 0.3, 0.6)]
    assert scores[0] == pytest.approx(1.0, abs=1e-6)
    assert all(a > b for a, b in zip(scores, scores[1:], strict=False))
    y = np.clip(x + 0.3 * noise, 0, 1)
    assert_allclose(metrics.fsim(y, x), metrics.fsim(x, y), rtol=1e-6)


def _piq_fsim(ref, x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Return piq's grey-level FSIM per image of ``[B, H, W]`` batches in [0, 1]."""
    tx, ty = torch.from_numpy(x)[:, None], torch.from_numpy(y)[:, None]
    out = ref.fsim(tx, ty, data_range=1.0, chromatic=False, reduction="none")
    return out.double().numpy()


@pytest.mark.parametrize("size", [64, 65, 224, 400])
def test_fsim_matches_piq_on_smooth_images(
    rng: np.random.Generator, size: int, reference_piq
) -> None:
    # 400 px exercises the 2 x 2 block averaging that FSIM applies above ~384 px.
    x = smooth_images(rng, 2, size, 3.0)
    y = np.clip(x + 0.2 * (smooth_images(rng, 2, size, 1.5) - 0.5), 0, 1).astype(np.float32)
    assert_allclose(fsim_mod.fsim(x, y), _piq_fsim(reference_piq, x, y), atol=1e-4)


@pytest.mark.parametrize("size", [64, 224])
def test_fsim_matches_piq_on_map_images(rng: np.random.Generator, size: int, reference_piq) -> None:
    x = map_images(rng, 2, size)
    y = map_images(rng, 2, size)  # unrelated maps: low similarity
    z = np.clip(x + 0.1 * (smooth_images(rng, 2, size, 2.0) - 0.5), 0, 1).astype(np.float32)
    for other in (y, z):
        assert_allclose(fsim_mod.fsim(x, other), _piq_fsim(reference_piq, x, other), atol=1e-4)


def test_fsim_matches_piq_on_non_square_images(rng: np.random.Generator, reference_piq) -> None:
    x = map_images(rng, 1, 96)[:, :, :60].copy()
    y = np.clip(x + 0.1 * (smooth_images(rng, 1, 96, 2.0)[:, :, :60] - 0.5), 0, 1)
    y = y.astype(np.float32)
    assert_allclose(fsim_mod.fsim(x, y), _piq_fsim(reference_piq, x, y), atol=1e-4)


def test_fsim_accepts_views_torch_cannot_wrap(rng: np.random.Generator) -> None:
    x = map_images(rng, 3, 32)
    y = np.clip(x + 0.1, 0, 1)
    flipped = metrics.fsim(x[::-1][:1], y[::-1][:1])  # negative stride, length-1 axis
    assert_allclose(flipped, metrics.fsim(x[2:], y[2:]))
    shared = metrics.fsim(x, np.broadcast_to(y[0], x.shape))  # read-only broadcast view
    assert_allclose(shared[0], metrics.fsim(x[:1], y[:1])[0])


def test_near_region_metrics_score_only_cells_next_to_observed_ones() -> None:
    truth = np.zeros((1, 20, 20), np.float32)
    truth[0, :, 11] = 1.0  # a wall 2 cells from the observed half
    truth[0, :, 18] = 1.0  # one 9 cells from it
    mask = np.zeros((1, 20, 20), bool)
    mask[0, :, :9] = True
    near = metrics.near_region(mask, 3.0)
    assert near[0, :, 9:12].all() and not near[0, :, 12:].any() and not near[0, :, :9].any()
    assert not metrics.near_region(np.zeros((1, 4, 4), bool), 3.0).any()
    # A prediction with only the near wall: perfect near, half the unobserved walls.
    pred = truth.copy()
    pred[0, :, 18] = 0.0
    out = metrics.evaluate(pred, truth, mask, threshold=0.8, near_radius_cells=3.0)
    assert out["oiou_near"][0] == pytest.approx(1.0)
    assert out["oiou_unobserved"][0] == pytest.approx(0.5)
    assert out["mse_near"][0] == 0.0 and out["mse_unobserved"][0] > 0
    assert {"fsim_near", "fsim_unobserved", "fsim_map"} <= set(out)


def test_table_cell_says_on_how_many_samples_a_metric_is_defined() -> None:
    from predictor import evaluate

    res = evaluate.EvalResult(
        values={
            ("m", "2-6 robots, CSP 100%"): {
                "mse_unobserved": np.array([1.0, 3.0, 5.0, 7.0]),
                "oiou_unobserved": np.array([0.5, 0.5, 0.5, 0.5]),
                "fsim_unobserved": np.full(4, np.nan),
                "vts_unobserved": np.array([np.nan, 1.0, np.nan, 0.5]),
            }
        },
        seconds_per_sample={"m": 0.01},
        thresholds={"m": 0.6},
    )
    row = [ln for ln in evaluate.markdown_table(res, {}).splitlines() if ln.startswith("| 2-6")]
    cells = [c.strip() for c in row[0].strip("|").split("|")]
    assert cells[4] == "4 ± 2.24"  # every sample defined: no count
    assert cells[6] == "—"  # defined on none
    assert cells[7] == "0.75 ± 0.25 (n = 2 of 4)"
    assert cells[8] == "—"  # no confidence: no AUROC


def test_uncertainty_auroc_ranks_the_wrong_cells() -> None:
    truth = np.full((1, 4, 4), 0.3, np.float32)
    truth[0, 0, :2] = 1.0  # two true obstacles
    pred = truth.copy()
    pred[0, 0, 0] = 0.3  # a missed obstacle: wrong class
    pred[0, 3, 3] = 0.5  # terrain 0.2 off: wrong height
    pred[0, 2, 2] = 0.33  # within the height tolerance: right
    wrong = metrics.wrong_cells(pred, truth, 0.8)
    assert wrong.sum() == 2 and wrong[0, 0, 0] and wrong[0, 3, 3]
    good = np.where(wrong, 0.1, 0.9).astype(np.float32)  # distrusts exactly the wrong cells
    assert_allclose(metrics.uncertainty_auroc(pred, truth, good, None, 0.8), [1.0])
    assert_allclose(metrics.uncertainty_auroc(pred, truth, 1 - good, None, 0.8), [0.0])
    assert_allclose(metrics.uncertainty_auroc(pred, truth, np.full_like(pred, 0.7)), [0.5])
    region = ~wrong  # only right cells: nothing to rank
    assert np.isnan(metrics.uncertainty_auroc(pred, truth, good, region, 0.8)[0])
