"""The viewer explains itself and fails cleanly: its layout, keys and colours as written into
a recording, busy ports, SIGTERM, and a live viewer asked for without a display."""

from __future__ import annotations

import itertools
import os
import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import rerun.blueprint as rrb
from numpy.testing import assert_allclose
from rerun.chunk import RrdReader

from testbed.app import recording, viewer
from testbed.app.cli import main
from testbed.app.recording import (
    MAP_KINDS,
    NO_EXCHANGE,
    TrialRecorder,
    colour_keys,
    default_blueprint,
    obstacle_boxes,
    robot_color,
    terrain_mesh,
)
from testbed.app.rrd import read_entity_paths, read_scalar_series
from testbed.core.maps import OBSTACLE_HEIGHT, GridMap

FOURCNET = Path(sys.executable).parent / "fourcnet"
TEAM_PLOTS = ("team energy", "coverage (%)")  # plots of team series only: any colour is apart
NO_DISPLAY = {k: v for k, v in os.environ.items() if k not in viewer.DISPLAY_VARS}


def _views(node) -> list:
    """Return every view under a blueprint container, depth first."""
    if isinstance(node, rrb.Blueprint):
        node = node.root_container
    if isinstance(node, rrb.Container):
        return [v for child in node.contents for v in _views(child)]
    return [node]


def _containers(node) -> list[rrb.Container]:
    if isinstance(node, rrb.Blueprint):
        node = node.root_container
    if not isinstance(node, rrb.Container):
        return []
    return [node, *(c for child in node.contents for c in _containers(child))]


def _hilly(n: int = 30) -> GridMap:
    yy, xx = np.mgrid[0:n, 0:n]
    heights = (0.5 + 0.5 * np.sin(xx / 5.0) * np.cos(yy / 7.0)).astype(np.float32)
    obstacles = np.zeros((n, n), dtype=bool)
    obstacles[4, 3:9] = True
    obstacles[20:23, 15] = True
    return GridMap(heights=heights, obstacles=obstacles, resolution=0.2, origin=(-3.0, 1.0),
                   z_max=1.0)


def _recording(tmp_path: Path) -> Path:
    rrd = tmp_path / "recording.rrd"
    TrialRecorder(rrd, "faults", ["robot0"]).close()
    return rrd


# -- layout, keys and colours -----------------------------------------------------------------


@pytest.mark.parametrize("team", [4, 6])
def test_map_panels_are_short_titled_in_one_row_per_robot(team: int) -> None:
    names = [f"robot{i}" for i in range(team)]
    blueprint = default_blueprint(names)
    rows = [c for c in _containers(blueprint) if c.name in names]
    assert [r.name for r in rows] == names  # every robot's row is named after it, in order
    for row in rows:
        assert [v.name for v in row.contents] == list(MAP_KINDS)  # short titles, no robot
        assert [v.origin for v in row.contents] == [f"/robots/{row.name}/{k}" for k in MAP_KINDS]
    titles = [v.name for v in _views(blueprint)]
    assert max(len(t) for t in titles) <= 12, titles
    team_views = [v for v in _views(blueprint) if v.name == "team energy"]
    assert len(team_views) == 1 and "+ /team/energy_used" in team_views[0].contents


@pytest.mark.parametrize("team", [4, 6])
def test_robots_get_distinct_colours_and_every_series_is_named(tmp_path: Path, team: int) -> None:
    colours = np.array([robot_color(i) for i in range(team)], dtype=float)
    gaps = [np.linalg.norm(a - b) for a, b in itertools.combinations(colours, 2)]
    assert min(gaps) > 80, gaps  # no two robots alike (the nearest tab10 pair is ~95 apart)
    plots = [v for v in _views(default_blueprint(["robot0"])) if v.name in TEAM_PLOTS]
    assert len(plots) == 2 and all(c.startswith("+ /team/") for v in plots for c in v.contents)
    names = [f"robot{i}" for i in range(team)]
    rrd = tmp_path / "recording.rrd"
    TrialRecorder(rrd, "colours", names).close()
    legend = {}
    for chunk in RrdReader(rrd).stream():
        if chunk.is_static and chunk.entity_path.endswith("/energy_used"):
            batch = chunk.to_record_batch()
            legend[chunk.entity_path] = (
                batch.column("SeriesLines:names").to_pylist()[0],
                batch.column("SeriesLines:colors").to_pylist()[0],
            )
    for i, name in enumerate(names):
        label, (rgba,) = legend[f"/robots/{name}/energy_used"]
        assert label == [name]
        assert (rgba >> 8) == int.from_bytes(bytes(robot_color(i)), "big")
    assert legend["/team/energy_used"][0] == ["team energy used"]


