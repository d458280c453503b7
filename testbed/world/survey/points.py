"""Point clouds (PLY, LAS, LAZ) rasterised into a ground height and an obstacle mask.

A cell's surface is the `SurveyOptions.percentile` (low) percentile of its points' z, which
`testbed.world.survey.ground.classify` turns into ground and standing-apart obstacles. On
top of that a cell is an obstacle when more than `SurveyOptions.obstacle_share` of its
points between the ground and ``overhead`` stand higher than ``max_step`` above the ground:
a bush, a wall or a post in a cell whose low points are still ground; the ground under such
cells is filled from the ground around them. Points higher than
``overhead`` above the ground (canopy, ceilings) are left out of that share.

LAS points classed as noise (ASPRS classes 7 and 18) are dropped; a LAZ file needs the
``lazrs`` backend of laspy.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from testbed.world.survey.ground import classify, inpaint, make_site
from testbed.world.survey.site import CLOUD_RESOLUTION, Site, SurveyOptions, fail

LAS_NOISE_CLASSES = (7, 18)  # ASPRS: low noise, high noise


def read_points(path: Path) -> np.ndarray:
    """Return the ``[n, 3]`` float64 points (x, y, z metres) of a .ply, .las or .laz file."""
    suffix = path.suffix.lower()
    pts = _read_ply(path) if suffix == ".ply" else _read_las(path)
    if pts.ndim != 2 or pts.shape[1] != 3:
        raise fail(path, f"expected x, y, z per point, got an array of shape {pts.shape}")
    good = np.isfinite(pts).all(axis=1)
    pts = pts[good]
    if len(pts) == 0:
        raise fail(path, "the point cloud is empty (no finite x, y, z points)")
    return pts


def _read_ply(path: Path) -> np.ndarray:
    import trimesh

    try:
        geom = trimesh.load(path, file_type="ply", process=False)
    except Exception as exc:  # trimesh raises many types for a broken file
        raise fail(path, f"not a readable PLY ({type(exc).__name__}: {exc})") from None
    if isinstance(geom, trimesh.Scene):
        parts = [g.vertices for g in geom.geometry.values() if hasattr(g, "vertices")]
        verts = np.vstack(parts) if parts else np.zeros((0, 3))
    else:
        verts = getattr(geom, "vertices", None)
        if verts is None:
            raise fail(path, "the PLY has no vertex element with x, y, z")
    return np.asarray(verts, dtype=np.float64).reshape(-1, 3)


def _read_las(path: Path) -> np.ndarray:
    try:
        import laspy
    except ImportError:
        raise fail(path, "reading LAS/LAZ needs laspy: pip install 'laspy[lazrs]'") from None
    try:
        las = laspy.read(path)
    except laspy.errors.LaspyException as exc:
        text = str(exc)
        if "backend" in text.lower() or "laz" in text.lower():
            raise fail(
                path, f"cannot decompress LAZ ({text}); pip install 'laspy[lazrs]'"
            ) from None
        raise fail(path, f"not a readable LAS/LAZ file ({text})") from None
    except (OSError, ValueError) as exc:
        raise fail(path, f"not a readable LAS/LAZ file ({exc})") from None
    pts = np.column_stack([np.asarray(las.x), np.asarray(las.y), np.asarray(las.z)])
    if len(pts) and "classification" in las.point_format.dimension_names:
        keep = ~np.isin(np.asarray(las.classification), LAS_NOISE_CLASSES)
        pts = pts[keep]
    return pts.astype(np.float64)


def to_frame(points: np.ndarray, frame: tuple[float, float, float] | None) -> np.ndarray:
    """Return ``points`` in the site frame whose origin and heading in the file are ``frame``
    ``(x, y, yaw_deg)`` (unchanged when None)."""
    if frame is None:
        return points
    x, y, yaw = frame[0], frame[1], math.radians(frame[2])
    c, s = math.cos(yaw), math.sin(yaw)
    dx, dy = points[:, 0] - x, points[:, 1] - y
    return np.column_stack([c * dx + s * dy, -s * dx + c * dy, points[:, 2]])


def grid_box(
    points: np.ndarray, crop: tuple[float, float, float, float] | None, res: float
) -> tuple[float, float, int, int]:
    """Return ``(x0, y0, cols, rows)``: the crop box, or the points' bounds snapped to the
    ``res`` lattice, as whole cells."""
    if crop is not None:
        x0, y0, x1, y1 = crop
    else:
        x0 = math.floor(points[:, 0].min() / res) * res
        y0 = math.floor(points[:, 1].min() / res) * res
        x1, y1 = points[:, 0].max(), points[:, 1].max()
    cols = max(1, math.ceil((x1 - x0) / res - 1e-6))
    rows = max(1, math.ceil((y1 - y0) / res - 1e-6))
    return x0, y0, cols, rows


def cloud_site(path: Path, opts: SurveyOptions) -> Site:
    """Return the Site of point cloud ``path`` rasterised under ``opts``."""
    res = opts.resolution or CLOUD_RESOLUTION
    raw = read_points(path)
    pts = to_frame(raw, opts.frame)
    x0, y0, cols, rows = grid_box(pts, opts.crop, res)
    col = np.floor((pts[:, 0] - x0) / res).astype(np.int64)
    row = np.floor((pts[:, 1] - y0) / res).astype(np.int64)
    inside = (col >= 0) & (col < cols) & (row >= 0) & (row < rows)
    if not inside.any():
        lo, hi = pts[:, :2].min(axis=0), pts[:, :2].max(axis=0)
        raise fail(
            path,
            f"no point lies inside --crop {','.join(f'{v:g}' for v in opts.crop or ())}; the "
            f"cloud spans x {lo[0]:.2f}..{hi[0]:.2f}, y {lo[1]:.2f}..{hi[1]:.2f} m",
        )
    cell = row[inside] * cols + col[inside]
    z = pts[inside, 2]
    n_cells = rows * cols
    surface = percentile_per_cell(cell, z, n_cells, opts.percentile).reshape(rows, cols)
    ground = classify(surface, res, opts)
    h = z - ground.heights.reshape(-1)[cell]
    counted = h <= opts.overhead
    standing = counted & (h > opts.max_step)
    n_counted = np.bincount(cell, weights=counted, minlength=n_cells)
    n_standing = np.bincount(cell, weights=standing, minlength=n_cells)
    with np.errstate(invalid="ignore", divide="ignore"):
        share = np.where(n_counted > 0, n_standing / n_counted, 0.0)
    standing_cells = (share > opts.obstacle_share).reshape(rows, cols)
    obstacles = ground.obstacles | standing_cells
    # The ground under those cells is filled from the ground around them, as under tops.
    heights = inpaint(ground.heights, ground.ground & ~standing_cells)
    notes = [
        f"{len(raw)} points read, {int(inside.sum())} inside the site, "
        f"{int(np.isfinite(surface).sum())} of {n_cells} cells surveyed",
        f"{ground.filled} empty cells filled from neighbours, "
        f"{int(ground.unsurveyed.sum())} cells farther than {opts.max_hole:g} m from any point "
        "made obstacles",
    ]
    yaw = 0.0 if opts.frame is None else math.radians(opts.frame[2])
    corner = _corner(opts.frame, x0, y0, yaw)
    return make_site(path, heights, obstacles, res, corner, opts, notes)


def _corner(
    frame: tuple[float, float, float] | None, x0: float, y0: float, yaw: float
) -> tuple[float, float, float]:
    """Return the world corner ``(x, y, yaw)`` in the file's own coordinates."""
    if frame is None:
        return (x0, y0, 0.0)
    c, s = math.cos(yaw), math.sin(yaw)
    return (frame[0] + c * x0 - s * y0, frame[1] + s * x0 + c * y0, yaw)


def percentile_per_cell(cell: np.ndarray, z: np.ndarray, n_cells: int, q: float) -> np.ndarray:
    """Return the ``q``-th percentile (nearest rank below) of ``z`` per cell, NaN where empty."""
    order = np.lexsort((z, cell))
    zs = z[order]
    counts = np.bincount(cell, minlength=n_cells)
    starts = np.cumsum(counts) - counts
    out = np.full(n_cells, np.nan)
    have = counts > 0
    rank = np.floor(q / 100.0 * (counts[have] - 1)).astype(np.int64)
    out[have] = zs[starts[have] + rank]
    return out
