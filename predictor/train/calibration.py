"""Calibration on the validation maps: the obstacle threshold of a learned predictor, the
probability threshold of the obstacle head, and the held-out metrics stored in the sidecar.

Every learned method gets the same procedure on the first `CALIBRATION_SAMPLES` validation
samples (trajectory images at CSP 100 %), unobserved region throughout.
"""

from __future__ import annotations

import numpy as np
import torch

from predictor.base import Predictor
from predictor.train.data import ArrayData

THRESHOLDS = tuple(round(0.4 + 0.05 * i, 2) for i in range(11))  # 0.40 ... 0.90
HEAD_THRESHOLDS = tuple(round(0.1 + 0.05 * i, 2) for i in range(17))  # 0.10 ... 0.90
CALIBRATION_SAMPLES = 200


def calibration_set(val: ArrayData) -> dict[str, np.ndarray]:
    """Return the calibration samples of ``val``: truth, mask, trajectory image, observed."""
    n = min(CALIBRATION_SAMPLES, len(val))
    truth = val.truth[:n].astype(np.float32) / 255.0
    mask = val.observed[:n]
    traj = val.trajectories[:n, -1].astype(np.float32)
    return {"truth": truth, "mask": mask, "traj": traj, "obs": np.where(mask, truth, 0.0)}


def _images(pred: Predictor, s: dict[str, np.ndarray]) -> np.ndarray:
    return pred.predict(s["obs"], s["mask"], s["traj"]).image


def calibrate(pred: Predictor, val: ArrayData) -> tuple[float, float]:
    """Return ``(threshold, its mean OIOU)``: the obstacle threshold in `THRESHOLDS` that
    maximises ``pred``'s mean OIOU on the unobserved validation cells."""
    from predictor import metrics

    s = calibration_set(val)
    img = _images(pred, s)
    scores = [float(np.nanmean(metrics.oiou(img, s["truth"], ~s["mask"], t))) for t in THRESHOLDS]
    best = int(np.argmax(scores))
    return THRESHOLDS[best], scores[best]


def held_out(pred: Predictor, val: ArrayData, threshold: float) -> dict[str, float]:
    """Return ``pred``'s mean held-out metrics (unobserved region) at ``threshold``."""
    from predictor import metrics

    s = calibration_set(val)
    vals = metrics.evaluate(_images(pred, s), s["truth"], s["mask"], s["traj"], threshold)
    return {k: float(np.nanmean(v)) for k, v in vals.items() if k.endswith("unobserved")}


def calibrate_head(
    net, traj, val: ArrayData, mpn: Predictor | None, logits=None, mse_tolerance: float = 0.0
) -> tuple[float, dict]:
    """Return the obstacle head's probability threshold and its held-out figures.

    With the MPN's own map (``mpn``, without any head): the threshold in `HEAD_THRESHOLDS`
    maximising the combined map's mean OIOU (`predictor.learned.head_combine`) among those
    whose MSE is no worse than the MPN's; without an MPN, the one maximising the head's own
    OIOU. The head (and ``traj``) run on the head's device; the figures on the CPU.
    ``mse_tolerance``: the MSE may exceed the MPN's by this share (the map network, whose
    obstacle output is less sharp than a separate head's, uses 0.005). When no threshold
    qualifies, the one with the lowest MSE is taken. ``logits(net, traj, batch)`` gives the
    obstacle logits (default: the separate head's, `predictor.forward.obstacle_logits`; the
    map network passes its second output and its own map as ``mpn``).
    """
    from predictor import metrics
    from predictor.forward import obstacle_logits
    from predictor.learned import batch_tensors, head_combine

    logits = logits or obstacle_logits
    s = calibration_set(val)
    truth, mask, traj_img, obs = s["truth"], s["mask"], s["traj"], s["obs"]
    n = len(truth)
    dev = next(net.parameters()).device
    with torch.no_grad():
        b = batch_tensors(obs, mask, traj_img)
        on_dev = {k: v.to(dev) for k, v in b.items()}
        prob = torch.sigmoid(logits(net, traj.to(dev), on_dev)).cpu()
    if mpn is None:
        p = prob[:, 0].numpy()
        scores = [float(np.nanmean(metrics.oiou(p, truth, ~mask, t))) for t in HEAD_THRESHOLDS]
        best = int(np.argmax(scores))
        return HEAD_THRESHOLDS[best], {"head_oiou_unobserved": scores[best], "samples": n}
    base = _images(mpn, s)
    own = metrics.evaluate(base, truth, mask, traj_img, mpn.threshold)
    own_mse = float(np.nanmean(own["mse_unobserved"]))
    best_t, best, results = None, None, {}
    for t in HEAD_THRESHOLDS:
        img = head_combine(torch.from_numpy(base)[:, None], prob, b["traj"], t, mpn.threshold)
        img = np.where(mask, obs, img[:, 0].numpy())
        vals = metrics.evaluate(img, truth, mask, traj_img, mpn.threshold)
        res = {k: float(np.nanmean(v)) for k, v in vals.items() if k.endswith("unobserved")}
        results[t] = res
        if res["mse_unobserved"] <= own_mse * (1 + mse_tolerance) and (
            best is None or res["oiou_unobserved"] > best["oiou_unobserved"]
        ):
            best_t, best = t, res
    if best is None:  # no threshold keeps the MSE: the one that costs the least
        best_t = min(results, key=lambda t: results[t]["mse_unobserved"])
        best = results[best_t]
    own = {f"mpn_{k}": float(np.nanmean(v)) for k, v in own.items() if k.endswith("unobserved")}
    return best_t, {**best, **own, "samples": n}
