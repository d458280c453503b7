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
        self, idx: np.ndarray, rng: np.random.Generator, csp: int | np.ndarray | None = None
    ) -> dict[str, torch.Tensor]:
        """Return a batch of float tensors ``[B, 1, S, S]``: truth, observed, mask, traj (+pred).

        ``csp``: which trajectory image, one for all or one per sample; None draws one per
        sample from ``rng`` (training sees all CSPs).
        Images are in [0, 1]; the observed image is 0 where unobserved.
        """
        truth = torch.from_numpy(self.truth[idx].astype(np.float32) / 255.0)[:, None]
        mask = torch.from_numpy(self.observed[idx].astype(np.float32))[:, None]
        k = (
            rng.integers(0, self.trajectories.shape[1], len(idx))
            if csp is None
            else np.broadcast_to(np.asarray(csp, dtype=np.int64), (len(idx),))
        )
        traj = torch.from_numpy(self.trajectories[idx, k].astype(np.float32))[:, None]
        out = {"truth": truth, "mask": mask, "observed": truth * mask, "traj": traj}
        if self.predicted is not None:
            out["predicted"] = torch.from_numpy(self.predicted[idx].astype(np.float32) / 255.0)[
                :, None
            ]
        return out

    @classmethod
    def concat(cls, a: ArrayData, b: ArrayData, repeat: int = 1) -> ArrayData:
        """Return ``a`` followed by ``b`` repeated ``repeat`` times (a training mix).

        Trajectory channels (one per CSP) are matched by repeating a one-channel side (an
        in-loop dataset holds the image its trial received); ``b``'s map ids are offset past
        ``a``'s so the two never share a map. Predicted maps are kept only if both have them.
        """
        if a.truth.shape[1:] != b.truth.shape[1:]:
            raise ValueError(
                f"cannot mix datasets on {a.truth.shape[1:]} and {b.truth.shape[1:]} grids; "
                "make both with the same preset"
            )
        ca, cb = a.trajectories.shape[1], b.trajectories.shape[1]
        ta, tb = a.trajectories, b.trajectories
        if ca != cb:
            if min(ca, cb) != 1:
                raise ValueError(f"cannot mix {ca} and {cb} trajectory channels")
            ta = np.repeat(ta, cb, axis=1) if ca == 1 else ta
            tb = np.repeat(tb, ca, axis=1) if cb == 1 else tb
        ids_a = a.map_id if a.map_id is not None else np.zeros(len(a), np.int64)
        ids_b = b.map_id if b.map_id is not None else np.zeros(len(b), np.int64)
        ids_b = ids_b.astype(np.int64) + int(ids_a.max(initial=-1)) + 1
        r = max(1, int(repeat))
        both = a.predicted is not None and b.predicted is not None
        return cls(
            truth=np.concatenate([a.truth, *[b.truth] * r]),
            observed=np.concatenate([a.observed, *[b.observed] * r]),
            trajectories=np.concatenate([ta, *[tb] * r]),
            n_robots=np.concatenate([a.n_robots, *[b.n_robots] * r]),
            predicted=np.concatenate([a.predicted, *[b.predicted] * r]) if both else None,
            map_id=np.concatenate([ids_a.astype(np.int64), *[ids_b] * r]),
        )

