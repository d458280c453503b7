"""Map prediction metrics on the paper's scale (Sec. VII.A), over a region and over the map.

All take batches ``[B, H, W]`` (a ``[H, W]`` truth or region broadcasts over the batch) and
return one value per sample ``[B]``:

- MSE on image values x 255 (the paper's 0-255 grayscale heightmap).
- OIOU, obstacle intersection over union: predicted obstacles are cells above the method's
  threshold, true obstacles cells above 0.8. When neither has an obstacle in the region the
  union is empty and the prediction is right, so OIOU is 1 (``empty=`` changes this, e.g.
  to nan to leave such samples out of an average).
- FSIM (Zhang et al. 2011; ``predictor.fsim``) of the predicted against the true image.
- VTS, valid trajectory score: the share of trajectory cells (trajectory image > 0.5) that
  the prediction calls traversable (value <= the method's threshold).
- AUROC of the uncertainty (1 - confidence; methods that give a confidence only): how well
  it ranks the cells the prediction got wrong (`wrong_cells`: another obstacle class, or
  terrain off by more than `HEIGHT_TOLERANCE`) above those it got right; 0.5 is chance.

A region is a bool mask of the cells to score; ``None`` scores the whole map. A sample with
an empty region (or no trajectory cells in it, for VTS) gives nan: there is nothing to
score. ``evaluate`` computes all four over the unobserved region and over the whole map,
and, given the grid's cell size, over the *near* region: the unobserved cells within
`NEAR_RADIUS_M` of an observed one, the only predicted obstacles that buy coverage in the
exploration loop (docs/results.md).
"""

from __future__ import annotations

import numpy as np
from scipy import stats

from predictor import fsim as _fsim
from testbed.core.maps import OBSTACLE_THRESHOLD

TRAJECTORY_LEVEL = 0.5  # trajectory image value above which a cell is on a trajectory
NEAR_RADIUS_M = 2.0
"""Metres from the observed cells that bound the near region: an oracle whose obstacles
count only this near what the robot saw keeps all of its coverage gain over NPE
(docs/results.md)."""
HEIGHT_TOLERANCE = 0.05
"""Image units within which a predicted terrain cell counts as right (`wrong_cells`; the
CN's training target uses the same)."""


def near_region(observed_mask: np.ndarray, radius_cells: float) -> np.ndarray:
    """Return bool ``[B, H, W]``: unobserved cells within ``radius_cells`` (Euclidean, cell
    centres) of an observed cell of ``observed_mask [B, H, W]``; empty for a sample with
    nothing observed."""
    from scipy import ndimage

    observed = np.asarray(observed_mask, bool)
    if observed.ndim == 2:
        observed = observed[None]
    out = np.zeros(observed.shape, bool)
    for b, m in enumerate(observed):
        if m.any():
            out[b] = ~m & (ndimage.distance_transform_edt(~m) <= radius_cells)
    return out


def _region(shape: tuple[int, ...], region: np.ndarray | None) -> np.ndarray:
    """Return the region as a bool array broadcast to ``shape`` (all True for None)."""
    if region is None:
        return np.ones(shape, bool)
    return np.broadcast_to(np.asarray(region, bool), shape)


def _ratio(num: np.ndarray, den: np.ndarray, empty: float) -> np.ndarray:
    """Return ``num / den`` as float64, ``empty`` where ``den`` is 0."""
    return np.where(den > 0, num / np.maximum(den, 1), empty).astype(np.float64)


