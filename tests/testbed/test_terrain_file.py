from pathlib import Path

import cv2
import numpy as np
import pytest

from testbed.app.trial import Trial
from testbed.app.worlds import trial_config
from testbed.core.config import ConfigError
from testbed.world.obstacles import rasterize
from testbed.world.terrain import TerrainConfig, generate_terrain
from testbed.world.terrain_file import mask_rectangles, obstacles_from_mask


def _world(rows: int = 48, cols: int = 64, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Return (heights m, mask) of a small world: a ramp, an L-wall, a box and a speck."""
    rng = np.random.default_rng(seed)
    h = np.linspace(0.0, 0.25, cols)[None, :] + 0.03 * rng.random((rows, cols))
    m = np.zeros((rows, cols), bool)
    m[10:14, 8:40] = True
    m[10:36, 36:40] = True
    m[30:38, 12:20] = True
    m[5, 55] = True
    return h.astype(np.float32), m


def _npz(path: Path, **over) -> Path:
    h, m = _world()
    data = {"heights": h, "obstacles": m, "resolution": np.float64(0.1)} | over
    np.savez(path, **{k: v for k, v in data.items() if v is not None})
    return path


def test_mask_pieces_rasterise_to_the_mask_exactly():
    rng = np.random.default_rng(1)
    mask = rng.random((60, 70)) < 0.3
    mask |= np.roll(mask, 1, axis=1)  # blobs, not only single cells
    heights = np.zeros(mask.shape, np.float32)
    for res in (0.1, 0.05, 0.234375):
        obs = obstacles_from_mask(mask, heights, res, 0.7)
        assert (rasterize(obs, mask.shape, res) != mask).sum() == 0
    rects = mask_rectangles(mask)
    cover = np.zeros(mask.shape, int)
    for r0, r1, c0, c1 in rects:
        cover[r0:r1, c0:c1] += 1
    assert cover.max() == 1 and np.array_equal(cover == 1, mask)  # disjoint, exact tiling
    assert len(rects) < mask.sum() / 2


def test_npz_world_round_trip_and_trial_config_fills_size(tmp_path):
    path = _npz(tmp_path / "yard.npz")
    h, m = _world()
    cfg = trial_config({"terrain": {"file": str(path)}, "predictor": "npe"})
    assert cfg.terrain.size == (6.4, 4.8)
    assert cfg.terrain.resolution == 0.1
    assert cfg.terrain.obstacles.fraction == pytest.approx(m.mean())
    t = generate_terrain(cfg.terrain, 0)
    assert np.array_equal(t.grid.obstacles, m)
    np.testing.assert_allclose(t.grid.heights, h, atol=1e-7)
    assert all(o.z_top > o.z_bottom + 0.7 for o in t.obstacles)
    # The garden preset's own obstacle fraction gives way to the file's.
    g = trial_config({"world": "garden", "terrain": {"file": str(path)}})
    assert g.terrain.obstacles.fraction == pytest.approx(m.mean())


def test_png_pair_round_trip_and_a_tiny_trial_runs(tmp_path):
    h, m = _world()
    z_max = 0.3
    img16 = np.round(h / z_max * 65535).astype(np.uint16)
    cv2.imwrite(str(tmp_path / "yard.png"), img16[::-1])  # top image row = north
    cv2.imwrite(str(tmp_path / "yard_obstacles.png"), (m[::-1] * 255).astype(np.uint8))
    data = {
        "terrain": {"file": str(tmp_path / "yard.png"), "resolution": 0.1},
        "predictor": "npe",
        "robots": 2,
        "max_time": 2.0,
        "record": False,
    }
    cfg = trial_config(data)
    assert cfg.terrain.size == (6.4, 4.8)
    trial = Trial(cfg, out_root=tmp_path / "out")
    assert np.array_equal(trial.terrain.grid.obstacles, m)
    np.testing.assert_allclose(trial.terrain.grid.heights, h, atol=1e-5)
    s = trial.run()
    assert s["sim_time"] > 0 and s["team_coverage"] > 0


def test_8_bit_png_is_scaled_to_z_max(tmp_path):
    h8 = np.tile(np.array([0, 51, 255], np.uint8), (30, 10))
    cv2.imwrite(str(tmp_path / "a.png"), h8)
    cv2.imwrite(str(tmp_path / "a_obstacles.png"), np.zeros_like(h8))
    cfg = trial_config({"terrain": {"file": str(tmp_path / "a.png"), "z_max": 0.5}}).terrain
    g = generate_terrain(cfg, 0).grid
    assert g.shape == (30, 30) and cfg.size == (3.0, 3.0)
    assert g.heights[0, :3] == pytest.approx([0.0, 0.1, 0.5])


def _bad(tmp_path: Path, name: str, **over) -> str:
    return str(_npz(tmp_path / name, **over))


@pytest.mark.parametrize(
    ("make", "problem"),
    [
        (lambda d: str(d / "none.npz"), "no such file"),
        (lambda d: _bad(d, "a.npz", obstacles=None), "missing key 'obstacles'"),
        (lambda d: _bad(d, "b.npz", resolution=None), "missing key 'resolution'"),
        (lambda d: _bad(d, "c.npz", obstacles=np.zeros((48, 64), np.uint8)), "dtype uint8"),
        (lambda d: _bad(d, "d.npz", heights=np.zeros((48, 64), np.int32)), "heights has dtype"),
        (lambda d: _bad(d, "e.npz", obstacles=np.zeros((40, 64), bool)), "shape"),
        (lambda d: _bad(d, "f.npz", resolution=np.float64(-0.1)), "resolution = -0.1"),
        (lambda d: _bad(d, "g.npz", resolution=np.float64(0.0)), "resolution = 0.0"),
        (lambda d: _bad(d, "h.npz", heights=np.full((48, 64), np.nan)), "NaN"),
        (lambda d: _bad(d, "i.npz", heights=np.full((48, 64), 0.9)), "outside [0, 0.3]"),
        (lambda d: _bad(d, "j.npz", resolution=np.float64(0.02)), "outside [2, 500] m"),
        (
            lambda d: _bad(
                d, "k.npz", heights=np.zeros((10, 6000)), obstacles=np.zeros((10, 6000), bool)
            ),
            "outside [2, 500] m",
        ),
        (lambda d: (d / "l.xyz").write_bytes(b"x") and str(d / "l.xyz"), "unknown format"),
        (lambda d: (d / "m.npz").write_bytes(b"junk") and str(d / "m.npz"), "not a readable"),
        (lambda d: _png_without_mask(d), "no obstacle mask"),
        (lambda d: _rgb_png(d), "grayscale"),
    ],
)
def test_bad_files_name_the_file_and_the_problem(tmp_path, make, problem):
    path = make(tmp_path)
    with pytest.raises(ConfigError) as e:
        trial_config({"terrain": {"file": path}})
    assert path in str(e.value) and problem in str(e.value)


def _png_without_mask(d: Path) -> str:
    cv2.imwrite(str(d / "p.png"), np.zeros((30, 30), np.uint8))
    return str(d / "p.png")


def _rgb_png(d: Path) -> str:
    cv2.imwrite(str(d / "q.png"), np.zeros((30, 30, 3), np.uint8))
    cv2.imwrite(str(d / "q_obstacles.png"), np.zeros((30, 30), np.uint8))
    return str(d / "q.png")


def test_explicit_size_or_fraction_that_contradicts_the_file_is_named(tmp_path):
    path = str(_npz(tmp_path / "yard.npz"))
    with pytest.raises(ConfigError, match=r"size = 15 x 15 m but the file is 6.4 x 4.8 m"):
        trial_config({"terrain": {"file": path, "size": [15, 15]}})
    with pytest.raises(ConfigError, match=r"resolution = 0.05 m but the file's is 0.1 m"):
        trial_config({"terrain": {"file": path, "resolution": 0.05}})
    with pytest.raises(ConfigError, match=r"fraction = 0.3 but 0.\d+ of the file's cells"):
        trial_config({"terrain": {"file": path, "obstacles": {"fraction": 0.3}}})
    # A TerrainConfig built by hand must state the file's size too.
    with pytest.raises(ConfigError, match="leave size unset"):
        generate_terrain(TerrainConfig(file=path, resolution=0.1), 0)
