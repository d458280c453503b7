"""Between the world grid and a model's grid: resampling and 20 %-overlap sliding windows.

A model sees square maps of ``cells`` cells covering ``extent`` metres (64 cells for 15 m
in the small preset). A robot's map of any size is resampled to the model's cell size, cut
into windows of ``cells`` with 20 % overlap (one window when it fits), predicted window by
window (each told its index, so a sampling model draws its own noise per window), blended
(mean over overlaps), and resampled back.
"""

from __future__ import annotations

from collections.abc import Callable

import cv2
import numpy as np

# fn(observed, mask, trajectories, window index) -> (image, confidence | None)
Fn = Callable[[np.ndarray, np.ndarray, np.ndarray, int], tuple[np.ndarray, np.ndarray | None]]


def resample(img: np.ndarray, shape: tuple[int, int], kind: str) -> np.ndarray:
    """Return ``[B, H, W]`` images resampled to ``shape``: area, nearest or max (binary)."""
    h, w = shape
    out = np.empty((len(img), h, w), np.float32)
    for i, x in enumerate(np.asarray(img, np.float32)):
        if kind == "area":
            out[i] = cv2.resize(
                x, (w, h), interpolation=cv2.INTER_AREA if h < x.shape[0] else cv2.INTER_LINEAR
            )
        elif kind == "nearest":
            out[i] = cv2.resize(x, (w, h), interpolation=cv2.INTER_NEAREST)
        elif kind == "max":
            # A trajectory cell survives downsampling if any fine cell under it is set.
            fy, fx = x.shape[0] / h, x.shape[1] / w
            k = (max(1, int(np.ceil(fx))), max(1, int(np.ceil(fy))))
            dil = cv2.dilate(x, np.ones(k[::-1], np.uint8)) if max(k) > 1 else x
            out[i] = cv2.resize(dil, (w, h), interpolation=cv2.INTER_NEAREST)
        else:
            raise ValueError(f"unknown resampling {kind!r}")
    return out


def window_starts(n: int, window: int, overlap: float = 0.2) -> list[int]:
    """Return window start offsets covering ``n`` cells with at least ``overlap`` overlap."""
    if n <= window:
        return [0]
    stride = max(1, int(np.floor(window * (1 - overlap))))
    starts = list(range(0, n - window, stride)) + [n - window]
    return sorted(set(starts))


def predict_tiled(
    fn: Fn,
    observed: np.ndarray,
    mask: np.ndarray,
    traj: np.ndarray,
    resolution: float,
    model_cells: int,
    model_extent: float,
    overlap: float = 0.2,
    whole: bool = False,
) -> tuple[np.ndarray, np.ndarray | None]:
    """Return ``(image, confidence | None)`` on the input grid from a model on its own grid.

    ``fn(obs, mask, traj, window)`` predicts ``[B, cells, cells]`` batches; ``window``
    numbers the windows 0, 1, ... in row-major order (0 when the map fits one window).
    ``whole=True`` gives ``fn`` the whole map on the model grid as one window (each side
    at least ``model_cells``), for models that slide their own window (AEM). Observed cells
    are restored exactly on the input grid afterwards.
    """
    b, h, w = observed.shape
    scale = resolution / (model_extent / model_cells)  # model cells per input cell
    mh = max(model_cells, int(round(h * scale)))
    mw = max(model_cells, int(round(w * scale)))
    o = resample(np.where(mask, observed, 0.0), (mh, mw), "area")
    m = resample(mask.astype(np.float32), (mh, mw), "area")
    # Fractionally observed coarse cells count as observed when mostly seen; the image there
    # is the mean over the seen part.
    o = np.where(m > 1e-6, o / np.maximum(m, 1e-6), 0.0)
    m = m >= 0.5
    o = np.where(m, o, 0.0)
    t = resample(traj, (mh, mw), "max") > 0.5
    acc = np.zeros((b, mh, mw), np.float64)
    cacc = np.zeros((b, mh, mw), np.float64)
    cnt = np.zeros((mh, mw), np.float64)
    has_conf = False
    corners = [
        (r0, c0)
        for r0 in window_starts(mh, model_cells, overlap)
        for c0 in window_starts(mw, model_cells, overlap)
    ]
    size = (model_cells, model_cells)
    if whole:
        corners, size = [(0, 0)], (mh, mw)
    for index, (r0, c0) in enumerate(corners):
        sl = (slice(None), slice(r0, r0 + size[0]), slice(c0, c0 + size[1]))
        img, conf = fn(o[sl], m[sl], t[sl].astype(np.float32), index)
        acc[sl] += img
        if conf is not None:
            cacc[sl] += conf
            has_conf = True
        cnt[sl[1:]] += 1
    img = (acc / cnt).astype(np.float32)
    out = resample(img, (h, w), "area")
    out = np.where(mask, observed, out).astype(np.float32)
    conf_out = None
    if has_conf:
        conf_out = np.clip(resample((cacc / cnt).astype(np.float32), (h, w), "area"), 0, 1)
        conf_out = np.where(mask, 1.0, conf_out).astype(np.float32)
    return out, conf_out
