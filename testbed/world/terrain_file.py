"""Worlds from files: a user's heightmap and obstacle mask instead of generated terrain.

Two formats (`TerrainConfig.file`):

- ``.npz`` with ``heights`` (float, metres, ``[rows, cols]``, row 0 = the south edge, as
  `GridMap`), ``obstacles`` (bool, same shape) and ``resolution`` (metres per cell, scalar);
- a grayscale 8- or 16-bit heights ``.png`` (0 = 0 m, full white = z_max; the top image row
  is the north edge) beside ``<stem>_obstacles.png`` (nonzero = obstacle), at the config's
  resolution;
- survey data read by `testbed.world.survey` with its default rules: a point cloud
  (``.ply``, ``.las``, ``.laz``) rasterised at the config's resolution, a GeoTIFF elevation
  model (``.tif``) or a ROS map_server ``.yaml`` at their own cell size (``fourcnet world
  import`` writes any of them as an ``.npz`` with its options and a preview).

The mask becomes convex pieces, greedy maximal axis-aligned rectangles of whole cells, so
that `testbed.world.obstacles.rasterize` of the pieces is exactly the mask and the MuJoCo prisms
stand on exactly the mapped cells. Every problem with a file is a ConfigError naming the file.
"""

from __future__ import annotations

import zipfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from testbed.core.config import ConfigError
from testbed.world.obstacles import Obstacle
from testbed.world.survey import CLOUD_SUFFIXES
from testbed.world.survey import SUFFIXES as SURVEY_SUFFIXES

SIZE_RANGE = (2.0, 500.0)  # m, allowed world extent per axis (TerrainConfig.size)
RESOLUTION_RANGE = (0.01, 1.0)  # m per cell (TerrainConfig.resolution)
HEIGHT_TOLERANCE = 0.01  # m, file heights may stray this far outside [0, z_max] (then clipped)
NPZ_KEYS = ("heights", "obstacles", "resolution")
NPZ_HELP = "an .npz needs heights (float m, 2-D), obstacles (bool, same shape), resolution (m)"


@dataclass(frozen=True)
class TerrainFile:
    """A loaded, checked world file: heights in metres, obstacle mask, cell size."""

    path: Path
    heights: np.ndarray
    """float32 ``[rows, cols]`` in metres within [0, z_max], row 0 = south."""
    obstacles: np.ndarray
    """bool ``[rows, cols]``, True = obstacle cell."""
    resolution: float
    """Cell edge in metres."""

    @property
    def size(self) -> tuple[float, float]:
        """Return the world extent ``(x, y)`` in metres."""
        rows, cols = self.heights.shape
        # Rounded so 48 cells of 0.1 m record as 4.8 m, not 4.800000000000001.
        return round(cols * self.resolution, 9), round(rows * self.resolution, 9)

    @property
    def fraction(self) -> float:
        """Return the share of obstacle cells in [0, 1]."""
        return float(self.obstacles.mean())


def _fail(path: Path, problem: str) -> ConfigError:
    return ConfigError(f"TerrainConfig.file {path}: {problem}")


def load_terrain_file(path: str | Path, resolution: float, z_max: float) -> TerrainFile:
    """Return the checked world of ``path``; ``resolution`` (m) is used for PNGs and point
    clouds only."""
    path = Path(path)
    if not path.is_file():
        raise _fail(path, "no such file")
    suffix = path.suffix.lower()
    if suffix == ".npz":
        heights, obstacles, resolution = _read_npz(path)
    elif suffix == ".png":
        heights, obstacles = _read_png_pair(path, z_max)
    elif suffix in SURVEY_SUFFIXES:
        heights, obstacles, resolution = _read_survey(path, resolution, z_max)
    else:
        raise _fail(
            path,
            f"unknown format {path.suffix!r}; use .npz ({NPZ_HELP}), a grayscale heights .png "
            "beside <stem>_obstacles.png, or survey data (.ply, .las, .laz, .tif, a ROS map "
            ".yaml; see fourcnet world import)",
        )
    if heights.shape != obstacles.shape:
        raise _fail(
            path,
            f"heights shape {heights.shape} != obstacles shape {obstacles.shape}; both must be "
            "[rows, cols] of the same grid",
        )
    bad = ~np.isfinite(heights)
    if bad.any():
        r, c = np.argwhere(bad)[0]
        raise _fail(
            path, f"{int(bad.sum())} heights are NaN or infinite (first at row {r}, col {c})"
        )
    lo, hi = float(heights.min()), float(heights.max())
    if lo < -HEIGHT_TOLERANCE or hi > z_max + HEIGHT_TOLERANCE:
        raise _fail(
            path,
            f"heights span [{lo:.3f}, {hi:.3f}] m, outside [0, {z_max}] m (TerrainConfig.z_max) "
            f"by more than {HEIGHT_TOLERANCE} m; shift or scale them, or raise z_max",
        )
    rows, cols = heights.shape
    for axis, cells in (("x", cols), ("y", rows)):
        extent = cells * resolution
        if not SIZE_RANGE[0] <= extent <= SIZE_RANGE[1]:
            raise _fail(
                path,
                f"world {axis} extent {cells} cells x {resolution} m = {extent:g} m is outside "
                f"[{SIZE_RANGE[0]:g}, {SIZE_RANGE[1]:g}] m (the TerrainConfig.size limits); "
                "resample the file or change the resolution",
            )
    heights = np.clip(heights, 0.0, z_max).astype(np.float32)
    return TerrainFile(path=path, heights=heights, obstacles=obstacles, resolution=resolution)


