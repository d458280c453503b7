"""Rerun logging of one trial: world, robots, per-robot maps, scalars and events.

The recorder only observes: nothing it does feeds back into the simulation. It writes one
``.rrd`` file per trial (and/or streams to a viewer) through a dedicated
``rr.RecordingStream``, never rerun's global stream, so parallel trials in one process never
share a recording.

Entity layout (world frame metres, DESIGN.md's map contract):

- ``world/terrain``: terrain heights as a ``GridMap`` (colormapped image placed in the world
  plane z = 0, lower-left corner at the grid origin); ``world/obstacles``: obstacle cells as
  boxes; ``world/ground_truth``: the map image as a 2-D image (north up).
- ``world/robots/<name>/{pose,scan,path,goal,trail}``: pose transform with a box and heading
  arrow, LiDAR hits, planned path, frontier goal, driven trajectory.
- ``robots/<name>/{observed,predicted,confidence,trajectories}``: 2-D map images in cell
  coordinates, flipped so north is up; ``robots/<name>/{energy_used,energy_left,distance}``.
- ``team/{coverage,sweep_limit,efficiency,overlap}`` (percent), ``team/energy_used`` (Eq. 1
  units) and ``events`` (text log).

Timelines: ``tick`` (control ticks, sequence) and ``sim_time`` (simulated seconds, duration).
"""

from __future__ import annotations

import os
import sys
import threading
import time
import warnings
from datetime import timedelta
from pathlib import Path
from types import TracebackType

import cv2
import numpy as np

# rerun's file sink and stream log their own write errors on stderr; a trial reports a failed
# recording as one line (`OutputFull` naming recording.rrd), so those logs are off unless
# RUST_LOG says.
os.environ.setdefault("RUST_LOG", "warn,re_log_encoding=off,re_sdk::recording_stream=off")

import rerun as rr  # noqa: E402 - after its log filter
import rerun.blueprint as rrb  # noqa: E402

from testbed.app.viewer import DISPLAY_VARS, has_display
from testbed.core.maps import OBSTACLE_HEIGHT, TERRAIN_SCALE, GridMap
from testbed.core.runio import OutputFull

DEFAULT_VIEWER_PORT = 9876  # gRPC port of a viewer spawned by the recorder
JACKAL_HALF_SIZE = (0.254, 0.215, 0.125)  # m, half of the Jackal's 508 x 430 x 250 mm body
HEADING_ARROW = 0.45  # m, length of the heading arrow drawn from the robot centre
MAX_SCAN_POINTS = 180  # LiDAR hits kept per logged scan (even stride); bounds file size
MAX_LINE_POINTS = 1000  # vertices kept per logged path / trail (even stride, last kept)
LINE_LIFT = 0.05  # m, paths and trails are drawn this far above the terrain
LINE_RADII = {"path": 0.03, "trail": 0.015}  # m, drawn line half-widths
OBSERVED_FLOOR = 40  # uint8 code of an observed cell of value 0; code 0 = unobserved
MAP_KINDS = ("observed", "predicted", "confidence", "trajectories")
SCALAR_KINDS = ("energy_used", "energy_left", "distance")
MAP_TITLES = {  # panel titles, short enough for a quarter of the maps column
    "observed": "observed",
    "predicted": "predicted",
    "confidence": "confidence",
    "trajectories": "trajectories",
}
ROBOT_COLORS = (  # RGB per robot index, cycled: matplotlib's tab10, ten distinct hues
    (31, 119, 180),
    (255, 127, 14),
    (44, 160, 44),
    (214, 39, 40),
    (148, 103, 189),
    (140, 86, 75),
    (227, 119, 194),
    (127, 127, 127),
    (188, 189, 34),
    (23, 190, 207),
)
TEAM_COLOR = (150, 150, 150)  # the team's series: neutral, seen on dark and light themes
TEAM_SERIES = {  # team/<name>: (legend name, colour)
    "coverage": ("team coverage", TEAM_COLOR),
    "sweep_limit": ("sweep limit", (180, 130, 255)),
    "efficiency": ("efficiency", (255, 200, 60)),
    "overlap": ("overlap", (90, 200, 220)),
    "energy_used": ("team energy used", TEAM_COLOR),
}
PANEL_KEY = """\
**world**: terrain at its true height (colour = height, see *colour keys*), obstacles
(grey), each robot's body, LiDAR hits, planned path (thick), goal (ball), driven trail (thin).

**maps**: one row per robot (its name and colour above), north up. **observed**: what its
LiDAR has seen (black = not yet seen, greys = ground, darker is lower, white = obstacle).
**predicted**: the predictor's whole map (same greys). **confidence**: black = unsure,
white = certain. **trajectories**: teammates' trails received over the radio (white);
"no exchange yet" until one arrives (with a short radio range a trial may have none).

**plots**: energy used and left (Eq. 1 units) and distance (m) per robot; team energy used;
team coverage, sweep limit, efficiency and overlap (%). Time: simulated seconds.
"""
MAX_MESH_SIDE = 100  # terrain mesh vertices per side at most: 15 m at 0.1 m is within 1 cm
LABEL_COLOR = (235, 235, 235)  # text drawn over the maps
NO_EXCHANGE = "no exchange yet"  # drawn on a trajectories map until a teammate's trail arrives
PNG_KINDS = ("predicted", "confidence")  # maps stored PNG-compressed (lossless) in the .rrd
# Rerun compresses chunk by chunk and pays ~1 KB per chunk, so few big chunks make small files
# (a 300 s trial at rerun's default 0.2 s wall-clock flush was 3x larger). A live viewer gets
# a 1 s flush so it lags the simulation by about a second at most.
FILE_BATCHER = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=10), flush_num_bytes=4 << 20)
LIVE_BATCHER = rr.ChunkBatcherConfig(flush_tick=timedelta(seconds=1), flush_num_bytes=4 << 20)