def test_terrain_is_drawn_at_its_true_height_and_obstacles_stand_on_it() -> None:
    grid = _hilly()
    vertices, triangles, colours = terrain_mesh(grid)
    assert len(vertices) == grid.heights.size and len(colours) == len(vertices)
    assert_allclose(vertices[:, 2], grid.height_at(vertices[:, :2]), atol=1e-5)
    assert triangles.max() < len(vertices) and len(triangles) == 2 * 29 * 29
    low, high = colours[np.argmin(vertices[:, 2])], colours[np.argmax(vertices[:, 2])]
    assert tuple(low) != tuple(high)  # coloured by height
    small, _, _ = terrain_mesh(grid, max_side=8)
    side = int(np.sqrt(len(small)))
    assert side * side == len(small) and side <= 9  # decimated, last row and column kept
    assert_allclose(small[:, 2], grid.height_at(small[:, :2]), atol=1e-5)
    centers, half = obstacle_boxes(grid)
    bottoms, tops = centers[:, 2] - half[:, 2], centers[:, 2] + half[:, 2]
    assert_allclose(bottoms[0], grid.heights[4, 3:9].min(), atol=1e-5)
    assert_allclose(tops[0], grid.heights[4, 3:9].max() + OBSTACLE_HEIGHT, atol=1e-5)
    assert (bottoms > 0).any()  # on hilly ground no box starts at z = 0


def test_keys_and_the_no_exchange_note_are_in_the_recording(tmp_path: Path) -> None:
    image, at, labels = colour_keys(0.75)
    assert image.shape[2] == 3 and len(at) == len(labels) == 5
    assert "0.75 m" in labels[0]
    assert ((at[:, 1] >= 0) & (at[:, 1] < image.shape[0])).all()
    rrd = tmp_path / "recording.rrd"
    grid = _hilly()
    empty = np.zeros(grid.shape, dtype=np.float32)
    mask = np.zeros(grid.shape, dtype=bool)
    with TrialRecorder(rrd, "keys", ["robot0"]) as rec:
        rec.log_world(grid)
        for tick, trail in enumerate((empty, empty, np.eye(grid.shape[0]))):
            rec.set_time(tick, float(tick))
            rec.log_maps("robot0", observed=empty, observed_mask=mask, trajectories=trail)
    paths = read_entity_paths(rrd)
    assert {"keys/colours", "keys/colours/labels", "keys/panels"} <= paths
    assert {f"robots/robot0/{k}/robot" for k in MAP_KINDS} <= paths
    notes = []  # (tick, what): the note's label, or "clear"
    for chunk in RrdReader(rrd).stream():
        if chunk.entity_path == "/robots/robot0/trajectories/note":
            batch = chunk.to_record_batch()
            ticks = batch.column("tick").to_pylist()
            if "Points2D:labels" in batch.schema.names:
                labels = batch.column("Points2D:labels").to_pylist()
            else:
                assert any(c.startswith("Clear:") for c in batch.schema.names)
                labels = ["clear"] * len(ticks)
            notes.extend(zip(ticks, labels, strict=True))
    assert sorted(notes) == [(0, [NO_EXCHANGE]), (2, "clear")]  # shown until a trail arrives

# -- failing cleanly ----------------------------------------------------------------------------


def _listener() -> socket.socket:
    sock = socket.socket()
    sock.bind((viewer.LOOPBACK, 0))
    sock.listen()
    return sock


