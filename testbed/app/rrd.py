"""Read rerun recordings back with rerun 0.41's ``rerun.chunk.RrdReader`` (tests, notebooks)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from rerun.chunk import LazyChunkStream, RrdReader

_SCALARS_COLUMN = "Scalars:scalars"


def _chunks(path: Path) -> LazyChunkStream:
    """Return the chunks of the first recording store in an .rrd (not its blueprint)."""
    path = Path(path)
    if not path.is_file():
        raise FileNotFoundError(f"no rerun recording at {path}")
    return RrdReader(path).stream()


def read_entity_paths(path: Path) -> set[str]:
    """Return the entity paths (no leading slash, rerun's ``__`` internals left out) in an .rrd."""
    paths = {chunk.entity_path.lstrip("/") for chunk in _chunks(path)}
    return {p for p in paths if p and not p.startswith("__")}


def _times(batch, timeline: str) -> np.ndarray:
    """Return a chunk's ``timeline`` column: int64 ticks, or float seconds for a duration."""
    col = batch.column(timeline)
    t = np.asarray(col.cast("int64").to_numpy(zero_copy_only=False))
    return t.astype(np.float64) * 1e-9 if str(col.type).startswith("duration") else t


def read_scalar_timeseries(
    path: Path, entity: str, timeline: str = "tick"
) -> tuple[np.ndarray, np.ndarray]:
    """Return ``(times, values)`` of a Scalars entity, sorted by ``timeline``.

    times: int64 ticks for ``tick``, float seconds for ``sim_time``. values: float64 ``[N]``
    (``[N, k]`` if k scalars were logged per row).
    """
    target = "/" + entity.strip("/")
    times: list[np.ndarray] = []
    values: list[np.ndarray] = []
    for chunk in _chunks(path):
        if chunk.entity_path != target or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if _SCALARS_COLUMN not in names or timeline not in names:
            continue
        col = batch.column(_SCALARS_COLUMN)
        keep = np.asarray(col.is_valid())
        t = _times(batch, timeline)[keep]
        rows = col.filter(keep)
        flat = np.asarray(rows.flatten().to_numpy(zero_copy_only=False), dtype=np.float64)
        width = max(1, len(flat) // max(1, len(rows)))
        times.append(t)
        values.append(flat.reshape(len(rows), width))
    if not values:
        raise KeyError(f"no scalar series {entity!r} on timeline {timeline!r} in {path}")
    t_all = np.concatenate(times)
    v_all = np.concatenate(values)
    order = np.argsort(t_all, kind="stable")
    v_all = v_all[order]
    return t_all[order], (v_all[:, 0] if v_all.shape[1] == 1 else v_all)


def read_text_log(path: Path, entity: str = "events") -> list[str]:
    """Return the texts of a TextLog entity (e.g. ``events``) in the order they were logged."""
    target = "/" + entity.strip("/")
    texts: list[str] = []
    for chunk in _chunks(path):
        if chunk.entity_path != target:
            continue
        batch = chunk.to_record_batch()
        if "TextLog:text" in batch.schema.names:
            texts += [t for row in batch.column("TextLog:text").to_pylist() if row for t in row]
    return texts


def read_scalar_series(path: Path, entity: str, timeline: str = "tick") -> np.ndarray:
    """Return the values of a Scalars entity (e.g. ``team/coverage``) in ``timeline`` order."""
    return read_scalar_timeseries(path, entity, timeline)[1]


def read_image_series(
    path: Path, entity: str, timeline: str = "tick"
) -> tuple[np.ndarray, list[np.ndarray]]:
    """Return ``(times, images)`` of an Image or PNG EncodedImage entity, in ``timeline`` order.

    images: uint8 ``[H, W]`` (``[H, W, C]`` for colour) as logged, so maps are north-up. A
    recording logs a map only when it changed; the image shown at time t is the last one at
    or before t (`latest_at`).
    """
    import cv2

    target = "/" + entity.strip("/")
    times: list[int | float] = []
    images: list[np.ndarray] = []
    for chunk in _chunks(path):
        if chunk.entity_path != target or chunk.is_static:
            continue
        batch = chunk.to_record_batch()
        names = batch.schema.names
        if timeline not in names:
            continue
        t = _times(batch, timeline)
        if "EncodedImage:blob" in names:
            blobs = batch.column("EncodedImage:blob").to_pylist()
            for k, blob in enumerate(blobs):
                if not blob:
                    continue
                buf = np.frombuffer(bytes(blob[0]), dtype=np.uint8)
                img = cv2.imdecode(buf, cv2.IMREAD_UNCHANGED)
                if img is None:
                    raise ValueError(f"{path}: {entity} holds an image OpenCV cannot decode")
                times.append(t[k])
                images.append(img)
        elif "Image:buffer" in names:
            bufs = batch.column("Image:buffer").to_pylist()
            fmts = batch.column("Image:format").to_pylist()
            for k, (buf, fmt) in enumerate(zip(bufs, fmts, strict=True)):
                if not buf or not fmt:
                    continue
                h, w = int(fmt[0]["height"]), int(fmt[0]["width"])
                flat = np.asarray(buf[0], dtype=np.uint8)
                channels = len(flat) // (h * w)
                times.append(t[k])
                images.append(flat.reshape((h, w) if channels == 1 else (h, w, channels)))
    if not images:
        raise KeyError(f"no images {entity!r} on timeline {timeline!r} in {path}")
    order = np.argsort(np.asarray(times), kind="stable")
    return np.asarray(times)[order], [images[i] for i in order]


def latest_at(times: np.ndarray, items: list, t: float):
    """Return the item of ``items`` logged last at or before time ``t`` (None before the first)."""
    k = int(np.searchsorted(np.asarray(times), t, side="right")) - 1
    return None if k < 0 else items[k]
