"""The one predictor interface of DESIGN.md, and its non-learned reference methods.

``predict(observed, mask, trajectories) -> Prediction`` on batches ``[B, H, W]`` (one row
per robot), all in the map image convention of ``testbed.core.maps``. Observed cells come back
unchanged. Confidence is in [0, 1] (1 = certain) or None for methods without one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from testbed.core.maps import OBSTACLE_THRESHOLD, GridMap, npe_fill


@dataclass
class Prediction:
    """A batch of predicted maps."""

    image: np.ndarray
    """Predicted map images, float32 ``[B, H, W]`` in [0, 1]; observed cells as given."""
    confidence: np.ndarray | None
    """Per-cell confidence ``[B, H, W]`` in [0, 1] (1 = certain), or None."""
    threshold: float = OBSTACLE_THRESHOLD
    """Image value above which this method's cells are obstacles."""
    obstacle_prob: np.ndarray | None = None
    """Optional per-cell obstacle probability ``[B, H, W]``."""


@runtime_checkable
class Predictor(Protocol):
    """Anything that fills in the unobserved part of robot maps."""

    name: str

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return predictions for a batch of (observed image, observed mask, trajectory image)."""
        ...


def check_batch(
    observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Return the batch as float32/bool/float32 ``[B, H, W]``; raise naming the bad input."""
    observed = np.asarray(observed, dtype=np.float32)
    mask = np.asarray(mask, dtype=bool)
    trajectories = np.asarray(trajectories, dtype=np.float32)
    if observed.ndim == 2:
        observed, mask, trajectories = observed[None], mask[None], trajectories[None]
    for name, a in (("observed", observed), ("mask", mask), ("trajectories", trajectories)):
        if a.ndim != 3 or a.shape != observed.shape:
            raise ValueError(
                f"predict(): {name} has shape {a.shape}; expected {observed.shape} "
                "([batch, rows, cols], all three inputs alike)"
            )
    if not np.isfinite(observed).all():
        raise ValueError("predict(): observed image contains NaN or inf")
    return observed, mask, trajectories


class NonPredictive:
    """NPE (paper Sec. VII.B): every unobserved cell is assumed traversable.

    Unobserved cells get the mean observed terrain value (flat ground at the robot's typical
    height), never an obstacle; there is no confidence, so planners use uniform uncertainty.
    """

    name = "npe"

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return the observed maps with unobserved cells filled as free terrain."""
        observed, mask, _ = check_batch(observed, mask, trajectories)
        out = observed.copy()
        for b in range(len(out)):
            out[b][~mask[b]] = npe_fill(observed[b], mask[b])
        return Prediction(image=out, confidence=None)


class Oracle:
    """4CNet-E-UB (paper Sec. VII.B): the ground-truth map, i.e. perfect prediction.

    ``part`` splits what it knows, to measure where knowing the map pays: ``"all"`` (the
    paper's upper bound), ``"obstacles"`` (the true obstacles; unobserved free ground is
    filled as NPE fills it, flat at the mean observed height) and ``"heights"`` (the true
    terrain heights on unobserved free ground; no unobserved obstacle: its cells are filled
    as NPE's).
    """

    PARTS = ("all", "obstacles", "heights")

    def __init__(self, truth: GridMap, part: str = "all") -> None:
        if part not in self.PARTS:
            raise ValueError(f"oracle part {part!r}: choose one of {', '.join(self.PARTS)}")
        self.truth_image = truth.image()
        self.part = part
        self.name = self.name_for(part)

    @staticmethod
    def name_for(part: str) -> str:
        """Return the predictor name of the oracle that knows ``part``."""
        return "oracle" if part == "all" else f"oracle-{part}"

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return the ground truth (or its ``part``) on unobserved cells, observed cells
        unchanged."""
        observed, mask, _ = check_batch(observed, mask, trajectories)
        if observed.shape[1:] != self.truth_image.shape:
            raise ValueError(
                f"{self.name}: maps of shape {observed.shape[1:]} but the world is "
                f"{self.truth_image.shape}"
            )
        truth = np.broadcast_to(self.truth_image[None], observed.shape)
        if self.part != "all":
            fill = NonPredictive().predict(observed, mask, trajectories).image
            obstacle = truth > OBSTACLE_THRESHOLD
            keep = obstacle if self.part == "obstacles" else ~obstacle
            truth = np.where(keep, truth, fill)
        out = np.where(mask, observed, truth).astype(np.float32)
        # No confidence: like every method without a CN, the planner weights all predicted
        # cells with uniform uncertainty (a confidence of 1 would zero Eq. 16's gain).
        return Prediction(image=out, confidence=None)