FLUSH_TIMEOUT_S = 60.0
"""Seconds `TrialRecorder.close` waits for rerun to write out what was logged."""
FULL_FLUSH_TIMEOUT_S = 1.0
"""Seconds it waits when the recording's file system is already full."""


def _device_full(folder: Path) -> bool:
    """Return True when the file system of ``folder`` has no free block left."""
    try:
        return os.statvfs(folder).f_bavail == 0
    except OSError:
        return False


def robot_color(index: int) -> tuple[int, int, int]:
    """Return the RGB colour (0-255) used for robot number ``index`` in every view."""
    return ROBOT_COLORS[index % len(ROBOT_COLORS)]


def to_u8(image: np.ndarray, levels: int = 256) -> np.ndarray:
    """Return a ``[0, 1]`` float image as uint8 ``255 * v``, clipped, on ``levels`` even steps.

    ``levels=256`` is plain 8-bit rounding; fewer levels band smooth maps but PNG-compress
    them several times smaller.
    """
    v = np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0)
    if levels < 256:
        v = np.round(v * (levels - 1)) / (levels - 1)
    return np.round(v * 255).astype(np.uint8)


def north_up(image: np.ndarray) -> np.ndarray:
    """Return a grid-indexed image (row 0 = south) flipped so row 0 is north, as viewers draw."""
    return np.ascontiguousarray(np.flipud(image))


def observed_codes(observed: np.ndarray, observed_mask: np.ndarray) -> np.ndarray:
    """Return the uint8 observed-map image: 0 where unobserved, else ``40 + 215 * value``.

    The floor of 40 keeps observed flat ground (value 0) visibly grey instead of as black as
    the unobserved cells; obstacles (value 1) stay white.
    """
    span = 255 - OBSERVED_FLOOR
    value = np.clip(np.asarray(observed, dtype=np.float32), 0.0, 1.0)
    codes = np.round(OBSERVED_FLOOR + span * value).astype(np.uint8)
    codes[~np.asarray(observed_mask, dtype=bool)] = 0
    return codes


def encode_png(image: np.ndarray) -> bytes:
    """Return a uint8 grayscale ``[H, W]`` image as lossless PNG bytes (OpenCV's encoder)."""
    img = np.ascontiguousarray(image, dtype=np.uint8)
    if img.ndim != 2:
        raise ValueError(f"encode_png wants a 2-D uint8 image, got shape {img.shape}")
    ok, buf = cv2.imencode(".png", img, [cv2.IMWRITE_PNG_COMPRESSION, 6])
    if not ok:
        raise RuntimeError("OpenCV failed to encode a PNG")
    return buf.tobytes()


def viridis(values: np.ndarray) -> np.ndarray:
    """Return ``[..., 3]`` uint8 RGB viridis colours of ``[0, 1]`` values (OpenCV's table)."""
    v = to_u8(values)
    bgr = cv2.applyColorMap(v.reshape(-1, 1), cv2.COLORMAP_VIRIDIS).reshape(-1, 3)
    return bgr[:, ::-1].reshape(*v.shape, 3)


def _mesh_axis(n: int, max_side: int) -> np.ndarray:
    """Return vertex indices along one axis of ``n`` cells: an even stride, the last kept."""
    step = max(1, int(np.ceil(n / max_side)))
    idx = np.arange(0, n, step)
    return idx if idx[-1] == n - 1 else np.append(idx, n - 1)