def _read_npz(path: Path) -> tuple[np.ndarray, np.ndarray, float]:
    try:
        z = np.load(path, allow_pickle=False)
        if not isinstance(z, np.lib.npyio.NpzFile):
            raise ValueError("it holds a single array, not named arrays")
        with z:
            data = {k: z[k] for k in z.files}
    except (OSError, ValueError, zipfile.BadZipFile) as exc:
        raise _fail(path, f"not a readable .npz ({exc}); {NPZ_HELP}") from None
    for key in NPZ_KEYS:
        if key not in data:
            have = ", ".join(sorted(data)) or "nothing"
            raise _fail(path, f"missing key {key!r} (it has {have}); {NPZ_HELP}")
    heights, obstacles, res = data["heights"], data["obstacles"], data["resolution"]
    if heights.ndim != 2:
        raise _fail(path, f"heights must be 2-D [rows, cols], got shape {heights.shape}")
    if not np.issubdtype(heights.dtype, np.floating):
        raise _fail(path, f"heights has dtype {heights.dtype}; save float metres (float32)")
    if obstacles.dtype != np.bool_:
        raise _fail(
            path, f"obstacles has dtype {obstacles.dtype}; save a bool mask (mask.astype(bool))"
        )
    if res.size != 1 or not np.issubdtype(res.dtype, np.number) or res.dtype == np.bool_:
        raise _fail(path, f"resolution must be one number (m per cell), got {res!r}")
    value = float(res.reshape(-1)[0])
    lo, hi = RESOLUTION_RANGE
    if not np.isfinite(value) or value <= 0 or not lo <= value <= hi:
        raise _fail(
            path, f"resolution = {value!r} m per cell; it must be positive, in [{lo}, {hi}]"
        )
    return heights.astype(np.float64), obstacles, value


def _read_survey(
    path: Path, resolution: float, z_max: float
) -> tuple[np.ndarray, np.ndarray, float]:
    from testbed.world.survey import SurveyOptions, read_site

    cloud = path.suffix.lower() in CLOUD_SUFFIXES
    opts = SurveyOptions(resolution=resolution if cloud else None, z_max=z_max)
    try:
        site = read_site(path, opts)
    except ConfigError as exc:  # "<path>: <problem>", named as this module names files
        raise ConfigError(f"TerrainConfig.file {exc}") from None
    return site.heights.astype(np.float64), site.obstacles, site.resolution


def _read_gray_png(path: Path, what: str) -> np.ndarray:
    import cv2  # only for PNG worlds: keeps testbed.world.terrain numpy/scipy/trimesh only

    img = cv2.imread(str(path), cv2.IMREAD_UNCHANGED)
    if img is None:
        raise _fail(path, f"{what} is not a readable PNG")
    if img.ndim != 2:
        raise _fail(
            path,
            f"{what} must be a grayscale PNG, it has {img.shape[2]} channels; convert it to "
            "8- or 16-bit grayscale",
        )
    if img.dtype not in (np.uint8, np.uint16):
        raise _fail(path, f"{what} must be 8- or 16-bit, got {img.dtype}")
    # Image rows run north to south; GridMap row 0 is the south edge.
    return img[::-1]


