"""``fourcnet world import``: point clouds, GeoTIFF elevation models and ROS maps become the
worlds a trial runs on; bad files are one-line errors naming the file."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest
import trimesh
from scipy import ndimage

from testbed.app.cli import main
from testbed.app.trial import Trial
from testbed.app.worlds import trial_config
from testbed.core.config import ConfigError
from testbed.world.survey import SurveyOptions, read_site, write_site
from testbed.world.survey.check import check_site
from testbed.world.survey.synthetic import survey_points
from testbed.world.terrain import generate_terrain
from testbed.world.terrain_file import load_terrain_file


def _world(size: float = 10.0, seed: int = 3, world: str = "sparse"):
    cfg = trial_config({"world": world, "terrain": {"size": [size, size]}})
    return generate_terrain(cfg.terrain, seed)


@pytest.fixture(scope="module")
def surveyed(tmp_path_factory):
    """A 10 x 10 m sparse world, its LiDAR-style survey as a PLY, and the points."""
    terrain = _world()
    pts = survey_points(terrain, np.random.default_rng(7))
    path = tmp_path_factory.mktemp("cloud") / "site.ply"
    trimesh.PointCloud(pts).export(path)
    return terrain, path, pts


def _iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / (a | b).sum())


def _rmse_free(terrain, site) -> float:
    free = ~terrain.grid.obstacles & ~site.obstacles
    d = site.heights[free] - terrain.grid.heights[free]
    return float(np.sqrt(np.mean(d**2)))


def test_point_cloud_of_a_world_imports_as_that_world(surveyed):
    terrain, path, _pts = surveyed
    site = read_site(path, SurveyOptions(crop=(0, 0, 10, 10)))
    assert site.heights.shape == terrain.grid.shape and site.resolution == 0.1
    assert _iou(site.obstacles, terrain.grid.obstacles) >= 0.9
    assert _rmse_free(terrain, site) <= 0.05
    assert site.origin[:2] == (0.0, 0.0) and site.heights.min() == 0.0


def test_frame_moves_a_rotated_survey_back_onto_the_site(surveyed, tmp_path):
    terrain, _path, pts = surveyed
    yaw = np.radians(30.0)
    c, s = np.cos(yaw), np.sin(yaw)
    moved = pts.copy()
    moved[:, 0] = 500.0 + c * pts[:, 0] - s * pts[:, 1]  # a UTM-like site frame
    moved[:, 1] = 4000.0 + s * pts[:, 0] + c * pts[:, 1]
    moved[:, 2] += 120.0
    path = tmp_path / "moved.ply"
    trimesh.PointCloud(moved).export(path)
    site = read_site(path, SurveyOptions(crop=(0, 0, 10, 10), frame=(500.0, 4000.0, 30.0)))
    assert _iou(site.obstacles, terrain.grid.obstacles) >= 0.9
    assert _rmse_free(terrain, site) <= 0.05
    x, y, z, got_yaw = site.origin
    assert (x, y) == pytest.approx((500.0, 4000.0)) and got_yaw == pytest.approx(yaw)
    assert z == pytest.approx(120.0, abs=0.05)


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_las_and_laz_surveys_import_like_the_ply(surveyed, tmp_path, suffix):
    laspy = pytest.importorskip("laspy")
    terrain, _ply, pts = surveyed
    las = laspy.create(point_format=3, file_version="1.2")
    las.header.scales = np.array([0.001, 0.001, 0.001])
    las.header.offsets = np.zeros(3)
    # 60 points classed as noise, 0.4 m over a free cell: dropped, or the cell would be taken.
    far = ndimage.distance_transform_edt(~terrain.grid.obstacles)
    r, c = np.unravel_index(int(far.argmax()), far.shape)
    x, y = (c + 0.5) * 0.1, (r + 0.5) * 0.1
    noise = np.column_stack([np.full(60, x), np.full(60, y), np.full(60, 0.4 + pts[:, 2].max())])
    both = np.vstack([pts, noise])
    las.x, las.y, las.z = both[:, 0], both[:, 1], both[:, 2]
    las.classification = np.r_[np.full(len(pts), 2), np.full(60, 7)].astype(np.uint8)
    path = tmp_path / f"site{suffix}"
    las.write(path)
    site = read_site(path, SurveyOptions(crop=(0, 0, 10, 10)))
    assert not site.obstacles[r, c]
    assert _iou(site.obstacles, terrain.grid.obstacles) >= 0.9
    assert _rmse_free(terrain, site) <= 0.05


def test_cloud_as_terrain_file_equals_its_import_and_a_trial_runs_on_it(tmp_path):
    terrain = _world(size=6.0, seed=1)
    pts = survey_points(terrain, np.random.default_rng(0))
    ply = tmp_path / "yard.ply"
    trimesh.PointCloud(pts).export(ply)
    opts = SurveyOptions(crop=(0, 0, 6, 6), z_max=0.35)
    site = read_site(ply, opts)
    check_site(site, robots=1, z_max=0.35)
    npz, preview = write_site(site, tmp_path / "yard.npz")
    assert cv2.imread(str(preview)) is not None
    tf = load_terrain_file(npz, 0.1, 0.35)
    assert np.array_equal(tf.obstacles, site.obstacles)
    np.testing.assert_allclose(tf.heights, site.heights, atol=1e-6)
    cfg = trial_config(
        {
            "terrain": {"file": str(npz), "z_max": 0.35},
            "predictor": "npe",
            "robots": 1,
            "max_time": 3.0,
            "record": False,
        }
    )
    assert cfg.terrain.size == (6.0, 6.0)
    trial = Trial(cfg, out_root=tmp_path / "out")
    assert np.array_equal(trial.terrain.grid.obstacles, site.obstacles)
    summary = trial.run()
    assert summary["sim_time"] > 0 and summary["team_coverage"] > 0


def test_point_cloud_is_read_by_terrain_file_directly(surveyed):
    terrain, path, _pts = surveyed
    tf = load_terrain_file(path, 0.1, 0.5)
    site = read_site(path, SurveyOptions(resolution=0.1, z_max=0.5))
    assert np.array_equal(tf.obstacles, site.obstacles)
    assert tf.resolution == 0.1


# -- GeoTIFF ---------------------------------------------------------------------------------


def _geotiff(path: Path, z: np.ndarray, res: float, west: float, north: float, **extra) -> Path:
    """Write ``z`` (rows south to north) as a GeoTIFF the way GDAL tags one."""
    tifffile = pytest.importorskip("tifffile")
    tags = [
        (33550, "d", 3, (res, res, 0.0), False),
        (33922, "d", 6, (0.0, 0.0, 0.0, west, north, 0.0), False),
    ]
    if "nodata" in extra:
        tags.append((42113, "s", 0, str(extra["nodata"]), False))
    if "model_type" in extra:
        tags.append((34735, "H", 8, (1, 1, 0, 1, 1024, 0, 1, extra["model_type"]), False))
    tifffile.imwrite(path, z[::-1], extratags=tags)
    return path


def test_geotiff_round_trip_cell_by_cell(tmp_path):
    terrain = _world(size=8.0, seed=2)
    h = terrain.grid.heights.astype(np.float32) + 250.0  # metres above sea level
    dem = h.copy()
    dem[3, 4] = dem[40, 50] = -9999.0  # two nodata cells
    path = _geotiff(tmp_path / "dem.tif", dem, 0.1, 350000.0, 5800008.0, nodata=-9999)
    mask = terrain.grid.obstacles
    cv2.imwrite(str(tmp_path / "obst.png"), (mask[::-1] * 255).astype(np.uint8))
    site = read_site(path, SurveyOptions(obstacles=str(tmp_path / "obst.png")))
    assert site.resolution == pytest.approx(0.1) and site.heights.shape == h.shape
    assert site.origin[:3] == pytest.approx((350000.0, 5800000.0, 250.0))
    assert np.array_equal(site.obstacles, mask)  # the terrain has no step or slope
    good = dem != -9999.0
    np.testing.assert_allclose(site.heights[good], h[good] - 250.0, atol=1e-4)
    assert abs(site.heights[3, 4] - (h[3, 4] - 250.0)) < 0.02  # filled from a neighbour
    # A crop in the raster's own coordinates.
    part = read_site(path, SurveyOptions(crop=(350002.0, 5800001.0, 350006.0, 5800004.0)))
    assert part.heights.shape == (30, 40) and part.origin[:2] == pytest.approx((350002, 5800001))


def test_geotiff_surface_model_finds_standing_blocks_by_the_step_rule(tmp_path):
    z = np.zeros((60, 60), np.float32)
    z[:, 30:] += np.linspace(0.0, 0.2, 30)[None, :]  # a gentle ramp stays ground
    z[10:20, 10:25] = 0.5  # a block standing 0.5 m
    z[40:42, 5:50] = 0.3  # a wall
    site = read_site(_geotiff(tmp_path / "dsm.tif", z, 0.1, 0.0, 6.0), SurveyOptions())
    want = np.zeros(z.shape, bool)
    want[10:20, 10:25] = True
    want[40:42, 5:50] = True
    assert np.array_equal(site.obstacles, want)


# -- ROS map_server --------------------------------------------------------------------------


def _nav2_map(folder: Path, occ: np.ndarray, free_thresh: float = 0.25, **keys) -> Path:
    """Write ``occ`` (rows south to north; -1 unknown, 0 free, 100 occupied) as Nav2's
    map_saver writes a trinary map: a P5 PGM and its YAML."""
    pixel = np.full(occ.shape, 205, np.uint8)
    pixel[(occ >= 0) & (occ <= 25)] = 254
    pixel[occ >= 65] = 0
    cv2.imwrite(str(folder / "map.pgm"), pixel[::-1])
    assert (folder / "map.pgm").read_bytes()[:2] == b"P5"
    meta = {
        "image": "map.pgm",
        "mode": "trinary",
        "resolution": 0.05,
        "origin": "[-2.5, -1.25, 0]",
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": free_thresh,
    } | keys
    text = "".join(f"{k}: {v}\n" for k, v in meta.items())
    (folder / "map.yaml").write_text(text)
    return folder / "map.yaml"


def _occupancy(rows: int = 80, cols: int = 120) -> np.ndarray:
    occ = np.zeros((rows, cols), np.int16)
    occ[0, :] = occ[-1, :] = occ[:, 0] = occ[:, -1] = 100
    occ[30:50, 40:44] = 100
    occ[60:70, 90:110] = -1
    return occ


def test_ros_map_round_trip_cell_by_cell(tmp_path):
    occ = _occupancy()
    # Nav2's defaults: unknown pixels (205) shade to occupancy 0.196 < free_thresh 0.25, so
    # map_server loads them as free, and so does the import.
    site = read_site(_nav2_map(tmp_path, occ), SurveyOptions())
    assert site.resolution == 0.05 and site.heights.shape == occ.shape
    assert np.array_equal(site.obstacles, occ == 100)
    assert not site.heights.any()
    assert site.origin == pytest.approx((-2.5, -1.25, 0.0, 0.0))
    # ROS 1's map_saver threshold keeps them unknown: obstacles unless --unknown free.
    path = _nav2_map(tmp_path, occ, free_thresh=0.196)
    assert np.array_equal(read_site(path, SurveyOptions()).obstacles, occ != 0)
    free = read_site(path, SurveyOptions(unknown="free")).obstacles
    assert np.array_equal(free, occ == 100)
    # A crop in the map frame.
    part = read_site(path, SurveyOptions(crop=(-2.0, -1.0, 2.0, 2.0), unknown="free"))
    assert part.heights.shape == (60, 80)
    assert np.array_equal(part.obstacles, occ[5:65, 10:90] == 100)


def test_ros_map_negate_scale_and_raw_modes(tmp_path):
    img = np.array([[0, 60, 128, 200, 255]], np.uint8).repeat(50, 0).repeat(10, 1)
    cv2.imwrite(str(tmp_path / "m.pgm"), img)

    def load(**keys) -> np.ndarray:
        meta = {"image": "m.pgm", "resolution": 0.1, "origin": "[0, 0, 0]",
                "occupied_thresh": 0.65, "free_thresh": 0.25} | keys  # fmt: skip
        (tmp_path / "m.yaml").write_text("".join(f"{k}: {v}\n" for k, v in meta.items()))
        return read_site(tmp_path / "m.yaml", SurveyOptions(unknown="free")).obstacles[0, ::10]

    # occupancy 1 - v/255 = 1.0, 0.76, 0.5, 0.22, 0.0
    assert load().tolist() == [True, True, False, False, False]
    assert load(negate=1).tolist() == [False, False, False, True, True]
    assert load(mode="scale").tolist() == [True, True, False, False, False]
    raw = np.array([[0, 50, 100, 101, 255]], np.uint8).repeat(50, 0).repeat(10, 1)
    cv2.imwrite(str(tmp_path / "m.pgm"), raw)
    assert load(mode="raw").tolist() == [False, False, True, False, False]


def test_ros_map_heights_from_a_dem_beside_it(tmp_path):
    occ = _occupancy()
    yaml_path = _nav2_map(tmp_path, occ)
    z = np.tile(np.linspace(0.0, 0.2, occ.shape[1], dtype=np.float32), (occ.shape[0], 1))
    dem = _geotiff(tmp_path / "dem.tif", z + 10.0, 0.05, -2.5, 2.75)
    site = read_site(yaml_path, SurveyOptions(dem=str(dem)))
    np.testing.assert_allclose(site.heights, z, atol=1e-5)
    assert np.array_equal(site.obstacles, occ == 100)


# -- the command and its errors --------------------------------------------------------------


def test_world_import_command_writes_the_world_and_says_what_it_holds(surveyed, tmp_path, capsys):
    _terrain, path, _pts = surveyed
    out = tmp_path / "w" / "site.npz"
    argv = ["world", "import", str(path), "--out", str(out), "--crop", "0,0,10,10"]
    assert main([*argv, "--z-max", "0.35"]) == 0
    text = capsys.readouterr().out
    assert "10 x 10 m (100 x 100 cells of 0.1 m)" in text
    assert "obstacles" in text and "largest free area" in text
    assert out.is_file() and (tmp_path / "w" / "site_preview.png").is_file()
    with np.load(out) as z:
        assert set(z.files) >= {"heights", "obstacles", "resolution", "origin"}


def _err(capsys, argv: list[str]) -> str:
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "Traceback" not in err
    return err


def _bad_cases(d: Path) -> list[tuple[list[str], str, str]]:
    """Return (argv tail, file named, problem) for every kind of bad input."""
    (d / "empty.ply").write_bytes(
        b"ply\nformat ascii 1.0\nelement vertex 0\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n"
    )
    (d / "junk.ply").write_bytes(b"not a ply at all")
    (d / "junk.las").write_bytes(b"LASF but not really")
    (d / "keys.yaml").write_text("image: map.pgm\nresolution: 0.05\n")
    (d / "noimage.yaml").write_text(
        "image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
        "free_thresh: 0.25\n"
    )
    (d / "mode.yaml").write_text(
        "image: gone.pgm\nresolution: 0.05\norigin: [0, 0, 0]\noccupied_thresh: 0.65\n"
        "free_thresh: 0.25\nmode: fancy\n"
    )
    _geotiff(d / "nodata.tif", np.full((30, 30), -9999.0, np.float32), 0.1, 0, 3, nodata=-9999)
    _geotiff(d / "nan.tif", np.full((30, 30), np.nan, np.float32), 0.1, 0, 3)
    _geotiff(d / "bool.tif", np.zeros((30, 30), bool), 0.1, 0, 3)
    _geotiff(d / "deg.tif", np.zeros((30, 30), np.float32), 1e-5, 8.5, 47.3, model_type=2)
    return [
        ([str(d / "empty.ply")], "empty.ply", "point cloud is empty"),
        ([str(d / "junk.ply")], "junk.ply", "not a readable PLY"),
        ([str(d / "junk.las")], "junk.las", "not a readable LAS"),
        ([str(d / "keys.yaml")], "keys.yaml", "missing key(s) origin, occupied_thresh"),
        ([str(d / "noimage.yaml")], "noimage.yaml", "image 'gone.pgm' does not exist"),
        ([str(d / "mode.yaml")], "mode.yaml", "mode: 'fancy'"),
        ([str(d / "nodata.tif")], "nodata.tif", "every cell is nodata"),
        ([str(d / "nan.tif")], "nan.tif", "every cell is nodata"),
        ([str(d / "bool.tif")], "bool.tif", "dtype bool"),
        ([str(d / "deg.tif")], "deg.tif", "geographic (degree)"),
        ([str(d / "none.ply")], "none.ply", "no such file"),
        ([str(d / "a.xyz")], "a.xyz", "unknown survey format"),
    ]


def test_bad_files_are_one_line_errors_naming_the_file(tmp_path, capsys):
    pytest.importorskip("laspy")
    (tmp_path / "a.xyz").write_text("1 2 3\n")
    for tail, name, problem in _bad_cases(tmp_path):
        err = _err(capsys, ["world", "import", *tail, "--out", str(tmp_path / "o.npz")])
        assert name in err and problem in err, err
    assert not (tmp_path / "o.npz").exists()


def test_sites_that_cannot_hold_the_team_are_refused(surveyed, tmp_path, capsys):
    _terrain, path, _pts = surveyed
    base = ["world", "import", str(path), "--out", str(tmp_path / "o.npz"), "--z-max", "0.35"]
    err = _err(capsys, [*base, "--crop", "0,0,10,10", "--robots", "500"])
    assert "site.ply" in err and "--robots 500 do not fit" in err
    err = _err(capsys, [*base, "--crop", "0,0,10,10", "--resolution", "0.5"])
    assert "cells of 0.5 m cannot resolve" in err
    err = _err(capsys, [*base[:-1], "0.2", "--crop", "0,0,10,10"])
    assert "exceeds z_max 0.2 m; pass --z-max 0.3" in err
    err = _err(capsys, [*base, "--crop", "0,0,1.5,10"])
    assert "x extent 1.5 m is outside [2, 500] m" in err
    err = _err(capsys, [*base, "--crop", "50,50,60,60"])
    assert "no point lies inside --crop 50,50,60,60" in err
    assert not (tmp_path / "o.npz").exists()


def test_a_bad_option_names_the_flag():
    with pytest.raises(ConfigError, match="SurveyOptions.crop = 5,0,1,1: need xmax > xmin"):
        SurveyOptions(crop=(5, 0, 1, 1))
    with pytest.raises(ConfigError, match="SurveyOptions.max_slope"):
        SurveyOptions(max_slope=95.0)


def test_world_help_lists_import_and_its_typed_flags(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["world", "import", "--help"])
    out = capsys.readouterr().out
    assert exit_.value.code == 0
    for flag in ("--out PATH", "--robots INT", "--max-step FLOAT", "--unknown {obstacle,free}"):
        assert flag in out, flag
    assert main(["world", "--help"]) == 0 and "import" in capsys.readouterr().out
    with pytest.raises(SystemExit) as exit_:
        main(["world", "export"])
    assert exit_.value.code == 2 and "invalid choice 'export'" in capsys.readouterr().err
