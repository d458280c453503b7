"""ROS map_server maps: a YAML file naming a PGM/PNG image, read the way map_server reads it.

Keys (the ROS map_server format): ``image`` (relative to the YAML file), ``resolution`` (m
per pixel), ``origin`` ``[x, y, yaw]`` (the pose of the lower-left pixel's corner),
``occupied_thresh``, ``free_thresh``, ``negate`` and ``mode`` (``trinary`` by default,
``scale`` or ``raw``). A pixel's occupancy is ``p = 1 - shade`` (``shade`` with ``negate``);
trinary: occupied above occupied_thresh, free below free_thresh, else unknown; scale: the
same with the cells between a cost (free here) and transparent pixels unknown; raw: the
pixel value is the occupancy (0-100, else unknown). Occupied cells (100) are obstacles,
unknown ones `SurveyOptions.unknown`. The ground is flat, or the heights of a GeoTIFF
(`SurveyOptions.dem`) covering the map, with the step and slope rules applied to it.
"""

from __future__ import annotations

import math
import numbers
from pathlib import Path

import numpy as np

from testbed.world.survey.dem import crop_window, read_geotiff, resample
from testbed.world.survey.ground import classify, make_site
from testbed.world.survey.site import Site, SurveyOptions, fail

MODES = ("trinary", "scale", "raw")
REQUIRED = ("image", "resolution", "origin", "occupied_thresh", "free_thresh")
OCCUPIED, FREE, UNKNOWN = 100, 0, -1


def _number(path: Path, key: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, numbers.Real) or not math.isfinite(value):
        raise fail(path, f"{key}: {value!r} is not a number")
    return float(value)


def read_map_yaml(path: Path) -> dict:
    """Return the checked keys of map YAML ``path`` (image as an absolute Path)."""
    import yaml

    try:
        doc = yaml.safe_load(path.read_text(encoding="utf-8"))
    except (yaml.YAMLError, UnicodeDecodeError) as exc:
        raise fail(path, f"not readable YAML ({' '.join(str(exc).split())})") from None
    if not isinstance(doc, dict):
        raise fail(path, "a map YAML must be a mapping of keys (image, resolution, origin, ...)")
    missing = [k for k in REQUIRED if k not in doc]
    if missing:
        raise fail(
            path,
            f"missing key(s) {', '.join(missing)}; a ROS map YAML needs "
            f"{', '.join(REQUIRED)} (negate and mode are optional)",
        )
    res = _number(path, "resolution", doc["resolution"])
    if not res > 0:
        raise fail(path, f"resolution: {res:g} m per pixel; it must be positive")
    origin = doc["origin"]
    if not isinstance(origin, list) or len(origin) != 3:
        raise fail(path, f"origin: {origin!r}; give [x, y, yaw]")
    origin = [_number(path, "origin", v) for v in origin]
    occ = _number(path, "occupied_thresh", doc["occupied_thresh"])
    free = _number(path, "free_thresh", doc["free_thresh"])
    if not 0.0 <= free < occ <= 1.0:
        raise fail(
            path,
            f"free_thresh {free:g} and occupied_thresh {occ:g} must satisfy "
            "0 <= free_thresh < occupied_thresh <= 1",
        )
    mode = doc.get("mode", "trinary")
    if mode not in MODES:
        raise fail(path, f"mode: {mode!r}; choose one of {', '.join(MODES)}")
    negate = doc.get("negate", 0)
    if negate not in (0, 1, True, False):
        raise fail(path, f"negate: {negate!r}; give 0 or 1")
    image = doc["image"]
    if not isinstance(image, str) or not image.strip():
        raise fail(path, f"image: {image!r}; give the image file name")
    image_path = Path(image) if Path(image).is_absolute() else path.parent / image
    if not image_path.is_file():
        raise fail(path, f"image {image!r} does not exist (looked for {image_path})")
    return {
        "image": image_path,
        "resolution": res,
        "origin": origin,
        "occupied_thresh": occ,
        "free_thresh": free,
        "mode": mode,
        "negate": bool(negate),
    }


