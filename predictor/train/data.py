"""Training batches from the map-trajectory dataset, held in memory as compact arrays."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch


@dataclass
class ArrayData:
    """Samples as arrays: ``truth`` uint8 [N,S,S] (image x 255), ``observed`` bool [N,S,S],
    ``trajectories`` bool [N,C,S,S] (one per CSP), ``n_robots`` [N], optional ``predicted``
    uint8 [N,S,S] (D_PM) and ``map_id`` [N] (samples of one map share their ground truth)."""

    truth: np.ndarray
    observed: np.ndarray
    trajectories: np.ndarray
    n_robots: np.ndarray
    predicted: np.ndarray | None = None
    map_id: np.ndarray | None = None

    @classmethod
    def from_dataset(cls, ds, limit: int | None = None) -> ArrayData:
        """Return the arrays of a ``MapDataset`` (optionally its first ``limit`` samples)."""
        n = len(ds) if limit is None else min(limit, len(ds))
        b = ds.batch(np.arange(n))
        truth = np.asarray(b["truth"])
        if truth.dtype != np.uint8:
            truth = np.round(np.clip(truth, 0, 1) * 255).astype(np.uint8)
        pred = b.get("predicted")
        return cls(
            truth=truth,
            observed=np.asarray(b["observed"], bool),
            trajectories=np.asarray(b["trajectories"], bool),
            n_robots=np.asarray(b["n_robots"]),
            predicted=None if pred is None else np.asarray(pred),
            map_id=np.asarray(b["map_id"]) if "map_id" in b else None,
        )

    def __len__(self) -> int:
        return len(self.truth)

    def sample(
        self, idx: np.ndarray, rng: np.random.Generator, csp: int | None = None
    ) -> dict[str, torch.Tensor]:
        """Return a batch of float tensors ``[B, 1, S, S]``: truth, observed, mask, traj (+pred).

        ``csp``: which trajectory image; None draws one per sample (training sees all CSPs).
        Images are in [0, 1]; the observed image is 0 where unobserved.
        """
        truth = torch.from_numpy(self.truth[idx].astype(np.float32) / 255.0)[:, None]
        mask = torch.from_numpy(self.observed[idx].astype(np.float32))[:, None]
        k = (
            rng.integers(0, self.trajectories.shape[1], len(idx))
            if csp is None
            else np.full(len(idx), csp)
        )
        traj = torch.from_numpy(self.trajectories[idx, k].astype(np.float32))[:, None]
        out = {"truth": truth, "mask": mask, "observed": truth * mask, "traj": traj}
        if self.predicted is not None:
            out["predicted"] = torch.from_numpy(self.predicted[idx].astype(np.float32) / 255.0)[
                :, None
            ]
        return out



