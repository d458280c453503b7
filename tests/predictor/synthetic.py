"""Synthetic map images for the predictor tests: smooth terrain with blob obstacles."""

from __future__ import annotations

import numpy as np
from scipy.ndimage import gaussian_filter

from testbed.core.maps import OBSTACLE_VALUE, TERRAIN_SCALE


def smooth_images(rng: np.random.Generator, n: int, size: int, sigma: float) -> np.ndarray:
    """Return ``n`` smooth random images ``[n, size, size]`` float32 spanning [0, 1] each."""
    x = gaussian_filter(rng.random((n, size, size)), (0, sigma, sigma))
    lo = x.min(axis=(1, 2), keepdims=True)
    hi = x.max(axis=(1, 2), keepdims=True)
    return ((x - lo) / (hi - lo)).astype(np.float32)


def map_images(
    rng: np.random.Generator, n: int, size: int, obstacle_share: float = 0.12
) -> np.ndarray:
    """Return ``n`` map-like images ``[n, size, size]``: terrain in [0, 0.6], obstacles 1."""
    terrain = TERRAIN_SCALE * smooth_images(rng, n, size, size / 16)
    blobs = smooth_images(rng, n, size, size / 24)
    cut = np.quantile(blobs, 1 - obstacle_share, axis=(1, 2), keepdims=True)
    terrain[blobs > cut] = OBSTACLE_VALUE
    return terrain
