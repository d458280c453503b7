"""Map prediction metrics on the paper's scale, each over the unobserved region and the map.

MSE on image values x 255 (the paper's 0-255 grayscale), OIOU = obstacle intersection over
union, VTS = share of a trajectory's cells that the prediction calls traversable.
"""

from __future__ import annotations

import numpy as np

from testbed.maps import OBSTACLE_THRESHOLD


def _region(shape: tuple[int, ...], region: np.ndarray | None) -> np.ndarray:
    return np.ones(shape, bool) if region is None else np.asarray(region, bool)


def mse(pred: np.ndarray, truth: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Return per-sample MSE of images on the 0-255 scale over ``region`` ``[B]``."""
    pred = np.asarray(pred)
    reg = np.broadcast_to(_region(pred.shape, region), pred.shape)
    err = ((pred.astype(np.float64) - truth) * 255.0) ** 2
    n = reg.sum(axis=(-2, -1))
    return np.where(n > 0, (err * reg).sum(axis=(-2, -1)) / np.maximum(n, 1), np.nan)


def oiou(
    pred: np.ndarray,
    truth: np.ndarray,
    region: np.ndarray | None = None,
    threshold: float = OBSTACLE_THRESHOLD,
) -> np.ndarray:
    """Return per-sample obstacle IoU over ``region`` ``[B]`` (1 when neither has obstacles)."""
    reg = np.broadcast_to(_region(pred.shape, region), pred.shape)
    p = (pred > threshold) & reg
    t = (truth > OBSTACLE_THRESHOLD) & reg
    inter = (p & t).sum(axis=(-2, -1))
    union = (p | t).sum(axis=(-2, -1))
    return np.where(union > 0, inter / np.maximum(union, 1), 1.0)


def vts(
    pred: np.ndarray,
    trajectories: np.ndarray,
    region: np.ndarray | None = None,
    threshold: float = OBSTACLE_THRESHOLD,
) -> np.ndarray:
    """Return per-sample share of trajectory cells predicted traversable ``[B]`` (nan if none)."""
    reg = np.broadcast_to(_region(pred.shape, region), pred.shape)
    traj = (np.asarray(trajectories) > 0.5) & reg
    free = pred <= threshold
    n = traj.sum(axis=(-2, -1))
    return np.where(n > 0, (traj & free).sum(axis=(-2, -1)) / np.maximum(n, 1), np.nan)