def _read_png_pair(path: Path, z_max: float) -> tuple[np.ndarray, np.ndarray]:
    img = _read_gray_png(path, "the heights image")
    mask_path = path.with_name(f"{path.stem}_obstacles.png")
    if not mask_path.is_file():
        raise _fail(path, f"no obstacle mask {mask_path} beside it (nonzero = obstacle)")
    mask = _read_gray_png(mask_path, "the obstacle mask")
    if mask.shape != img.shape:
        raise _fail(
            path, f"heights image shape {img.shape} != obstacle mask {mask_path} shape {mask.shape}"
        )
    heights = img.astype(np.float64) / float(np.iinfo(img.dtype).max) * z_max
    return heights, mask != 0


def mask_rectangles(mask: np.ndarray) -> list[tuple[int, int, int, int]]:
    """Return disjoint cell rectangles ``(row0, row1, col0, col1)`` (ends exclusive) tiling mask.

    Greedy maximal: scanning rows, each uncovered cell starts a rectangle that runs right as
    far as the mask does, then grows down while the whole span is uncovered mask.
    """
    left = np.asarray(mask, dtype=bool).copy()
    rows, cols = left.shape
    out = []
    for r in range(rows):
        c = 0
        while c < cols:
            starts = np.flatnonzero(left[r, c:])
            if starts.size == 0:
                break
            c0 = c + int(starts[0])
            gaps = np.flatnonzero(~left[r, c0:])
            c1 = c0 + int(gaps[0]) if gaps.size else cols
            r1 = r + 1
            while r1 < rows and left[r1, c0:c1].all():
                r1 += 1
            left[r:r1, c0:c1] = False
            out.append((r, r1, c0, c1))
            c = c1
    return out


def obstacles_from_mask(
    mask: np.ndarray,
    heights: np.ndarray,
    resolution: float,
    height: float,
    rectangles: list[tuple[int, int, int, int]] | None = None,
) -> list[Obstacle]:
    """Return one Obstacle per 4-connected mask component, its pieces the cell rectangles
    (`mask_rectangles` of mask, or ``rectangles`` when the caller has them).

    Each prism reaches 0.05 m below the lowest terrain vertex around the component and
    ``height`` m above the highest, as generated obstacles do.
    """
    labels, _ = ndimage.label(mask)
    rects: dict[int, list[np.ndarray]] = {}
    for r0, r1, c0, c1 in mask_rectangles(mask) if rectangles is None else rectangles:
        x0, x1, y0, y1 = c0 * resolution, c1 * resolution, r0 * resolution, r1 * resolution
        poly = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1]])
        rects.setdefault(int(labels[r0, c0]), []).append(poly)
    out = []
    for (rs, cs), k in zip(ndimage.find_objects(labels), range(1, labels.max() + 1), strict=True):
        rs = slice(max(rs.start - 1, 0), rs.stop + 1)
        cs = slice(max(cs.start - 1, 0), cs.stop + 1)
        under = heights[rs, cs]
        out.append(
            Obstacle(
                kind="mask",
                pieces=tuple(rects[k]),
                z_bottom=float(under.min()) - 0.05,
                z_top=float(under.max()) + height,
            )
        )
    return out


def check_file_matches(
    tf: TerrainFile, size: tuple[float, float], resolution: float, fraction: float
) -> None:
    """Raise ConfigError naming both values when a config contradicts its world file."""
    if abs(resolution - tf.resolution) > 1e-9:
        raise _fail(
            tf.path,
            f"TerrainConfig.resolution = {resolution} m but the file's is {tf.resolution} m; "
            "leave resolution unset (trial_config fills it in) or set it to the file's",
        )
    if any(abs(a - b) > 1e-6 for a, b in zip(size, tf.size, strict=True)):
        rows, cols = tf.heights.shape
        raise _fail(
            tf.path,
            f"TerrainConfig.size = {size[0]:g} x {size[1]:g} m but the file is "
            f"{tf.size[0]:g} x {tf.size[1]:g} m ({cols} x {rows} cells of {tf.resolution} m); "
            "leave size unset (trial_config fills it in) or set it to the file's",
        )
    if abs(fraction - tf.fraction) > 1e-6:
        raise _fail(
            tf.path,
            f"ObstacleConfig.fraction = {fraction} but {tf.fraction:.4f} of the file's cells are "
            "obstacles; leave fraction unset (trial_config fills it in) or set it to the file's",
        )
