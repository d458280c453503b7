"""An example fourcnet plugin: a nearest-neighbour map predictor and a random-frontier planner.

Each entry point in pyproject.toml names a factory ``factory(ctx) -> component``; ``ctx`` is
a `testbed.core.plugins.Context` (resolution in m per cell, seed, device, weights folder, the
component's config). Nothing here imports torch or MuJoCo.
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from planner.config import PlannerConfig
from planner.nearest import NearestCycle, NearestFrontier
from planner.policy import ExplorationPolicy
from predictor.base import Prediction, check_batch
from testbed.core.plugins import Context, component

CONFIDENCE_FALLOFF = 3.0  # m: confidence falls linearly from 1 at an observed cell to 0 here


class NearestFill:
    """Every unobserved cell takes the value of the nearest observed cell (a Voronoi fill of
    the observed map); confidence falls linearly with the distance to it."""

    name = "nearest-fill"

    def __init__(self, resolution: float | None) -> None:
        self.resolution = 0.0667 if resolution is None else float(resolution)  # m per cell

    def predict(self, observed: np.ndarray, mask: np.ndarray,
                trajectories: np.ndarray) -> Prediction:
        """Return the nearest-observed-cell fill of each map of the batch ``[B, H, W]``."""
        observed, mask, _ = check_batch(observed, mask, trajectories)
        image = observed.copy()
        confidence = np.ones_like(observed)
        for b in range(len(image)):
            if not mask[b].any():
                image[b] = 0.3  # nothing seen: flat mid-height ground, no confidence
                confidence[b] = 0.0
                continue
            dist, (rows, cols) = ndimage.distance_transform_edt(~mask[b], return_indices=True)
            image[b] = observed[b][rows, cols]
            falloff = CONFIDENCE_FALLOFF / self.resolution
            confidence[b] = np.clip(1.0 - dist / falloff, 0.0, 1.0)
        image[mask] = observed[mask]
        return Prediction(image=image, confidence=confidence.astype(np.float32))


@component(tier="plugin", summary="example: nearest observed cell fills the unobserved map")
def nearest_fill(ctx: Context) -> NearestFill:
    """Return the nearest-fill predictor on the trial's grid."""
    return NearestFill(ctx.resolution)


class RandomFrontier(NearestFrontier):
    """The core nearest-frontier planner's goals (one per reachable frontier cluster), ranked
    in a random order drawn from the robot's own seeded generator instead of by distance."""

    def __init__(self, config: PlannerConfig, rng: np.random.Generator) -> None:
        super().__init__(config)
        self.rng = rng

    def cycle(self, belief, field, energy_left):
        """Return the scorer of one planning cycle."""
        return RandomCycle(self.config, belief, field, self.rng)


class RandomCycle(NearestCycle):
    """One planning cycle of `RandomFrontier`."""

    def __init__(self, config, belief, field, rng: np.random.Generator) -> None:
        super().__init__(config, belief, field)
        self.rng = rng

    def candidates(self, frontiers, skip_near=None):
        """Return the nearest-frontier candidates in a random order."""
        found = super().candidates(frontiers, skip_near)
        return [found[i] for i in self.rng.permutation(len(found))]


@component(tier="plugin", summary="example: a random reachable frontier (seeded per robot)")
def random_frontier(ctx: Context) -> ExplorationPolicy:
    """Return one robot's random-frontier planner: the core navigation, a random goal."""
    config = ctx.config if ctx.config is not None else PlannerConfig()
    rng = np.random.default_rng(np.random.SeedSequence([ctx.seed, ctx.robot, 0x7A11D]))
    return ExplorationPolicy(config, RandomFrontier(config, rng))
