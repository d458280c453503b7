"""Tests of the rerun trial recorder: what lands in the .rrd, read back with rerun's reader."""

from __future__ import annotations

import io
import threading
from pathlib import Path

import cv2
import numpy as np
import pytest
import rerun as rr
from numpy.testing import assert_allclose, assert_array_equal
from rerun.chunk import RrdReader

from testbed.app.recording import TrialRecorder, encode_png, observed_codes, obstacle_boxes
from testbed.app.rrd import read_entity_paths, read_scalar_series, read_scalar_timeseries
from testbed.app.viewer import find_recording, view, viewer_command, web_viewer_url
from testbed.core.maps import GridMap

ROBOTS = ["robot0", "robot1"]
N = 40  # cells per side of the synthetic map
RES = 0.1  # m per cell


@pytest.fixture(autouse=True)
def strict_rerun():
    """Make rerun raise on bad log calls instead of only warning."""
    before = rr.strict_mode()
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(before)


@pytest.fixture
def grid() -> GridMap:
    rng = np.random.default_rng(0)
    heights = (rng.random((N, N)) * 0.3).astype(np.float32)
    obstacles = np.zeros((N, N), dtype=bool)
    obstacles[5:9, 3:20] = True
    obstacles[30, 30:33] = True
    obstacles[20:25, 35] = True
    return GridMap(heights=heights, obstacles=obstacles, resolution=RES, origin=(-1.0, 2.0))


def record_trial(path: Path, recording_id: str, grid: GridMap, ticks: int = 4) -> dict:
    """Record ``ticks`` control ticks for ROBOTS; return what was logged, per stream."""
    rng = np.random.default_rng(1)
    logged: dict[str, list[float]] = {"coverage": [], "robot1_energy_used": [], "times": []}
    mask = np.zeros((N, N), dtype=bool)
    with TrialRecorder(path, recording_id, ROBOTS) as rec:
        rec.log_world(grid)
        rec.log_event("trial start")
        for tick in range(ticks):
            t = 0.1 * tick
            rec.set_time(tick, t)
            logged["times"].append(t)
            mask[: 5 * (tick + 1)] = True
            for i, name in enumerate(ROBOTS):
                x, y = -0.5 + 0.1 * tick, 2.5 + i
                rec.log_robot(
                    name,
                    pose=(x, y, 0.2, 0.1 * tick),
                    scan_xy=np.column_stack([x + rng.random(50), y + rng.random(50)]),
                    path_xy=np.array([[x, y], [x + 1.0, y], [x + 1.0, y + 1.0]]),
                    goal_xy=(x + 1.0, y + 1.0),
                    trail_xy=np.array([[-0.5, 2.5 + i], [x, y]]),
                )
                rec.log_maps(
                    name,
                    observed=np.where(mask, grid.image(), 0.0),
                    observed_mask=mask,
                    predicted=grid.image(),
                    confidence=np.where(mask, 1.0, 0.4),
                    trajectories=mask & (rng.random((N, N)) > 0.9),
                )
                used = 1.5 * tick + i
                rec.log_scalars(
                    name, energy_used=used, energy_left=100.0 - used, distance=0.1 * tick
                )
                if name == "robot1":
                    logged["robot1_energy_used"].append(used)
            coverage = 100.0 * mask.mean()
            rec.log_team(coverage=coverage)
            logged["coverage"].append(coverage)
    return logged


def test_recording_holds_every_entity_and_scalars_read_back(tmp_path: Path, grid: GridMap) -> None:
    path = tmp_path / "recording.rrd"
    logged = record_trial(path, "study/trial-0/7", grid)
    assert path.is_file()
    paths = read_entity_paths(path)
    expected = {
        "world/terrain",
        "world/obstacles",
        "world/ground_truth",
        "world/robots/robot0/pose",
        "world/robots/robot0/scan",
        "world/robots/robot0/path",
        "world/robots/robot0/goal",
        "world/robots/robot0/trail",
        "robots/robot0/observed",
        "robots/robot0/predicted",
        "robots/robot0/confidence",
        "robots/robot0/trajectories",
        "robots/robot1/energy_used",
        "robots/robot1/energy_left",
        "robots/robot1/distance",
        "team/coverage",
        "events",
    }
    assert expected <= paths, expected - paths
    assert_allclose(read_scalar_series(path, "team/coverage"), logged["coverage"])
    assert_allclose(
        read_scalar_series(path, "robots/robot1/energy_used"), logged["robot1_energy_used"]
    )
    times, values = read_scalar_timeseries(path, "robots/robot1/energy_used", "sim_time")
    assert_allclose(times, logged["times"], atol=1e-9)
    assert_allclose(values, logged["robot1_energy_used"])
    reader = RrdReader(path)
    assert [s.recording_id for s in reader.recordings()] == ["study/trial-0/7"]
    assert len(reader.blueprints()) == 1  # the default layout travels with the file


