"""A surveyed site: what every reader returns, how it is checked for a team and written.

`SurveyOptions` holds the rules a reader applies (resolution, crop, the Jackal's step and
slope limits); `write_site` writes the ``.npz`` world `testbed.world.terrain_file` reads and
a preview image beside it. Whether a site holds a team is `testbed.world.survey.check`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path
from typing import Literal

import numpy as np
from scipy import ndimage

from testbed.core.config import ConfigError, check_choice, check_range
from testbed.core.maps import Z_MAX

GROUND_CLEARANCE = 0.063  # m, the Jackal model's chassis clearance (assets/jackal/README.md)
MAX_SLOPE = 30.0  # degrees, steeper ground is an obstacle (hilly-garden peaks at about 17)
CLOUD_RESOLUTION = 0.1  # m per cell, point clouds without --resolution
UNKNOWN = ("obstacle", "free")


@dataclass(frozen=True)
class SurveyOptions:
    """How a survey file becomes a world: cell size, area, and what counts as an obstacle."""

    resolution: float | None = None
    """Cell edge in metres. Point clouds: 0.1 when unset. A GeoTIFF or ROS map keeps its own
    cell size when unset and is resampled to this one when set."""
    crop: tuple[float, float, float, float] | None = None
    """Keep only ``xmin,ymin,xmax,ymax`` (metres, the source's frame after `frame`); the
    world's south-west corner is (xmin, ymin). None = the whole file."""
    frame: tuple[float, float, float] | None = None
    """Point clouds: the site frame's origin and heading ``x,y,yaw_deg`` in the file's
    coordinates; points are expressed in it before cropping (a UTM survey or RTAB-Map's
    ``map`` frame moved to the site's corner). None = the file's own frame."""
    max_step: float = GROUND_CLEARANCE
    """Metres: anything standing higher than this above the ground is an obstacle, and so is
    a rise between neighbouring cells of more than this and of more than max_slope (the
    Jackal's 0.063 m chassis clearance)."""
    max_slope: float = MAX_SLOPE
    """Degrees: ground steeper than this from one cell to the next is an obstacle."""
    overhead: float = 1.0
    """Point clouds: points higher than this above the ground are overhangs the robot passes
    under (tree canopy, ceilings) and are left out."""
    obstacle_share: float = 0.5
    """Point clouds: a cell is an obstacle when more than this share of its points (below
    overhead) stand higher than max_step above the ground; lower values catch thin walls."""
    percentile: float = 10.0
    """Point clouds: a cell's ground height is this percentile of its points' z."""
    max_hole: float = 0.5
    """Metres: cells without data are filled from the nearest surveyed cell up to this far;
    farther ones (outside the surveyed area) are obstacles."""
    close_pockets: bool = False
    """Turn free cells that no free path joins to the largest free area into obstacles (a
    yard behind a wall, the top of a wide platform); robots start in the largest free area
    either way."""
    unknown: Literal["obstacle", "free"] = "obstacle"
    """ROS maps: what an unknown cell (neither occupied nor free) becomes."""
    obstacles: str | None = None
    """GeoTIFF: an obstacle raster of the same grid (nonzero = obstacle; .tif, .png or
    .pgm, top row north), added to the obstacles the step and slope rules find."""
    dem: str | None = None
    """ROS maps: a GeoTIFF of ground heights covering the map (same cells, or the same
    extent at another cell size); None = flat ground."""
    z_max: float = Z_MAX
    """Largest ground relief in metres a trial world may have (TerrainConfig.z_max); a site
    with more is refused naming this flag."""

    def __post_init__(self) -> None:
        n = "SurveyOptions"
        if self.resolution is not None:
            check_range(n, "resolution", self.resolution, 0.01, 1.0)
        if self.crop is not None:
            if len(self.crop) != 4:
                raise ConfigError(f"{n}.crop must be xmin,ymin,xmax,ymax, got {self.crop!r}")
            for v in self.crop:
                check_range(n, "crop", v)
            if not (self.crop[2] > self.crop[0] and self.crop[3] > self.crop[1]):
                raise ConfigError(
                    f"{n}.crop = {','.join(f'{v:g}' for v in self.crop)}: need xmax > xmin and "
                    "ymax > ymin (xmin,ymin,xmax,ymax)"
                )
        if self.frame is not None:
            if len(self.frame) != 3:
                raise ConfigError(f"{n}.frame must be x,y,yaw_deg, got {self.frame!r}")
            for v in self.frame:
                check_range(n, "frame", v)
        check_range(n, "max_step", self.max_step, 0.0, 5.0, lo_open=True)
        check_range(n, "max_slope", self.max_slope, 0.0, 89.0, lo_open=True)
        check_range(n, "overhead", self.overhead, self.max_step, 100.0, lo_open=True)
        check_range(n, "obstacle_share", self.obstacle_share, 0.0, 1.0)
        check_range(n, "percentile", self.percentile, 0.0, 100.0)
        check_range(n, "max_hole", self.max_hole, 0.0, 100.0)
        check_range(n, "z_max", self.z_max, 0.0, 5.0, lo_open=True)
        check_choice(n, "unknown", self.unknown, UNKNOWN)

    def rise_limit(self, resolution: float) -> float:
        """Return the largest passable rise in metres between neighbouring cells."""
        return max(self.max_step, resolution * math.tan(math.radians(self.max_slope)))


@dataclass(frozen=True)
class Site:
    """A world read from survey data, in the testbed's map contract."""

    source: Path
    """The file it was read from."""
    heights: np.ndarray
    """float32 ``[rows, cols]`` ground heights in metres, lowest cell 0, row 0 = south."""
    obstacles: np.ndarray
    """bool ``[rows, cols]``, True = obstacle cell."""
    resolution: float
    """Cell edge in metres."""
    origin: tuple[float, float, float, float]
    """``(x, y, z, yaw)`` of the world's (0, 0, 0) corner in the source's frame (metres,
    radians): a world point p is ``R(yaw) p + (x, y, z)`` there."""
    notes: tuple[str, ...] = ()
    """One line per thing the reader did (points read, holes filled, pockets closed)."""

    @property
    def size(self) -> tuple[float, float]:
        """Return the world extent ``(x, y)`` in metres."""
        rows, cols = self.heights.shape
        return round(cols * self.resolution, 9), round(rows * self.resolution, 9)


def fail(path: Path, problem: str) -> ConfigError:
    """Return the ConfigError for ``path``: ``<path>: <problem>``."""
    return ConfigError(f"{path}: {problem}")


def free_components(obstacles: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(labels, sizes)`` of the 4-connected free areas (label 0 = obstacle)."""
    labels, n = ndimage.label(~obstacles)
    sizes = np.bincount(labels.ravel(), minlength=n + 1)
    sizes[0] = 0
    return labels, sizes


def site_summary(site: Site) -> dict[str, float | int | str]:
    """Return what ``fourcnet world import`` prints: size, cells, obstacle share, free area."""
    rows, cols = site.heights.shape
    _labels, sizes = free_components(site.obstacles)
    return {
        "source": str(site.source),
        "size_x_m": site.size[0],
        "size_y_m": site.size[1],
        "cols": cols,
        "rows": rows,
        "resolution_m": site.resolution,
        "obstacle_share": float(site.obstacles.mean()),
        "largest_free_area_m2": float(sizes.max()) * site.resolution**2,
        "relief_m": float(site.heights.max()),
    }


def write_site(site: Site, out: str | Path) -> tuple[Path, Path]:
    """Write ``out`` (.npz: heights, obstacles, resolution, origin, the source's file name)
    and a preview ``<stem>_preview.png`` beside it; return both paths."""
    out = Path(out)
    if out.suffix.lower() != ".npz":
        raise ConfigError(f"--out {out}: the world file must end in .npz")
    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out, "wb") as fh:
        np.savez_compressed(
            fh,
            heights=site.heights.astype(np.float32),
            obstacles=site.obstacles.astype(bool),
            resolution=np.float64(site.resolution),
            origin=np.asarray(site.origin, np.float64),
            source=np.array(site.source.name),
        )
    preview = out.with_name(f"{out.stem}_preview.png")
    import cv2  # preview only

    if not cv2.imwrite(str(preview), preview_image(site.heights, site.obstacles, site.resolution)):
        raise ConfigError(f"{preview}: cannot write the preview image")
    return out, preview


def preview_image(heights: np.ndarray, obstacles: np.ndarray, resolution: float) -> np.ndarray:
    """Return a BGR uint8 image (top row = north): heights hill-shaded in greens and browns,
    obstacles red; small sites are scaled up to about 600 pixels across."""
    h = heights.astype(np.float64)
    gy, gx = np.gradient(h, resolution)
    # Light from the north-west, 45 degrees up.
    shade = np.clip((1.0 - gx + gy) / np.sqrt(2.0 * (1.0 + gx**2 + gy**2)), 0.0, 1.0)
    span = float(np.ptp(h)) or 1.0
    t = (h - h.min()) / span
    low, high = np.array([60.0, 150.0, 70.0]), np.array([70.0, 120.0, 170.0])  # BGR
    rgb = (low + t[..., None] * (high - low)) * (0.45 + 0.55 * shade[..., None])
    rgb[obstacles] = (40.0, 40.0, 220.0)
    img = np.clip(rgb, 0, 255).astype(np.uint8)[::-1]
    scale = max(1, 600 // max(img.shape[:2]))
    return np.repeat(np.repeat(img, scale, axis=0), scale, axis=1)
