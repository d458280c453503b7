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


def held_out_samples(maps: int) -> dict[str, np.ndarray]:
    """Return the seeded samples (seed 987654, no training set uses it) of ``maps`` maps of
    the small preset: truth, observed mask, last trajectory image and observed image."""
    from predictor.data.samples import make_map_samples
    from predictor.presets import get_preset

    rows = [s for k in range(maps) for s in make_map_samples(get_preset("small").data, 987654, k)]
    truth = np.stack([r["truth"] for r in rows]).astype(np.float32) / 255.0
    mask = np.stack([r["observed"] for r in rows])
    traj = np.stack([r["trajectories"][-1] for r in rows]).astype(np.float32)
    return {"truth": truth, "mask": mask, "traj": traj,
            "obs": np.where(mask, truth, 0.0).astype(np.float32)}