def mse(pred: np.ndarray, truth: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Return per-sample MSE on the 0-255 scale over ``region`` ``[B]`` (nan if empty)."""
    pred = np.asarray(pred)
    reg = _region(pred.shape, region)
    err = ((pred.astype(np.float64) - np.asarray(truth, np.float64)) * 255.0) ** 2
    n = reg.sum(axis=(-2, -1))
    return np.where(n > 0, (err * reg).sum(axis=(-2, -1)) / np.maximum(n, 1), np.nan)


def oiou(
    pred: np.ndarray,
    truth: np.ndarray,
    region: np.ndarray | None = None,
    threshold: float = OBSTACLE_THRESHOLD,
    empty: float = 1.0,
) -> np.ndarray:
    """Return per-sample obstacle IoU in [0, 1] over ``region`` ``[B]`` (``empty`` if no union).

    ``threshold`` is the prediction's obstacle threshold; the truth always uses 0.8.
    """
    pred = np.asarray(pred)
    reg = _region(pred.shape, region)
    p = (pred > threshold) & reg
    t = (np.asarray(truth) > OBSTACLE_THRESHOLD) & reg
    inter = (p & t).sum(axis=(-2, -1))
    union = (p | t).sum(axis=(-2, -1))
    return _ratio(inter, union, empty)


def vts(
    pred: np.ndarray,
    trajectories: np.ndarray,
    region: np.ndarray | None = None,
    threshold: float = OBSTACLE_THRESHOLD,
) -> np.ndarray:
    """Return per-sample share in [0, 1] of trajectory cells predicted traversable ``[B]``.

    nan for a sample without trajectory cells in ``region``.
    """
    pred = np.asarray(pred)
    reg = _region(pred.shape, region)
    traj = (np.asarray(trajectories) > TRAJECTORY_LEVEL) & reg
    free = pred <= threshold
    n = traj.sum(axis=(-2, -1))
    return _ratio((traj & free).sum(axis=(-2, -1)), n, np.nan)


def fsim(pred: np.ndarray, truth: np.ndarray, region: np.ndarray | None = None) -> np.ndarray:
    """Return per-sample FSIM (1 = identical) over ``region`` ``[B]`` (nan if empty).

    Phase congruency and gradients are computed on the whole images; ``region`` restricts
    the PC_m-weighted mean (see ``predictor.fsim``).
    """
    pred = np.asarray(pred, np.float32)
    squeeze = pred.ndim == 2
    out = _fsim.fsim(pred, np.broadcast_to(np.asarray(truth, np.float32), pred.shape), region)
    return out[0] if squeeze else out


def evaluate(
    pred: np.ndarray,
    truth: np.ndarray,
    observed_mask: np.ndarray,
    trajectories: np.ndarray | None = None,
    threshold: float = OBSTACLE_THRESHOLD,
    fsim_metric: bool = True,
    near_radius_cells: float | None = None,
) -> dict[str, np.ndarray]:
    """Return every metric per sample ``[B]``, keyed ``<metric>_unobserved`` / ``<metric>_map``.

    Keys: ``mse_*`` (0-255 scale), ``oiou_*``, ``fsim_*`` (unless ``fsim_metric`` is False,
    the costly one) and ``vts_*`` (when ``trajectories`` is given). ``pred`` ``[B, H, W]``,
    ``truth`` ``[B, H, W]`` or ``[H, W]``, ``observed_mask`` bool (True = observed), both
    batched or 2-D; ``threshold`` is the method's obstacle threshold. With
    ``near_radius_cells`` (`NEAR_RADIUS_M` over the cell size) also ``<metric>_near``, over
    `near_region`.
    """
    pred = np.asarray(pred, np.float32)
    if pred.ndim == 2:
        pred = pred[None]
    if pred.ndim != 3:
        raise ValueError(f"evaluate: pred must be [B, H, W], got shape {pred.shape}")
    truth = np.broadcast_to(np.asarray(truth, np.float32), pred.shape)
    unobserved = ~np.broadcast_to(np.asarray(observed_mask, bool), pred.shape)
    regions: list[tuple[str, np.ndarray | None]] = [("unobserved", unobserved), ("map", None)]
    if near_radius_cells is not None:
        near = near_region(np.broadcast_to(np.asarray(observed_mask, bool), pred.shape),
                           near_radius_cells)
        regions.append(("near", near))
    out: dict[str, np.ndarray] = {}
    for label, region in regions:
        out[f"mse_{label}"] = mse(pred, truth, region)
        out[f"oiou_{label}"] = oiou(pred, truth, region, threshold)
        if trajectories is not None:
            out[f"vts_{label}"] = vts(pred, trajectories, region, threshold)
    if fsim_metric:
        scores = _fsim.fsim_regions(pred, truth, [r for _, r in regions])
        for (label, _), score in zip(regions, scores, strict=True):
            out[f"fsim_{label}"] = score
    return dict(sorted(out.items()))


def wrong_cells(pred, truth, threshold: float = OBSTACLE_THRESHOLD):
    """Return True where a predicted cell is wrong: its obstacle class (``pred`` above the
    method's ``threshold``, ``truth`` above 0.8) differs from the truth's, or it is terrain
    more than `HEIGHT_TOLERANCE` from the true height. Numpy arrays give a bool array, torch
    tensors a bool tensor (the CN's training target, `train.cn.correctness`, is its
    complement)."""
    po, to = pred > threshold, truth > OBSTACLE_THRESHOLD
    close = abs(pred - truth) <= HEIGHT_TOLERANCE
    return ~((po == to) & (to | close))


def auroc(score: np.ndarray, positive: np.ndarray) -> float:
    """Return the area under the ROC curve of ``score`` ranking ``positive`` cells first
    (ties count half); nan when either class is empty."""
    score = np.asarray(score, np.float64).ravel()
    positive = np.asarray(positive, bool).ravel()
    n_pos, n_neg = positive.sum(), (~positive).sum()
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = stats.rankdata(score)
    return float((ranks[positive].sum() - n_pos * (n_pos + 1) / 2) / (n_pos * n_neg))


def uncertainty_auroc(
    pred: np.ndarray,
    truth: np.ndarray,
    confidence: np.ndarray,
    region: np.ndarray | None = None,
    threshold: float = OBSTACLE_THRESHOLD,
) -> np.ndarray:
    """Return per sample the AUROC of ``1 - confidence`` against `wrong_cells` over
    ``region``: 1 when every wrong cell is less trusted than every right one, 0.5 chance,
    nan when the region holds only right or only wrong cells."""
    pred = np.asarray(pred, np.float32)
    truth = np.broadcast_to(np.asarray(truth, np.float32), pred.shape)
    conf = np.broadcast_to(np.asarray(confidence, np.float32), pred.shape)
    reg = _region(pred.shape, region)
    wrong = wrong_cells(pred, truth, threshold)
    return np.array([auroc(1.0 - conf[i][reg[i]], wrong[i][reg[i]]) for i in range(len(pred))])