def terrain_mesh(
    grid: GridMap, max_side: int = MAX_MESH_SIDE
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return ``(vertices [N, 3] m, triangles [M, 3], colours [N, 3] uint8)`` of the terrain.

    Vertices sit at cell centres at their true height (MuJoCo's heightfield: each square
    split along its (row, col) -> (row + 1, col + 1) diagonal), at most ``max_side`` per side
    (an even stride of cells, the last row and column kept); colours are viridis of
    ``z / z_max``.
    """
    heights = np.asarray(grid.heights, dtype=np.float32)
    rows, cols = heights.shape
    ri, ci = _mesh_axis(rows, max_side), _mesh_axis(cols, max_side)
    z = heights[np.ix_(ri, ci)]
    res = grid.resolution
    yy, xx = np.meshgrid(
        grid.origin[1] + (ri + 0.5) * res, grid.origin[0] + (ci + 0.5) * res, indexing="ij"
    )
    vertices = np.stack([xx, yy, z], axis=-1).reshape(-1, 3).astype(np.float32)
    h, w = z.shape
    if h < 2 or w < 2:
        triangles = np.zeros((0, 3), dtype=np.uint32)
    else:
        v = np.arange(h * w, dtype=np.uint32).reshape(h, w)
        a, b, c, d = v[:-1, :-1], v[:-1, 1:], v[1:, :-1], v[1:, 1:]  # (r, c) ... (r+1, c+1)
        triangles = np.concatenate(
            [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([a, d, c], -1).reshape(-1, 3)]
        )
    colors = viridis(z.reshape(-1) / grid.z_max)
    return vertices, triangles, colors


def obstacle_boxes(grid: GridMap) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(centers, half_sizes)`` in metres of boxes covering the obstacle cells.

    Each box is one horizontal run of obstacle cells within a row, so a map needs far fewer
    boxes than it has obstacle cells. It stands on the terrain as the obstacle does: from the
    lowest ground under the run to the obstacle height above the highest.
    """
    occ = np.asarray(grid.obstacles, dtype=bool)
    padded = np.pad(occ, ((0, 0), (1, 1))).astype(np.int8)
    edges = np.diff(padded, axis=1)
    rows, starts = np.nonzero(edges == 1)
    _, stops = np.nonzero(edges == -1)  # same row-major order as the starts
    res = grid.resolution
    cx = grid.origin[0] + (starts + stops) * 0.5 * res
    cy = grid.origin[1] + (rows + 0.5) * res
    if len(rows):
        flat = np.append(np.asarray(grid.heights, dtype=np.float32).reshape(-1), 0.0)
        width = occ.shape[1]
        bounds = np.stack([rows * width + starts, rows * width + stops], -1).reshape(-1)
        low = np.minimum.reduceat(flat, bounds)[::2]
        high = np.maximum.reduceat(flat, bounds)[::2] + OBSTACLE_HEIGHT
    else:
        low = high = np.zeros(0, dtype=np.float32)
    centers = np.stack([cx, cy, (low + high) / 2], axis=-1)
    half = np.stack(
        [(stops - starts) * 0.5 * res, np.full_like(cx, res / 2), (high - low) / 2], axis=-1
    )
    return centers.astype(np.float32), half.astype(np.float32)


KEY_WIDTH = 160  # px, colour-key bars
KEY_LABELS = 160  # px, the column left of the bars their labels are centred in
KEY_BAR = 12  # px, bar height
KEY_STEP = 24  # px, from one bar to the next


def colour_keys(z_max: float) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Return ``(image [H, W, 3] uint8, label positions [K, 2] px, labels)``: one bar per
    colour scale of the views, each labelled on its left.

    The bars use the logged codes: viridis terrain height (3-D world), `observed_codes`
    (black = unobserved), predicted map values (ground ``TERRAIN_SCALE * z / z_max``,
    obstacles 1), confidence, and received trajectories.
    """
    t = np.linspace(0.0, 1.0, KEY_WIDTH, dtype=np.float32)
    ground = t * TERRAIN_SCALE
    observed = observed_codes(np.where(t > 0.85, 1.0, ground), t >= 0.15)
    predicted = to_u8(np.where(t > 0.85, 1.0, ground))
    bars = [
        (f"terrain 0 - {z_max:g} m", viridis(t)),
        ("observed", observed),
        ("predicted", predicted),
        ("confidence 0 - 1", to_u8(t)),
        ("trajectories", np.where(t > 0.5, 255, 0).astype(np.uint8)),
    ]
    image = np.zeros((KEY_STEP * len(bars), KEY_LABELS + KEY_WIDTH, 3), dtype=np.uint8)
    at, labels = [], []
    for i, (label, row) in enumerate(bars):
        top = KEY_STEP * i + (KEY_STEP - KEY_BAR) // 2
        rgb = row if row.ndim == 2 else np.repeat(row[:, None], 3, axis=1)
        image[top : top + KEY_BAR, KEY_LABELS:] = rgb[None]
        at.append((KEY_LABELS / 2, top + KEY_BAR / 2))
        labels.append(label)
    return image, np.asarray(at, dtype=np.float32), labels


def decimate(points: np.ndarray, max_points: int, *, keep_last: bool = False) -> np.ndarray:
    """Return at most ``max_points`` rows of ``points`` at an even stride (optionally the last)."""
    n = len(points)
    if n <= max_points:
        return points
    step = int(np.ceil(n / max_points))
    out = points[::step]
    if keep_last and (n - 1) % step:
        out = np.concatenate([out[: max_points - 1], points[-1:]])
    return out


def robot_rows(robot_names: list[str]) -> rrb.Vertical:
    """Return the maps column: one row per robot, a container named after the robot, holding
    its observed, predicted, confidence and trajectories panels (titled by kind only)."""
    return rrb.Vertical(
        *[
            rrb.Horizontal(
                *[
                    rrb.Spatial2DView(
                        name=MAP_TITLES[k], origin=f"/robots/{n}/{k}", background=(0, 0, 0)
                    )
                    for k in MAP_KINDS
                ],
                name=n,
            )
            for n in robot_names
        ],
        name="maps",
    )


def default_blueprint(robot_names: list[str]) -> rrb.Blueprint:
    """Return the layout sent with every recording.

    Left: the 3-D world view beside the ground truth and the colour keys, over energy,
    distance, coverage and team-energy plots, over the events log and the panel key.
    Right: one row per robot (`robot_rows`).
    """
    world = rrb.Spatial3DView(
        name="world",
        origin="/world",
        contents=["+ /world/**", "- /world/ground_truth"],
    )
    truth = rrb.Spatial2DView(name="ground truth", origin="/world/ground_truth")
    keys = rrb.Spatial2DView(name="colour keys", origin="/keys/colours", background=(0, 0, 0))

    def series(name: str, kind: str) -> rrb.TimeSeriesView:
        return rrb.TimeSeriesView(
            name=name,
            origin="/",
            contents=[f"+ /robots/{n}/{kind}" for n in robot_names],
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
        )

    plots = rrb.Horizontal(
        rrb.Tabs(
            series("energy used", "energy_used"),
            series("energy left", "energy_left"),
            series("distance (m)", "distance"),
        ),
        rrb.TimeSeriesView(
            name="team energy",
            origin="/team",
            contents=["+ /team/energy_used"],
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
        ),
        rrb.TimeSeriesView(
            name="coverage (%)",
            origin="/team",
            contents=[f"+ /team/{k}" for k in ("coverage", "sweep_limit", "efficiency", "overlap")],
            plot_legend=rrb.PlotLegend(corner="LeftTop"),
        ),
    )
    left = rrb.Vertical(
        rrb.Horizontal(world, rrb.Vertical(truth, keys, row_shares=[3, 2]), column_shares=[2, 1]),
        plots,
        rrb.Horizontal(
            rrb.TextLogView(name="events", origin="/events"),
            rrb.TextDocumentView(name="key", origin="/keys/panels"),
        ),
        row_shares=[5, 3, 1.5],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, robot_rows(robot_names), column_shares=[1, 1]),
        rrb.TimePanel(timeline="sim_time", state="collapsed"),
        collapse_panels=True,
    )


def _rerun_executable() -> str | None:
    """Return the path of the ``rerun`` binary shipped in the rerun-sdk wheel, if present."""
    try:
        import rerun_cli
    except ImportError:
        return None
    exe = Path(rerun_cli.__file__).parent / "rerun"
    return str(exe) if exe.exists() else None


class TrialRecorder:
    """Writes one trial's rerun recording (.rrd) and/or streams it to a viewer.

    path: the ``.rrd`` file to write (parents are created), or None for viewer-only.
    recording_id: unique per trial, e.g. ``f"{study}/{trial_id}/{seed}"``.
    robot_names: every robot, in team order (fixes colours and the blueprint's map grid).
    spawn_viewer: also spawn a native viewer and stream to it (file and viewer at once).
    Without a display (`testbed.app.viewer.has_display`) it says so in one stderr line and
    writes the file only (or, without a path, logs nothing).
    connect_url: also stream to a running viewer at this gRPC url
    (``rerun+http://127.0.0.1:9876/proxy``).
    map_levels: grey levels (2-256) kept in logged predicted and confidence images; 256 is
    lossless 8-bit. These two maps dominate a recording's size (about 10 + 5 KB per robot per
    prediction at 150 x 150, PNG); 32 levels roughly halves that, 16 cuts it about 2.5x.
    detail_period: sim seconds between logged scans, and between logged paths, trails and
    goals, of one robot; 0 logs every call. Poses are logged on every call. A scan in between
    is dropped; a newer path / trail / goal is held and drawn once the period has passed (by
    a later call or `close`), so passing them every tick is cheap and nothing is lost.
    Unchanged paths, goals and maps are not logged again.

    Time is set with `set_time` and stamped on every later log call, from any thread.
    """

    def __init__(
        self,
        path: Path | None,
        recording_id: str,
        robot_names: list[str],
        *,
        application_id: str = "fourcnet",
        spawn_viewer: bool = False,
        connect_url: str | None = None,
        map_levels: int = 256,
        detail_period: float = 1.0,
    ) -> None:
        if not 2 <= map_levels <= 256:
            raise ValueError(f"TrialRecorder.map_levels must be in [2, 256], got {map_levels}")
        if path is None and not spawn_viewer and connect_url is None:
            raise ValueError(
                "TrialRecorder needs somewhere to write: pass a path (.rrd), spawn_viewer=True "
                "or connect_url"
            )
        self.path = None if path is None else Path(path)
        self.recording_id = recording_id
        self.robot_names = list(robot_names)
        self._colors = {n: robot_color(i) for i, n in enumerate(self.robot_names)}
        self._grid: GridMap | None = None
        self._tick: int | None = None
        self._sim_time: float | None = None
        self._last: dict[tuple[str, str], np.ndarray] = {}  # (robot, kind) -> last logged
        self._last_detail: dict[tuple[str, str], float] = {}  # (robot, kind) -> sim_time s
        self._pending: dict[tuple[str, str], np.ndarray] = {}  # drawn once the period passes
        self._pose_z: dict[str, float] = {}  # m, last pose height per robot
        self._body_logged: set[str] = set()
        self._labelled: set[str] = set()  # robots whose map panels carry their name
        self._received: dict[str, bool] = {}  # robot -> its trajectories map shows a trail
        self._lock = threading.Lock()
        self._closed = False
        self.map_levels = int(map_levels)
        self.detail_period = float(detail_period)

        if spawn_viewer and not has_display():
            keep = (
                f"writing {self.path.name} only; open it afterwards with `fourcnet view RUN --web`"
                if self.path is not None
                else "nothing is recorded (add --record true to keep recording.rrd)"
            )
            print(
                f"fourcnet: no display for the live viewer ({', '.join(DISPLAY_VARS)} unset); "
                f"{keep}",
                file=sys.stderr,
            )
            spawn_viewer = False
        live = spawn_viewer or connect_url is not None
        self._rec = rr.RecordingStream(
            application_id,
            recording_id=recording_id,
            batcher_config=LIVE_BATCHER if live else FILE_BATCHER,
        )
        self._enabled = live or self.path is not None  # False: every log call is a no-op
        if not self._enabled:
            return
        sinks: list[rr.FileSink | rr.GrpcSink] = []
        if self.path is not None:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            sinks.append(rr.FileSink(self.path))
        urls: list[str] = []
        if spawn_viewer:
            rr.spawn(
                port=DEFAULT_VIEWER_PORT,
                connect=False,
                hide_welcome_screen=True,
                executable_path=_rerun_executable(),
                recording=self._rec,  # without it rerun checks the (absent) global stream
            )
            urls.append(f"rerun+http://127.0.0.1:{DEFAULT_VIEWER_PORT}/proxy")
        if connect_url is not None and connect_url not in urls:
            urls.append(connect_url)
        sinks.extend(rr.GrpcSink(u) for u in urls)
        blueprint = default_blueprint(self.robot_names)
        self._rec.set_sinks(*sinks)
        # One blueprint store, made active so the layout wins over a viewer's remembered one.
        self._rec.send_blueprint(blueprint, make_active=True, make_default=True)
        self._rec.send_recording_name(recording_id)
        self._log_static_styles()

    # -- lifecycle -------------------------------------------------------------------------

    def __enter__(self) -> TrialRecorder:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    def close(self) -> None:
        """Flush everything logged and close the file (footer written) and viewer links.

        A viewer that cannot be reached only warns: logging must never fail a trial.
        """
        with self._lock:
            if self._closed:
                return
            for name in self.robot_names:  # held-back paths / trails / goals go out last
                self._flush_pending(name, force=True)
            self._closed = True
        if not self._enabled:
            return
        full = self._full()
        try:
            # Bounded: a sink that failed (a full disk) must not block the trial; on a disk
            # that is already full the file cannot be finished, so waiting is pointless.
            # rerun's own timeout is not always kept while its writer is blocked on a full
            # device, so the flush runs in a thread this one stops waiting for.
            timeout = FULL_FLUSH_TIMEOUT_S if full else FLUSH_TIMEOUT_S
            flushed = self._bounded(lambda: self._rec.flush(timeout_sec=timeout), timeout)
        except RuntimeError as err:  # rerun raises when a gRPC sink never connected
            flushed = True
            if not self._full():
                where = f"; {self.path} is still written" if self.path is not None else ""
                warnings.warn(
                    f"rerun viewer link of {self.recording_id!r} failed: {err}{where}",
                    RuntimeWarning,
                    stacklevel=2,
                )
        if full or self._full():  # the file sink failed on a full disk: the file is cut short
            self._abandon()
            raise OutputFull(
                f"{self.path}: no space left on the device (ENOSPC); free some space or "
                "pick another output folder (--out), then rerun"
            )
        if not flushed:
            warnings.warn(
                f"rerun did not flush {self.recording_id!r} within {FLUSH_TIMEOUT_S:g} s; "
                "the recording may be incomplete",
                RuntimeWarning,
                stacklevel=2,
            )
            self._abandon()
            return
        self._rec.disconnect()

    def _full(self) -> bool:
        """Return True when the recording's file system has no free block left."""
        return self.path is not None and _device_full(self.path.parent)

    def _bounded(self, call, timeout: float) -> bool:
        """Run ``call`` in a daemon thread; return True when it finished within ``timeout``
        s, or False when it did not, or when the recording's file system has been full for
        `FULL_FLUSH_TIMEOUT_S` while waiting. Its exception is raised here."""
        done, failed = threading.Event(), []

        def run() -> None:
            try:
                call()
            except BaseException as err:  # handed to the waiting thread
                failed.append(err)
            finally:
                done.set()

        threading.Thread(target=run, name="rerun-wait", daemon=True).start()
        start = time.monotonic()
        full_since = None
        while not done.wait(0.05):
            now = time.monotonic()
            if full_since is None and self._full():
                full_since = now
            if now - start > timeout or (
                full_since is not None and now - full_since > FULL_FLUSH_TIMEOUT_S
            ):
                return False
        if failed:
            raise failed[0]
        return True

    def _abandon(self) -> None:
        """Disconnect a recording whose sink is blocked (a full disk), waiting at most
        `FULL_FLUSH_TIMEOUT_S`: rerun's writer can stay blocked on the full device, and then
        disconnecting (and rerun's own flush at exit) would wait for it for ever. When it
        does not return in time, rerun's exit-time flush is dropped so the process can end."""
        if not self._bounded(self._rec.disconnect, FULL_FLUSH_TIMEOUT_S):
            rr.unregister_shutdown()

    # -- time ------------------------------------------------------------------------------

    def set_time(self, tick: int, sim_time: float) -> None:
        """Set the time of later logs: ``tick`` (control tick) and ``sim_time`` (seconds)."""
        self._tick = int(tick)
        self._sim_time = float(sim_time)

    def _log(self, entity: str, *archetypes: rr.AsComponents, static: bool = False) -> None:
        if self._closed:
            raise RuntimeError(
                f"TrialRecorder {self.recording_id!r} is closed; cannot log {entity}"
            )
        if not self._enabled:
            return
        if not static and self._tick is not None:
            # Timeline state is thread-local in rerun: stamp it here so any thread may log.
            self._rec.set_time("tick", sequence=self._tick)
            self._rec.set_time("sim_time", duration=self._sim_time)
        self._rec.log(entity, *archetypes, static=static)

    # -- world -----------------------------------------------------------------------------

    def log_world(self, grid: GridMap) -> None:
        """Log the static world: terrain, obstacles, the ground-truth map image and the keys.

        ``world/terrain`` is a `terrain_mesh` at the true heights (viridis of ``z / z_max``);
        obstacles stand on it. ``keys/colours`` is the `colour_keys` image with its labels.
        """
        self._grid = grid
        self._log("world", rr.ViewCoordinates.RIGHT_HAND_Z_UP, static=True)
        vertices, triangles, colors = terrain_mesh(grid)
        self._log(
            "world/terrain",
            rr.Mesh3D(vertex_positions=vertices, triangle_indices=triangles, vertex_colors=colors),
            static=True,
        )
        centers, half_sizes = obstacle_boxes(grid)
        self._log(
            "world/obstacles",
            rr.Boxes3D(
                centers=centers,
                half_sizes=half_sizes,
                colors=(200, 200, 200),
                fill_mode="solid",
            ),
            static=True,
        )
        self._log("world/ground_truth", rr.Image(north_up(to_u8(grid.image()))), static=True)
        image, at, labels = colour_keys(grid.z_max)
        ok, png = cv2.imencode(".png", np.ascontiguousarray(image[..., ::-1]))  # RGB -> BGR
        if not ok:
            raise RuntimeError("OpenCV failed to encode the colour keys as PNG")
        self._log(
            "keys/colours",
            rr.EncodedImage(contents=png.tobytes(), media_type="image/png"),
            static=True,
        )
        self._log(
            "keys/colours/labels",
            rr.Points2D(at, radii=0.0, labels=labels, colors=(220, 220, 220), show_labels=True),
            static=True,
        )

    # -- robots ----------------------------------------------------------------------------

    def _check_robot(self, name: str) -> None:
        if name not in self._colors:
            raise KeyError(
                f"unknown robot {name!r}; TrialRecorder was built for {self.robot_names}"
            )

    def _lift(self, xy: np.ndarray, fallback_z: float) -> np.ndarray:
        """Return ``[N, 3]`` points: terrain height + LINE_LIFT, or ``fallback_z`` without a map."""
        xy = np.asarray(xy, dtype=np.float64).reshape(-1, 2)
        if self._grid is not None:
            z = self._grid.height_at(xy) + LINE_LIFT
        else:
            z = np.full(len(xy), fallback_z)
        return np.column_stack([xy, z]).astype(np.float32)

    def log_robot(
        self,
        name: str,
        *,
        pose: tuple[float, float, float, float],
        scan_xy: np.ndarray | None = None,
        path_xy: np.ndarray | None = None,
        goal_xy: tuple[float, float] | None = None,
        trail_xy: np.ndarray | None = None,
    ) -> None:
        """Log one robot's state at the current time.

        pose: ``(x, y, z, yaw)`` in metres and radians (yaw about +z, 0 = east).
        scan_xy: ``[N, 2]`` world points (m) of LiDAR hits, drawn at the pose height, at most
        MAX_SCAN_POINTS of them. path_xy: planned path ``[N, 2]`` (m). goal_xy: goal (m).
        trail_xy: the driven trajectory ``[N, 2]`` (m). All four are rate-limited by
        ``detail_period`` (see the class). Paths, trails and goals are drawn just above the
        terrain once `log_world` has been called. None leaves an entity as last logged; an
        empty array clears it.
        """
        self._check_robot(name)
        base = f"world/robots/{name}"
        color = self._colors[name]
        x, y, z, yaw = (float(v) for v in pose)
        if name not in self._body_logged:
            self._body_logged.add(name)
            self._log(
                f"{base}/pose",
                rr.Boxes3D(half_sizes=[JACKAL_HALF_SIZE], colors=[color], labels=[name]),
                static=True,
            )
            self._log(
                f"{base}/pose/heading",
                rr.Arrows3D(vectors=[[HEADING_ARROW, 0.0, 0.0]], colors=[color], radii=0.02),
                static=True,
            )
        self._log(
            f"{base}/pose",
            rr.Transform3D(
                translation=[x, y, z],
                rotation=rr.RotationAxisAngle(axis=[0.0, 0.0, 1.0], radians=yaw),
            ),
        )
        if scan_xy is not None:
            pts = decimate(np.asarray(scan_xy, dtype=np.float32).reshape(-1, 2), MAX_SCAN_POINTS)
            if len(pts) == 0:
                self._log(f"{base}/scan", rr.Clear(recursive=False))
            elif self._due(name, "scan"):
                xyz = np.column_stack([pts, np.full(len(pts), z, dtype=np.float32)])
                self._log(f"{base}/scan", rr.Points3D(xyz, colors=color, radii=0.02))
        self._pose_z[name] = z
        for kind, value in (("path", path_xy), ("trail", trail_xy), ("goal", goal_xy)):
            if value is None:
                continue
            pts = np.asarray(value, dtype=np.float64).reshape(-1, 2)
            if self._changed(name, kind, pts):
                self._pending[(name, kind)] = pts
        self._flush_pending(name)

    def _flush_pending(self, name: str, *, force: bool = False) -> None:
        """Draw the robot's pending path / trail / goal whose ``detail_period`` has passed.

        A pending value is the newest one offered; one held back by the period is drawn by a
        later call (every pose update is one), or by `close`, so none is lost.
        """
        base = f"world/robots/{name}"
        color = self._colors[name]
        z = self._pose_z.get(name, 0.0)
        for kind in ("path", "trail", "goal"):
            pts = self._pending.get((name, kind))
            if pts is None or not (force or self._due(name, kind)):
                continue
            del self._pending[(name, kind)]
            if len(pts) < (1 if kind == "goal" else 2):
                self._log(f"{base}/{kind}", rr.Clear(recursive=False))
            elif kind == "goal":
                self._log(f"{base}/goal", rr.Points3D(self._lift(pts, z), colors=color, radii=0.12))
            else:
                pts = decimate(pts, MAX_LINE_POINTS, keep_last=True)
                self._log(
                    f"{base}/{kind}",
                    rr.LineStrips3D([self._lift(pts, z)], colors=color, radii=LINE_RADII[kind]),
                )

    def _due(self, name: str, kind: str) -> bool:
        """Return whether ``detail_period`` sim seconds have passed since ``kind`` was logged."""
        if self._sim_time is None or self.detail_period <= 0:
            return True
        last = self._last_detail.get((name, kind))
        if last is not None and self._sim_time - last < self.detail_period - 1e-9:
            return False
        self._last_detail[(name, kind)] = self._sim_time
        return True

    def _changed(self, name: str, kind: str, value: np.ndarray) -> bool:
        """Return whether ``value`` differs from the last one logged as ``kind`` (and store it)."""
        last = self._last.get((name, kind))
        if last is not None and last.shape == value.shape and np.array_equal(last, value):
            return False
        self._last[(name, kind)] = value.copy()
        return True

    # -- maps ------------------------------------------------------------------------------

    def log_maps(
        self,
        name: str,
        *,
        observed: np.ndarray,
        observed_mask: np.ndarray,
        predicted: np.ndarray | None = None,
        confidence: np.ndarray | None = None,
        trajectories: np.ndarray | None = None,
    ) -> None:
        """Log one robot's maps as uint8 grayscale images, flipped so north is up.

        Inputs are ``[rows, cols]`` grids with row 0 = south (DESIGN.md); the logged images
        have row 0 = north, so the viewer shows x east, y north. observed: map image in
        ``[0, 1]``, logged as `observed_codes` (0 = unobserved, black). predicted: map image in
        ``[0, 1]``. confidence: ``[0, 1]``, white = certain. trajectories: binary image.
        An image identical to the last one logged for that robot is skipped (latest-at
        semantics keep showing it), which keeps recordings small.
        """
        self._check_robot(name)
        images = {"observed": observed_codes(observed, observed_mask)}
        if predicted is not None:
            images["predicted"] = to_u8(predicted, self.map_levels)
        if confidence is not None:
            images["confidence"] = to_u8(confidence, self.map_levels)
        if trajectories is not None:
            images["trajectories"] = np.where(np.asarray(trajectories) > 0, 255, 0).astype(np.uint8)
        if name not in self._labelled:  # the row label: the robot's name over its colour
            self._labelled.add(name)
            rows, cols = images["observed"].shape
            band = max(1.0, rows * 0.012)  # half-width of the colour band, cells
            for kind in MAP_KINDS:
                self._log(
                    f"robots/{name}/{kind}/robot",
                    rr.LineStrips2D(
                        [[(0.0, -band), (float(cols), -band)]],
                        radii=band,
                        colors=[self._colors[name]],
                        labels=[name],
                        show_labels=False,
                    ),
                    rr.Points2D(
                        [(cols / 2, -band * 5)],
                        radii=0.0,
                        labels=[name],
                        colors=[LABEL_COLOR],
                        show_labels=True,
                    ),
                    static=True,
                )
        if "trajectories" in images:
            self._note_exchange(name, images["trajectories"])
        for kind, img in images.items():
            if not self._changed(name, kind, img):
                continue
            if kind in PNG_KINDS:
                image = rr.EncodedImage(contents=encode_png(north_up(img)), media_type="image/png")
            else:
                image = rr.Image(north_up(img))
            self._log(f"robots/{name}/{kind}", image)

    def _note_exchange(self, name: str, trajectories: np.ndarray) -> None:
        """Write NO_EXCHANGE across an empty trajectories map; clear it once one arrives."""
        received = bool(trajectories.any())
        if self._received.get(name) == received:
            return
        self._received[name] = received
        entity = f"robots/{name}/trajectories/note"
        if received:
            self._log(entity, rr.Clear(recursive=False))
            return
        rows, cols = trajectories.shape
        self._log(
            entity,
            rr.Points2D(
                [(cols / 2, rows / 2)],
                radii=0.0,
                labels=[NO_EXCHANGE],
                colors=[LABEL_COLOR],
                show_labels=True,
            ),
        )

    # -- scalars and events ----------------------------------------------------------------

    def _log_static_styles(self) -> None:
        """Log each series' legend name and colour, and the panel key (``keys/panels``)."""
        for robot in self.robot_names:
            for kind in SCALAR_KINDS:  # one plot per kind, so the robot names the series
                self._log(
                    f"robots/{robot}/{kind}",
                    rr.SeriesLines(colors=[self._colors[robot]], names=[robot]),
                    static=True,
                )
        for kind, (label, color) in TEAM_SERIES.items():
            self._log(f"team/{kind}", rr.SeriesLines(colors=[color], names=[label]), static=True)
        self._log(
            "keys/panels", rr.TextDocument(PANEL_KEY, media_type="text/markdown"), static=True
        )

    def log_scalars(
        self, name: str, *, energy_used: float, energy_left: float, distance: float
    ) -> None:
        """Log one robot's energy used and left (energy meter units, Eq. 1) and distance (m)."""
        self._check_robot(name)
        for kind, value in zip(SCALAR_KINDS, (energy_used, energy_left, distance), strict=True):
            self._log(f"robots/{name}/{kind}", rr.Scalars(float(value)))

    def log_team(self, *, coverage: float, **extra: float) -> None:
        """Log the team's explored area ``coverage`` (% of the map) and named team scalars.

        `extra` are logged as ``team/<name>`` (the trial logs sweep_limit and efficiency in %,
        overlap in % of the map, energy_used in Eq. 1 units).
        """
        self._log("team/coverage", rr.Scalars(float(coverage)))
        for name, value in extra.items():
            self._log(f"team/{name}", rr.Scalars(float(value)))

    def log_event(self, text: str, level: str = "INFO") -> None:
        """Log a text event at ``events`` (level: TRACE, DEBUG, INFO, WARN, ERROR, CRITICAL)."""
        self._log("events", rr.TextLog(text, level=level.upper()))