def test_two_recorders_in_one_process_do_not_cross_talk(tmp_path: Path, grid: GridMap) -> None:
    a_path, b_path = tmp_path / "a" / "recording.rrd", tmp_path / "b" / "recording.rrd"
    a = TrialRecorder(a_path, "study/a/0", ["alpha"])
    b = TrialRecorder(b_path, "study/b/0", ["beta"])
    for tick in range(5):  # interleaved, as two workers would be
        a.set_time(tick, 0.1 * tick)
        b.set_time(tick, 0.1 * tick)
        a.log_team(coverage=float(tick))
        b.log_team(coverage=10.0 + tick)
        a.log_scalars("alpha", energy_used=tick, energy_left=1.0, distance=0.0)
        b.log_scalars("beta", energy_used=-tick, energy_left=2.0, distance=0.0)
    b.log_world(grid)
    a.close()
    b.close()
    assert_allclose(read_scalar_series(a_path, "team/coverage"), np.arange(5.0))
    assert_allclose(read_scalar_series(b_path, "team/coverage"), 10.0 + np.arange(5.0))
    a_paths, b_paths = read_entity_paths(a_path), read_entity_paths(b_path)
    assert "robots/alpha/energy_used" in a_paths and "robots/beta/energy_used" not in a_paths
    assert "robots/beta/energy_used" in b_paths and "robots/alpha/energy_used" not in b_paths
    assert "world/terrain" in b_paths and "world/terrain" not in a_paths
    assert [s.recording_id for s in RrdReader(a_path).recordings()] == ["study/a/0"]
    assert [s.recording_id for s in RrdReader(b_path).recordings()] == ["study/b/0"]


def _image_rows(path: Path, entity: str, component: str) -> list[bytes]:
    """Return the raw image buffers logged at ``entity`` in time order."""
    out = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == "/" + entity and not chunk.is_static:
            batch = chunk.to_record_batch()
            for row in batch.column(component).to_pylist():
                if row is not None:
                    out.append(bytes(row[0]))
    return out


def test_maps_are_flipped_north_up_and_observed_masks_unobserved(tmp_path: Path) -> None:
    path = tmp_path / "recording.rrd"
    observed = np.zeros((4, 3), dtype=np.float32)
    observed[0] = 1.0  # southern row: obstacles
    mask = np.zeros((4, 3), dtype=bool)
    mask[:2] = True  # southern half observed
    with TrialRecorder(path, "flip", ["r"]) as rec:
        rec.set_time(0, 0.0)
        rec.log_maps("r", observed=observed, observed_mask=mask, predicted=observed)
    (raw,) = _image_rows(path, "robots/r/observed", "Image:buffer")
    image = np.frombuffer(raw, dtype=np.uint8).reshape(4, 3)
    assert_array_equal(image[-1], 255)  # south is the bottom row in the viewer
    assert_array_equal(image[-2], 40)  # observed flat ground stays visible grey
    assert_array_equal(image[:2], 0)  # unobserved is black
    assert_array_equal(image, np.flipud(observed_codes(observed, mask)))
    from PIL import Image as pil  # Pillow: a dependency of matplotlib and rerun-sdk

    (png,) = _image_rows(path, "robots/r/predicted", "EncodedImage:blob")
    decoded = np.asarray(pil.open(io.BytesIO(png)))
    assert_array_equal(decoded, np.flipud(np.round(observed * 255).astype(np.uint8)))


def test_encode_png_is_lossless() -> None:
    rng = np.random.default_rng(2)
    yy, xx = np.mgrid[0:23, 0:31]
    for image in (
        rng.integers(0, 256, (23, 31), dtype=np.uint8),
        ((xx * 7 + yy * 3) % 256).astype(np.uint8),
        np.zeros((1, 5), dtype=np.uint8),
    ):
        png = encode_png(image)
        assert png[:8] == b"\x89PNG\r\n\x1a\n"
        assert_array_equal(cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_UNCHANGED), image)


