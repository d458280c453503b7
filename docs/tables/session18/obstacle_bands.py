"""Where a predictor's obstacles are right: precision and recall by distance from the observed
cells, and by the CN's confidence (session 18, docs/results.md).

    python docs/tables/session18/obstacle_bands.py data/trials heldout [PREDICTOR]

Runs PREDICTOR (default 4cnet, shipped weights) on up to 400 samples of the split (CSP 100 %
trajectory images) and prints, for the unobserved cells: the share of them in each distance
band, the true obstacle share there, and the precision and recall of the predicted obstacles
(image above the method's threshold); then the precision in each fifth of the confidence.
"""

import sys

import numpy as np
from scipy import ndimage

from predictor import registry
from predictor.data.store import MapDataset
from testbed.core.maps import OBSTACLE_THRESHOLD

BANDS = ((0.0, 0.5), (0.5, 1.0), (1.0, 2.0), (2.0, 4.0), (4.0, np.inf))


def main() -> None:
    data, split = sys.argv[1], sys.argv[2]
    name = sys.argv[3] if len(sys.argv) > 3 else "4cnet"
    ds = MapDataset(data, split)
    n = min(len(ds), 400)
    idx = np.arange(n) if len(ds) <= n else np.sort(
        np.random.default_rng(0).choice(len(ds), n, replace=False))
    b = ds.batch(idx)
    truth = b["truth"].astype(np.float32) / 255.0
    mask = np.asarray(b["observed"], bool)
    traj = np.asarray(b["trajectories"], bool)[:, -1].astype(np.float32)
    res = ds.preset.world_size / truth.shape[-1]
    pred = registry.make(name, None, resolution=res)
    imgs, confs = [], []
    for lo in range(0, n, 32):
        s = slice(lo, lo + 32)
        out = pred.predict(np.where(mask[s], truth[s], 0).astype(np.float32), mask[s], traj[s])
        imgs.append(out.image)
        confs.append(out.confidence)
    img = np.concatenate(imgs)
    unobs = ~mask
    true = (truth > OBSTACLE_THRESHOLD) & unobs
    said = (img > out.threshold) & unobs
    dist = np.stack([ndimage.distance_transform_edt(~m) for m in mask]) * res
    print(f"{data} {split}: {n} samples, {res:.4f} m cells, {name} threshold {out.threshold}")
    print("| distance | share of unobserved cells | true obstacle share | precision | recall |")
    print("|---|---|---|---|---|")
    for lo, hi in BANDS:
        band = unobs & (dist > lo) & (dist <= hi)
        tp = (said & true & band).sum()
        print(f"| {lo:g}–{hi:g} m | {band.sum() / unobs.sum():.3f} | "
              f"{(true & band).sum() / max(band.sum(), 1):.3f} | "
              f"{tp / max((said & band).sum(), 1):.3f} | {tp / max((true & band).sum(), 1):.3f} |")
    if confs[0] is not None:
        conf = np.concatenate(confs)
        edges = np.quantile(conf[said], np.linspace(0, 1, 6))
        for a, c in zip(edges[:-1], edges[1:], strict=True):
            sel = said & (conf >= a) & (conf <= c)
            hit = (sel & true).sum() / max(sel.sum(), 1)
            print(f"confidence {a:.3f}-{c:.3f}: precision {hit:.3f}")


if __name__ == "__main__":
    main()
