"""GeoTIFF elevation models: one band of heights, georeferenced by the GeoTIFF tags.

The cell size is the ModelPixelScaleTag's (square pixels), the south-west corner follows from
the ModelTiepointTag, and cells equal to the GDAL_NODATA value (or NaN) are holes, filled as
a point cloud's are (`testbed.world.survey.ground`). Geographic (degree) rasters are refused:
reproject them to a metric CRS first. Heights become ground and obstacles by the same step and
slope rules as clouds (a surface model's buildings stand apart behind their walls); an
optional obstacle raster of the same grid adds its cells.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from testbed.world.survey.ground import classify, make_site
from testbed.world.survey.site import Site, SurveyOptions, fail

PIXEL_SCALE, TIEPOINT, TRANSFORM, GEOKEYS, NODATA = 33550, 33922, 34264, 34735, 42113
MODEL_TYPE, LINEAR_UNITS, VERTICAL_UNITS = 1024, 3076, 4099  # GeoKey ids
GEOGRAPHIC = 2  # GTModelTypeGeoKey value of a latitude/longitude raster
UNITS = {9001: 1.0, 9002: 0.3048, 9003: 1200.0 / 3937.0}  # EPSG metre, foot, US survey foot


@dataclass(frozen=True)
class Raster:
    """One band read from a GeoTIFF, rows south to north."""

    values: np.ndarray
    """float64 ``[rows, cols]``; NaN = no data. Heights are in metres."""
    resolution: float | None
    """Cell edge in metres, None when the file has no pixel scale."""
    corner: tuple[float, float]
    """``(x, y)`` of the south-west corner in the raster's CRS (metres); (0, 0) without
    georeferencing."""


def _geokeys(tags) -> dict[int, int]:
    tag = tags.get(GEOKEYS)
    if tag is None:
        return {}
    v = [int(x) for x in tag.value]
    out = {}
    for k in range(4, 4 + 4 * v[3], 4):
        key, location, _count, value = v[k : k + 4]
        if location == 0:
            out[key] = value
    return out


def read_geotiff(path: Path, what: str = "elevation model", heights: bool = True) -> Raster:
    """Return the checked Raster of ``path``; ``heights`` converts vertical units to metres."""
    try:
        import tifffile
    except ImportError:
        raise fail(path, "reading GeoTIFF needs tifffile: pip install tifffile") from None

    try:
        with tifffile.TiffFile(path) as tif:
            page = tif.pages[0]
            tags = page.tags
            data = page.asarray()
            scale = tags.get(PIXEL_SCALE)
            tie = tags.get(TIEPOINT)
            transform = tags.get(TRANSFORM)
            nodata = tags.get(NODATA)
            keys = _geokeys(tags)
            scale = None if scale is None else tuple(float(x) for x in scale.value)
            tie = None if tie is None else tuple(float(x) for x in tie.value)
            transform = None if transform is None else tuple(float(x) for x in transform.value)
            nodata = None if nodata is None else nodata.value
    except (tifffile.TiffFileError, OSError, IndexError) as exc:
        raise fail(path, f"the {what} is not a readable TIFF ({exc})") from None
    except ValueError as exc:  # a compression tifffile cannot decode without imagecodecs
        raise fail(
            path,
            f"cannot decode the {what} ({exc}); pip install imagecodecs, or save it uncompressed",
        ) from None
    data = np.squeeze(data)
    if data.ndim != 2:
        raise fail(path, f"the {what} must have one band of [rows, cols], got shape {data.shape}")
    if (
        data.dtype == np.bool_
        or not np.issubdtype(data.dtype, np.number)
        or np.issubdtype(data.dtype, np.complexfloating)
    ):
        raise fail(path, f"the {what} has dtype {data.dtype}; save heights as float or integer")
    if keys.get(MODEL_TYPE) == GEOGRAPHIC:
        raise fail(
            path,
            f"the {what} is in geographic (degree) coordinates; reproject it to a metric CRS "
            "(gdalwarp -t_srs EPSG:<UTM zone>)",
        )
    h_unit = _unit(path, keys.get(LINEAR_UNITS), "horizontal")
    v_unit = _unit(path, keys.get(VERTICAL_UNITS), "vertical") if heights else 1.0
    if transform is not None and (abs(transform[1]) > 1e-12 or abs(transform[4]) > 1e-12):
        raise fail(path, f"the {what} is rotated (ModelTransformationTag); warp it north-up")
    values = data.astype(np.float64)
    if nodata is not None:
        try:
            nd = float(str(nodata).strip().strip("\x00"))
        except ValueError:
            raise fail(path, f"GDAL_NODATA tag {nodata!r} is not a number") from None
        values[values == nd] = np.nan
    values[~np.isfinite(values)] = np.nan
    values *= v_unit
    rows = values.shape[0]
    res = None
    corner = (0.0, 0.0)
    if transform is not None and scale is None:
        scale = (transform[0], -transform[5], 0.0)
        tie = (0.0, 0.0, 0.0, transform[3], transform[7], 0.0)
    if scale is not None:
        sx, sy = abs(scale[0]) * h_unit, abs(scale[1]) * h_unit
        if not sx > 0 or abs(sx - sy) > 1e-6 * max(sx, sy):
            raise fail(
                path, f"the {what}'s pixels are {sx:g} x {sy:g} m; resample it to square pixels"
            )
        res = sx
        if tie is not None:
            i, j, x, y = tie[0], tie[1], tie[3] * h_unit, tie[4] * h_unit
            west, north = x - i * sx, y + j * sy
            corner = (west, north - rows * sy)
    return Raster(values=values[::-1].copy(), resolution=res, corner=corner)


def _unit(path: Path, code: int | None, which: str) -> float:
    if code is None or code == 32767:  # unset or user-defined: taken as metres
        return 1.0
    if code not in UNITS:
        raise fail(path, f"{which} unit EPSG:{code} is not metres or feet; convert it to metres")
    return UNITS[code]


def crop_window(
    crop: tuple[float, float, float, float] | None,
    corner: tuple[float, float],
    res: float,
    shape: tuple[int, int],
    path: Path,
) -> tuple[slice, slice, tuple[float, float]]:
    """Return ``(row slice, col slice, new corner)`` of ``crop`` on a raster grid."""
    rows, cols = shape
    if crop is None:
        return slice(0, rows), slice(0, cols), corner
    c0 = max(0, math.floor((crop[0] - corner[0]) / res + 1e-6))
    c1 = min(cols, math.ceil((crop[2] - corner[0]) / res - 1e-6))
    r0 = max(0, math.floor((crop[1] - corner[1]) / res + 1e-6))
    r1 = min(rows, math.ceil((crop[3] - corner[1]) / res - 1e-6))
    if c1 <= c0 or r1 <= r0:
        x1, y1 = corner[0] + cols * res, corner[1] + rows * res
        raise fail(
            path,
            f"--crop {','.join(f'{v:g}' for v in crop)} misses the raster, which spans "
            f"x {corner[0]:g}..{x1:g}, y {corner[1]:g}..{y1:g} m",
        )
    return slice(r0, r1), slice(c0, c1), (corner[0] + c0 * res, corner[1] + r0 * res)


def resample(values: np.ndarray, shape: tuple[int, int], nearest: bool = False) -> np.ndarray:
    """Return ``values`` resized to ``shape`` (area mean down, linear up; holes kept)."""
    import cv2

    if values.shape == shape:
        return values
    size = (shape[1], shape[0])
    if nearest:
        return cv2.resize(values.astype(np.float32), size, interpolation=cv2.INTER_NEAREST)
    have = np.isfinite(values)
    shrink = shape[0] < values.shape[0]
    mode = cv2.INTER_AREA if shrink else cv2.INTER_LINEAR
    filled = np.where(have, values, 0.0).astype(np.float64)
    num = cv2.resize(filled * have, size, interpolation=mode)
    den = cv2.resize(have.astype(np.float64), size, interpolation=mode)
    with np.errstate(invalid="ignore", divide="ignore"):
        out = num / den
    out[den < 0.5] = np.nan
    return out


def read_mask(path: Path, source: Path, shape: tuple[int, int]) -> np.ndarray:
    """Return the bool obstacle raster ``path`` (nonzero = obstacle, top row north), rows
    south to north; it must have ``shape``."""
    if not path.is_file():
        raise fail(source, f"obstacle raster {path} does not exist")
    if path.suffix.lower() in (".tif", ".tiff"):
        mask = read_geotiff(path, "obstacle raster", heights=False).values
        mask = np.nan_to_num(mask) != 0
    else:
        import cv2

        img = cv2.imread(str(path), cv2.IMREAD_GRAYSCALE)
        if img is None:
            raise fail(source, f"obstacle raster {path} is not a readable image")
        mask = img[::-1] != 0
    if mask.shape != shape:
        raise fail(
            source,
            f"obstacle raster {path} is {mask.shape[1]} x {mask.shape[0]} cells, the "
            f"elevation model {shape[1]} x {shape[0]}; give one of the same grid",
        )
    return mask


def dem_site(path: Path, opts: SurveyOptions) -> Site:
    """Return the Site of GeoTIFF elevation model ``path`` under ``opts``."""
    if opts.frame is not None:
        raise fail(path, "--frame applies to point clouds; crop a raster with --crop")
    dem = read_geotiff(path)
    if not np.isfinite(dem.values).any():
        raise fail(path, "every cell is nodata (GDAL_NODATA or NaN); the elevation model is empty")
    res = dem.resolution or opts.resolution
    if res is None:
        raise fail(
            path, "no ModelPixelScaleTag, so the cell size is unknown; pass --resolution (m)"
        )
    extra = None
    if opts.obstacles is not None:
        extra = read_mask(Path(opts.obstacles), path, dem.values.shape)
    rs, cs, corner = crop_window(opts.crop, dem.corner, res, dem.values.shape, path)
    values = dem.values[rs, cs]
    if not np.isfinite(values).any():
        raise fail(path, "every cell inside --crop is nodata")
    target = opts.resolution or res
    shape = values.shape
    if abs(target - res) > 1e-9:
        shape = (max(1, round(shape[0] * res / target)), max(1, round(shape[1] * res / target)))
        values = resample(values, shape)
    notes = [f"{dem.values.shape[1]} x {dem.values.shape[0]} cells of {res:g} m read"]
    ground = classify(values, target, opts)
    obstacles = ground.obstacles
    if extra is not None:
        obstacles = obstacles | (resample(extra[rs, cs].astype(np.float32), shape, True) > 0.5)
        notes.append(f"obstacle raster {opts.obstacles} added")
    notes.append(
        f"{ground.filled} nodata cells filled from neighbours, {int(ground.unsurveyed.sum())} "
        f"cells farther than {opts.max_hole:g} m from data made obstacles"
    )
    return make_site(path, ground.heights, obstacles, target, (*corner, 0.0), opts, notes)