def test_obstacle_boxes_cover_exactly_the_obstacle_cells(grid: GridMap) -> None:
    centers, half = obstacle_boxes(grid)
    covered = np.zeros(grid.shape, dtype=bool)
    for (cx, cy, _), (hx, hy, _) in zip(centers, half, strict=True):
        lo = grid.world_to_cell(np.array([cx - hx, cy - hy]) + RES / 2)
        hi = grid.world_to_cell(np.array([cx + hx, cy + hy]) - RES / 2)
        assert not covered[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1].any()  # boxes never overlap
        covered[lo[0] : hi[0] + 1, lo[1] : hi[1] + 1] = True
    assert_array_equal(covered, grid.obstacles)
    assert len(centers) < grid.obstacles.sum()  # runs merge cells


def test_detail_period_throttles_scans_and_holds_back_lines_without_losing_them(
    tmp_path: Path,
) -> None:
    path = tmp_path / "recording.rrd"
    plan = np.array([[0.0, 0.0], [1.0, 0.0]])
    with TrialRecorder(path, "throttle", ["moving", "still"], detail_period=0.5) as rec:
        for tick in range(10):  # 1 s at 10 Hz
            rec.set_time(tick, 0.1 * tick)
            scan = np.ones((3, 2))
            rec.log_robot("moving", pose=(0, 0, 0, 0), scan_xy=scan, path_xy=plan + tick)
            rec.log_robot("still", pose=(0, 0, 0, 0), path_xy=plan, goal_xy=(1.0, 0.0))
    rows: dict[str, int] = {}
    last_path = None
    for chunk in RrdReader(path).stream():
        if not chunk.is_static:
            rows[chunk.entity_path] = rows.get(chunk.entity_path, 0) + chunk.num_rows
            if chunk.entity_path == "/world/robots/moving/path":
                strips = chunk.to_record_batch().column("LineStrips3D:strips").to_pylist()
                last_path = np.array(strips[-1][0])
    assert rows["/world/robots/moving/pose"] == 10
    assert rows["/world/robots/moving/scan"] == 2  # t = 0.0 and 0.5 s
    assert rows["/world/robots/moving/path"] == 3  # t = 0.0, 0.5 s and the newest at close
    assert_allclose(last_path[:, :2], plan + 9)
    assert rows["/world/robots/still/path"] == 1
    assert rows["/world/robots/still/goal"] == 1


def test_time_set_in_one_thread_stamps_logs_from_another(tmp_path: Path) -> None:
    path = tmp_path / "recording.rrd"
    with TrialRecorder(path, "threads", ["r"]) as rec:
        for tick in (3, 4):
            rec.set_time(tick, 0.1 * tick)
            worker = threading.Thread(target=rec.log_team, kwargs={"coverage": 10.0 * tick})
            worker.start()
            worker.join()
    ticks, values = read_scalar_timeseries(path, "team/coverage")
    assert_array_equal(ticks, [3, 4])
    assert_allclose(values, [30.0, 40.0])


def test_close_is_idempotent_and_logging_after_close_fails(tmp_path: Path) -> None:
    rec = TrialRecorder(tmp_path / "recording.rrd", "close", ["r"])
    rec.log_event("hello", level="warn")
    rec.close()
    rec.close()
    with pytest.raises(RuntimeError, match="closed"):
        rec.log_team(coverage=1.0)
    with pytest.raises(ValueError, match="path"):
        TrialRecorder(None, "nowhere", ["r"])
    with TrialRecorder(tmp_path / "other.rrd", "ghost", ["r"]) as other:
        with pytest.raises(KeyError, match="ghost"):
            other.log_scalars("ghost", energy_used=0.0, energy_left=0.0, distance=0.0)


def test_view_without_recording_names_the_path_and_the_fix(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert view(tmp_path) != 0
    err = capsys.readouterr().err
    assert str(tmp_path / "recording.rrd") in err
    assert "rerun the trial" in err
    assert view(tmp_path / "missing.rrd", web=True) != 0
    assert str(tmp_path / "missing.rrd") in capsys.readouterr().err


def test_viewer_finds_run_folder_recording_and_builds_commands(tmp_path: Path) -> None:
    rrd = tmp_path / "recording.rrd"
    TrialRecorder(rrd, "find", ["r"]).close()
    assert find_recording(tmp_path) == rrd
    assert find_recording(rrd) == rrd
    native = viewer_command(rrd)
    assert native[-1] == str(rrd) and "--web-viewer" not in native
    web = viewer_command(rrd, web=True, port=9191)
    assert web[web.index("--bind") + 1] == "127.0.0.1"
    assert web[web.index("--web-viewer-port") + 1] == "9191"
    assert web_viewer_url(9191).startswith("http://127.0.0.1:9191/?url=rerun%2Bhttp")