def occupancy(img: np.ndarray, meta: dict) -> np.ndarray:
    """Return int16 occupancy ``[rows, cols]`` (-1 unknown, 0-100) of image pixels ``img``
    (``[rows, cols]`` or ``[rows, cols, channels]``, top row north) as map_server loads them;
    rows south to north."""
    top = float(np.iinfo(img.dtype).max) if np.issubdtype(img.dtype, np.integer) else 1.0
    px = img.astype(np.float64)
    if px.ndim == 2:
        px = px[..., None]
    colour = px[..., : 3 if px.shape[2] >= 3 else 1]
    alpha = px[..., 3] if px.shape[2] == 4 else (px[..., 1] if px.shape[2] == 2 else None)
    channels = [colour[..., k] for k in range(colour.shape[2])]
    if meta["mode"] == "trinary" and alpha is not None:
        channels.append(alpha)
    shade = np.mean(channels, axis=0) / top
    occ = shade if meta["negate"] else 1.0 - shade
    hi, lo = meta["occupied_thresh"], meta["free_thresh"]
    out = np.full(shade.shape, UNKNOWN, np.int16)
    if meta["mode"] == "raw":
        value = np.round(shade * 255.0)
        ok = (value >= FREE) & (value <= OCCUPIED)
        out[ok] = value[ok]
    else:
        out[occ > hi] = OCCUPIED
        out[occ < lo] = FREE
        if meta["mode"] == "scale":
            mid = (occ <= hi) & (occ >= lo)
            out[mid] = np.rint((occ[mid] - lo) / (hi - lo) * 100.0)
            if alpha is not None:
                out[alpha < top] = UNKNOWN
    return out[::-1]


def map_site(path: Path, opts: SurveyOptions) -> Site:
    """Return the Site of ROS map YAML ``path`` under ``opts``."""
    import cv2

    if opts.frame is not None:
        raise fail(path, "--frame applies to point clouds; crop a map with --crop")
    meta = read_map_yaml(path)
    img = cv2.imread(str(meta["image"]), cv2.IMREAD_UNCHANGED)
    if img is None or img.size == 0:
        raise fail(path, f"image {meta['image']} is not a readable PGM/PNG image")
    if img.ndim == 3 and img.shape[2] >= 3:  # OpenCV's BGR(A) -> RGB(A)
        img = img[..., [2, 1, 0, *range(3, img.shape[2])]]
    occ = occupancy(img, meta)
    full = occ.shape
    res = meta["resolution"]
    ox, oy, yaw = meta["origin"]
    rs, cs, corner = crop_window(opts.crop, (ox, oy), res, occ.shape, path)
    occ = occ[rs, cs]
    target = opts.resolution or res
    shape = occ.shape
    if abs(target - res) > 1e-9:
        shape = (max(1, round(shape[0] * res / target)), max(1, round(shape[1] * res / target)))
        occ = resample(occ.astype(np.float32), shape, nearest=True).astype(np.int16)
    unknown = occ == UNKNOWN
    obstacles = occ == OCCUPIED
    if opts.unknown == "obstacle":
        obstacles = obstacles | unknown
    notes = [
        f"{img.shape[1]} x {img.shape[0]} pixels of {res:g} m ({meta['mode']}): "
        f"{int((occ == OCCUPIED).sum())} occupied, {int(unknown.sum())} unknown cells "
        f"(made {opts.unknown})"
    ]
    heights = np.zeros(shape)
    if opts.dem is not None:
        heights, steep_or_raised = _dem_heights(
            path, Path(opts.dem), meta, full, shape, (rs, cs), opts
        )
        obstacles = obstacles | steep_or_raised
        notes.append(f"heights from {opts.dem}")
    if abs(yaw) > 0:
        notes.append(f"origin yaw {yaw:g} rad kept in the origin; the grid is the image's")
    return make_site(path, heights, obstacles, target, (*corner, yaw), opts, notes)


def _dem_heights(
    path: Path,
    dem_path: Path,
    meta: dict,
    full: tuple[int, int],
    shape: tuple[int, int],
    window: tuple[slice, slice],
    opts: SurveyOptions,
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(ground heights, obstacles by the step and slope rules)`` of the DEM beside
    map ``path`` (``full``: the image's shape), brought to the map's cropped, resampled
    grid ``shape``."""
    if not dem_path.is_file():
        raise fail(path, f"elevation model {dem_path} (--dem) does not exist")
    dem = read_geotiff(dem_path)
    if not np.isfinite(dem.values).any():
        raise fail(path, f"elevation model {dem_path}: every cell is nodata")
    res = meta["resolution"]
    values = dem.values
    if values.shape != full:
        dres = dem.resolution or res
        ext = (values.shape[0] * dres, values.shape[1] * dres)
        if any(abs(a - b * res) > res for a, b in zip(ext, full, strict=True)):
            raise fail(
                path,
                f"elevation model {dem_path} covers {ext[1]:g} x {ext[0]:g} m, the map "
                f"{full[1] * res:g} x {full[0] * res:g} m; give one covering the map's area",
            )
        values = resample(values, full)
    values = values[window]
    values = resample(values, shape)
    ground = classify(values, opts.resolution or res, opts)
    return ground.heights, ground.obstacles
