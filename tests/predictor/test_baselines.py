"""Non-learned baselines: inpainting and DB behind the predictor interface."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from numpy.testing import assert_allclose, assert_array_equal

from predictor import metrics, registry
from predictor.base import NonPredictive, Predictor
from predictor.baselines import DatabasePredictor, Inpaint
from predictor.baselines.db import blend, dihedral
from predictor.baselines.inpaint import FREE_FILL
from tests.predictor.synthetic import map_images

SIZE = 64


@pytest.fixture(scope="module")
def database_maps() -> np.ndarray:
    return map_images(np.random.default_rng(11), 120, SIZE)


def _observe(truth: np.ndarray, mask: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    """Return the observed image: truth where observed, garbage elsewhere (must be ignored)."""
    return np.where(mask, truth, rng.random(truth.shape)).astype(np.float32)


def _disc_masks(b: int, size: int) -> np.ndarray:
    yy, xx = np.mgrid[:size, :size]
    return np.stack(
        [
            (yy - size * (0.3 + 0.1 * i)) ** 2 + (xx - size * 0.4) ** 2 < (0.3 * size) ** 2
            for i in range(b)
        ]
    )


def test_baselines_keep_observed_cells(database_maps: np.ndarray) -> None:
    rng = np.random.default_rng(0)
    truth = map_images(rng, 3, SIZE)
    mask = _disc_masks(3, SIZE)
    observed = _observe(truth, mask, rng)
    traj = np.zeros_like(truth)
    for p in (Inpaint("telea"), Inpaint("ns"), DatabasePredictor(database_maps)):
        assert isinstance(p, Predictor)
        pred = p.predict(observed, mask, traj)
        assert pred.image.shape == truth.shape and pred.image.dtype == np.float32
        assert pred.confidence is None
        assert_array_equal(pred.image[mask], observed[mask], err_msg=p.name)
        assert pred.image.min() >= 0 and pred.image.max() <= 1


def test_inpaint_fills_a_ramp_better_than_the_mean() -> None:
    ramp = np.tile(np.linspace(0.0, 0.6, SIZE, dtype=np.float32), (SIZE, 1))[None]
    mask = np.ones(ramp.shape, bool)
    mask[:, 16:48, 20:44] = False
    observed = np.where(mask, ramp, 0.0).astype(np.float32)
    traj = np.zeros_like(ramp)
    mean_fill = metrics.mse(NonPredictive().predict(observed, mask, traj).image, ramp, ~mask)
    for method in ("telea", "ns"):
        mse = metrics.mse(Inpaint(method).predict(observed, mask, traj).image, ramp, ~mask)
        # Measured (0-255 scale): mean fill 283, Telea 117, NS 56.
        assert mse[0] < 0.5 * mean_fill[0], (method, mse, mean_fill)


def test_inpaint_edge_cases_and_validation() -> None:
    img = np.full((2, 8, 8), 0.2, np.float32)
    none = np.zeros(img.shape, bool)
    out = Inpaint().predict(img, none, img).image
    assert_allclose(out, FREE_FILL)
    full = np.ones(img.shape, bool)
    assert_array_equal(Inpaint("ns").predict(img, full, img).image, img)
    with pytest.raises(ValueError, match="method"):
        Inpaint("fast")
    with pytest.raises(ValueError, match="radius"):
        Inpaint(radius=0)


def test_db_recovers_the_exact_map_among_distractors(database_maps: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    truth = database_maps[[17, 90]]
    mask = _disc_masks(2, SIZE)
    observed = _observe(truth, mask, rng)
    db = DatabasePredictor(database_maps)
    chosen = db.match(observed, mask)
    assert_array_equal(chosen.index, [17, 90])
    assert_array_equal(chosen.transform, [0, 0])
    assert_array_equal(chosen.shift, [[0, 0], [0, 0]])
    pred = db.predict(observed, mask, np.zeros_like(truth))
    # Aligned exactly, the seam residual is zero: only float16 storage error remains.
    assert metrics.mse(pred.image, truth, ~mask).max() < 1e-2


@pytest.mark.parametrize("d", range(8))
def test_db_aligns_a_transformed_copy(database_maps: np.ndarray, d: int) -> None:
    rng = np.random.default_rng(2)
    truth = map_images(rng, 1, SIZE)[0]
    maps = database_maps.copy()
    maps[42] = dihedral(truth, d)
    mask = _disc_masks(1, SIZE)
    observed = _observe(truth[None], mask, rng)
    db = DatabasePredictor(maps)
    chosen = db.match(observed, mask)
    assert chosen.index[0] == 42
    assert_allclose(dihedral(maps[42], int(chosen.transform[0])), truth, atol=1e-3)
    pred = db.predict(observed, mask, np.zeros_like(observed))
    assert metrics.mse(pred.image, truth[None], ~mask)[0] < 1e-2


def test_db_finds_a_shifted_copy(database_maps: np.ndarray) -> None:
    rng = np.random.default_rng(3)
    truth = map_images(rng, 1, SIZE)[0]
    maps = database_maps.copy()
    cell = SIZE // 16
    maps[5] = np.roll(truth, (-cell, 2 * cell), axis=(0, 1))  # the truth moved by (-1, +2)
    mask = np.zeros((1, SIZE, SIZE), bool)
    mask[:, 8:56, 8:40] = True
    observed = _observe(truth[None], mask, rng)
    chosen = DatabasePredictor(maps).match(observed, mask)
    assert chosen.index[0] == 5 and chosen.transform[0] == 0
    assert_array_equal(chosen.shift[0], [1, -2])
    assert chosen.score[0] < 1e-6


def test_db_queries_of_another_size(database_maps: np.ndarray) -> None:
    import cv2

    rng = np.random.default_rng(4)
    truth = cv2.resize(database_maps[33], (96, 96), interpolation=cv2.INTER_LINEAR)[None]
    mask = _disc_masks(1, 96)
    observed = _observe(truth, mask, rng)
    db = DatabasePredictor(database_maps)
    pred = db.predict(observed, mask, np.zeros_like(truth))
    assert db.match(observed, mask).index[0] == 33
    assert pred.image.shape == truth.shape
    assert_array_equal(pred.image[mask], observed[mask])
    assert metrics.mse(pred.image, truth, ~mask)[0] < 20.0  # resampling error only


def test_db_with_nothing_observed_assumes_free(database_maps: np.ndarray) -> None:
    img = np.zeros((1, SIZE, SIZE), np.float32)
    none = np.zeros(img.shape, bool)
    db = DatabasePredictor(database_maps[:10])
    assert db.match(img, none).index[0] == -1
    assert_allclose(db.predict(img, none, img).image, FREE_FILL)


def test_blend_keeps_observed_and_fades_the_seam() -> None:
    obs = np.full((32, 32), 0.5, np.float32)
    ref = np.full((32, 32), 0.2, np.float32)
    mask = np.zeros((32, 32), bool)
    mask[:, :16] = True
    out = blend(obs, mask, ref, sigma=2.0)
    assert_array_equal(out[mask], obs[mask])
    seam = out[0, 16:]
    assert 0.2 < seam[0] < 0.5 and np.all(np.diff(seam) <= 0) and seam[-1] == pytest.approx(0.2)
    assert_allclose(blend(ref, mask, ref, 2.0), ref)  # agreement adds nothing


def test_db_save_load_round_trip(database_maps: np.ndarray, tmp_path: Path) -> None:
    path = tmp_path / "sub" / "db.npz"
    db = DatabasePredictor.build(database_maps, path, grid=8, max_shift=1, refine=4, sigma=1.5)
    back = DatabasePredictor.load(path)
    assert_array_equal(back.maps, db.maps)
    assert (back.grid, back.max_shift, back.refine, back.sigma) == (8, 1, 4, 1.5)
    rng = np.random.default_rng(5)
    mask = _disc_masks(2, SIZE)
    observed = _observe(database_maps[:2], mask, rng)
    assert_array_equal(
        back.predict(observed, mask, observed).image, db.predict(observed, mask, observed).image
    )
    small = DatabasePredictor.build(database_maps, tmp_path / "s.npz", 10, np.random.default_rng(0))
    assert len(small) == 10
    with pytest.raises(ValueError, match="rng"):
        DatabasePredictor.build(database_maps, tmp_path / "t.npz", 10)
    with pytest.raises(FileNotFoundError, match="does_not_exist.npz"):
        DatabasePredictor.load(tmp_path / "does_not_exist.npz")
    np.savez(tmp_path / "other.npz", maps=database_maps)
    with pytest.raises(ValueError, match="not a DB database"):
        DatabasePredictor.load(tmp_path / "other.npz")


def test_db_rejects_bad_maps() -> None:
    with pytest.raises(ValueError, match=r"\[N, H, W\]"):
        DatabasePredictor(np.zeros((8, 8), np.float32))
    bad = np.zeros((2, 8, 8), np.float32)
    bad[0, 0, 0] = np.nan
    with pytest.raises(ValueError, match=r"\[0, 1\]"):
        DatabasePredictor(bad)


def test_registry_names_and_db_file(
    database_maps: np.ndarray, tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    assert {"inpaint", "db"} <= set(registry.names("core"))
    assert registry.make("inpaint").name == "inpaint"
    path = tmp_path / "db_small.npz"
    with pytest.raises(FileNotFoundError, match="db_small.npz.*fourcnet build-db"):
        registry.make("db", weights=tmp_path)
    DatabasePredictor.build(database_maps[:20], path)
    db = registry.make("db", weights=tmp_path)
    assert isinstance(db, DatabasePredictor) and len(db) == 20
    # Without a folder: the one $FOURCNET_WEIGHTS names, read when the predictor is made.
    monkeypatch.setenv("FOURCNET_WEIGHTS", str(tmp_path))
    assert len(registry.make("db")) == 20


def test_db_non_square_maps_use_the_four_shape_keeping_transforms() -> None:
    rng = np.random.default_rng(6)
    maps = map_images(rng, 30, SIZE)[:, :48, :].copy()
    truth = maps[7].copy()
    maps[7] = dihedral(truth, 6)  # upside down: rotation by 180 after a mirror
    db = DatabasePredictor(maps)
    assert_array_equal(db.transforms, [0, 2, 4, 6])
    mask = np.zeros((1, 48, SIZE), bool)
    mask[:, 10:40, 5:30] = True
    chosen = db.match(_observe(truth[None], mask, rng), mask)
    assert chosen.index[0] == 7 and chosen.transform[0] == 6


def test_db_coarse_search_matches_a_brute_force_twin(database_maps: np.ndarray) -> None:
    """The matmul search ranks (shift, transform, reference) like an explicit loop."""
    import torch

    rng = np.random.default_rng(8)
    maps = database_maps[:20]
    db = DatabasePredictor(maps, grid=8, max_shift=1, refine=12)
    mask = _disc_masks(1, SIZE)
    observed = _observe(map_images(rng, 1, SIZE), mask, rng)
    cand, _ = db._candidates(observed, mask)

    def pool(a: np.ndarray) -> np.ndarray:
        return torch.nn.functional.adaptive_avg_pool2d(torch.from_numpy(a)[None], 8)[0].numpy()

    w = pool(mask[0].astype(np.float32))
    total = pool(np.where(mask[0], observed[0], 0).astype(np.float32))
    q = np.where(w > 1e-6, total / np.maximum(w, 1e-6), 0)
    coarse = [pool(m.astype(np.float32)) for m in maps]
    scores = []
    for dy, dx in db._shifts():
        for d in db.transforms:
            for r in coarse:
                ref = dihedral(r, int(d))
                num = den = 0.0
                for y in range(8):
                    for x in range(8):
                        u, v = y - dy, x - dx  # the reference moved by (dy, dx)
                        if 0 <= u < 8 and 0 <= v < 8:
                            num += w[y, x] * (q[y, x] - ref[u, v]) ** 2
                            den += w[y, x]
                scores.append(num / den if den >= 0.5 * w.sum() else np.inf)
    assert_array_equal(cand[0], np.argsort(scores, kind="stable")[:12])


def test_oracle_parts_split_the_truth_into_obstacles_and_heights() -> None:
    # Asserts: oracle-obstacles knows exactly the unobserved obstacles and fills free ground
    # as NPE does; oracle-heights knows the free ground's heights and no unobserved obstacle;
    # both keep the observed cells; an unknown part is refused naming the choices.
    from predictor.base import OBSTACLE_THRESHOLD, Oracle
    from testbed.core.maps import GridMap

    rng = np.random.default_rng(0)
    heights = rng.uniform(0.0, 0.3, (20, 20)).astype(np.float32)
    obstacles = np.zeros((20, 20), bool)
    obstacles[5:9, 5:12] = True
    truth = GridMap(heights, obstacles, 0.1)
    img = truth.image()
    mask = np.zeros((1, 20, 20), bool)
    mask[0, :, :4] = True
    observed = np.where(mask, img[None], 0.0).astype(np.float32)
    traj = np.zeros_like(observed)
    npe = NonPredictive().predict(observed, mask, traj).image[0]
    full = Oracle(truth).predict(observed, mask, traj).image[0]
    obs_only = Oracle(truth, "obstacles").predict(observed, mask, traj).image[0]
    h_only = Oracle(truth, "heights").predict(observed, mask, traj).image[0]
    assert np.array_equal(full, img)
    unseen = ~mask[0]
    assert np.array_equal(obs_only > OBSTACLE_THRESHOLD, obstacles)
    free = unseen & ~obstacles
    assert np.array_equal(obs_only[free], npe[free])
    assert np.allclose(h_only[free], img[free]) and not (h_only > OBSTACLE_THRESHOLD).any()
    assert np.array_equal(h_only[unseen & obstacles], npe[unseen & obstacles])
    for out in (obs_only, h_only):
        assert np.array_equal(out[mask[0]], img[mask[0]])
    assert Oracle(truth, "heights").name == "oracle-heights"
    with pytest.raises(ValueError, match="choose one of all, obstacles, heights"):
        Oracle(truth, "walls")