def test_a_taken_port_exits_2_with_one_line_naming_it_and_the_fix(tmp_path, capsys) -> None:
    rrd = _recording(tmp_path)
    with _listener() as busy:
        port = busy.getsockname()[1]
        assert main(["view", str(rrd), "--web", "--port", str(port)]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert f"port {port} (web viewer)" in line and "--port N" in line
        free = viewer.free_port(avoid=port)
        assert main(["view", str(rrd), "--web", "--port", str(free), "--grpc-port", str(port)]) == 2
        (line,) = capsys.readouterr().err.strip().splitlines()
        assert f"port {port} (gRPC)" in line and "--grpc-port N" in line
    assert viewer.serve_ports(9090, None) == (9090, 9091)
    web, grpc = viewer.serve_ports(0, None)
    assert web != grpc and viewer.port_free(web) and viewer.port_free(grpc)


def _processes_with(needle: str) -> list[int]:
    """Return the live (not zombie) processes whose command line holds ``needle``."""
    found = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode()
            state = (entry / "stat").read_text().rsplit(")", 1)[1].split()[0]
        except OSError:
            continue
        if needle in cmd and state != "Z":
            found.append(int(entry.name))
    return found


@pytest.mark.skipif(not Path("/proc").is_dir(), reason="reads /proc")
def test_sigterm_stops_the_web_viewer_and_every_process_it_started(tmp_path: Path) -> None:
    rrd = _recording(tmp_path)
    proc = subprocess.Popen(
        [str(FOURCNET), "view", str(rrd), "--web", "--port", "0"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )
    try:
        line = proc.stdout.readline()
        ports = [int(p) for p in re.findall(r"127\.0\.0\.1(?::|%3A)(\d+)", line)]
        assert line.startswith("Serving") and len(ports) == 2, line
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and viewer.port_free(ports[1]):
            time.sleep(0.1)
        assert not viewer.port_free(ports[1])  # the viewer serves the recording
        assert _processes_with(str(rrd))
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=30) == 143
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    deadline = time.monotonic() + 10
    while time.monotonic() < deadline and _processes_with(str(rrd)):
        time.sleep(0.1)
    assert not _processes_with(str(rrd)), "a rerun process outlived fourcnet view"
    assert viewer.port_free(ports[0]) and viewer.port_free(ports[1])
    assert "Traceback" not in proc.stderr.read()


def test_a_live_viewer_without_a_display_falls_back_to_the_file(
    tmp_path, capsys, monkeypatch
) -> None:
    for var in viewer.DISPLAY_VARS:
        monkeypatch.delenv(var, raising=False)
    monkeypatch.setattr(viewer.sys, "platform", "linux")
    spawned = []
    monkeypatch.setattr(recording.rr, "spawn", lambda **kw: spawned.append(kw))
    rrd = tmp_path / "recording.rrd"
    with TrialRecorder(rrd, "headless", ["robot0"], spawn_viewer=True) as rec:
        rec.set_time(0, 0.0)
        rec.log_team(coverage=5.0)
    (line,) = capsys.readouterr().err.strip().splitlines()
    assert "no display" in line and "recording.rrd only" in line
    assert not spawned
    assert_allclose(read_scalar_series(rrd, "team/coverage"), [5.0])
    with TrialRecorder(None, "nothing", ["robot0"], spawn_viewer=True) as rec:
        rec.log_team(coverage=5.0)  # records nothing, fails nothing
    assert "--record true" in capsys.readouterr().err


def test_run_viewer_without_a_display_finishes_the_trial(tmp_path: Path) -> None:
    t0 = time.monotonic()
    done = subprocess.run(
        [str(FOURCNET), "run", "--terrain.size", "6", "6", "--max-time", "3", "--robots", "1",
         "--viewer", "--no-progress", "--out", str(tmp_path)],
        env=NO_DISPLAY, capture_output=True, text=True, timeout=180,
    )
    assert done.returncode == 0, done.stderr
    (summary,) = tmp_path.glob("default/*/summary.json")
    assert (summary.parent / "recording.rrd").is_file()
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and "no display" in lines[0], lines
    assert time.monotonic() - t0 < 90  # no wait on a viewer that never opened
