"""Would a wider "driven cells" rule close 4cnet's tied VTS cells at CSP 25 % and 50 %?

`head_combine` keeps the 3 x 3 cells around every received trajectory point free. At low CSP
most driven cells were dropped by the radio, and VTS is judged on the trajectories the robots
really drove (CSP 100 %). This script re-applies the shipped `4cnet`'s obstacle decisions with
other driven-cell rules and compares VTS with unet-reg and Telea on the same samples, with
the paired Wilcoxon test that `fourcnet eval` uses (x7, Bonferroni over Table I's 7 other
methods), and the OIOU each rule costs.

    python docs/tables/session25/vts_driven_rules.py data/small   # 300 test samples, ~2 min

Rules: `3x3` (shipped), `5x5` / `7x7` (a wider square around each received point), and
`link8+3` / `link8+5` (first join each end of a received trajectory piece to the nearest end
of another piece within 8 cells by a straight line, then the square).
"""

from __future__ import annotations

import sys

import cv2
import numpy as np
import torch
from scipy import stats

from predictor import metrics, registry
from predictor.data.store import MapDataset
from predictor.forward import map_forward
from predictor.learned import _tensors, head_combine

torch.set_num_threads(1)


def link(t: np.ndarray, reach: float) -> np.ndarray:
    """Join each end cell of a trajectory piece to the nearest end of another piece."""
    out = []
    for x in t.astype(np.uint8):
        _, lab = cv2.connectedComponents(x, connectivity=8)
        nb = cv2.filter2D(x, -1, np.ones((3, 3), np.float32), borderType=cv2.BORDER_CONSTANT) - x
        ends = np.argwhere((x > 0) & (nb <= 1))
        y = x.copy()
        if len(ends) > 1:
            lb = lab[ends[:, 0], ends[:, 1]]
            d = np.linalg.norm(ends[:, None] - ends[None], axis=-1)
            d[lb[:, None] == lb[None]] = np.inf
            for i in range(len(ends)):
                j = int(np.argmin(d[i]))
                if d[i, j] <= reach:
                    a, b = ends[i], ends[j]
                    cv2.line(y, (int(a[1]), int(a[0])), (int(b[1]), int(b[0])), 1, 1)
        out.append(y.astype(bool))
    return np.stack(out)


def grow(x: torch.Tensor, times: int) -> torch.Tensor:
    """``x`` dilated by a 3 x 3 square ``times`` times: `head_combine` adds one more, so the
    rule's square is 3 + 2 * times cells wide."""
    for _ in range(times):
        x = torch.nn.functional.max_pool2d(x, 3, 1, 1)
    return x


def main(data: str) -> None:
    ds = MapDataset(data, split="test")
    b = ds.batch(np.arange(min(300, len(ds))))
    truth = np.asarray(b["truth"], np.float32)
    truth = truth / 255.0 if truth.max() > 1.5 else truth
    mask = np.asarray(b["observed"], bool)
    tr = np.asarray(b["trajectories"], bool)
    multi = np.asarray(b["n_robots"]) > 1
    full = tr[:, ds.csp_index(1.0)]
    obs = np.where(mask, truth, 0).astype(np.float32)
    res = 15.0 / 64
    p = registry.make("4cnet", None, resolution=res, seed=0)
    others = {m: registry.make(m, None, resolution=res, seed=0) for m in ("unet-reg", "inpaint")}
    unobs = ~mask[multi]
    for q in (0.25, 0.5):
        t = tr[:, ds.csp_index(q)].astype(np.float32)
        bt = _tensors(obs, mask, t)
        ref = {}
        for m, pm in others.items():
            pr = pm.predict(obs, mask, t)
            ref[m] = metrics.vts(pr.image[multi], full[multi], unobs, pr.threshold)
            below = int((ref[m][~np.isnan(ref[m])] < 1).sum())
            print(f"CSP {q:.2f} {m:9s} VTS {np.nanmean(ref[m]):.5f}  samples < 1: {below}")
        with torch.no_grad():
            _, tok = p._encode(bt["traj"])
            own, logits = map_forward(p.map_net, p.traj, bt, tok)
            prob = torch.sigmoid(logits)
        tt = torch.from_numpy(t[:, None])
        joined = torch.from_numpy(link(t > 0.5, 8)[:, None].astype(np.float32))
        # The trajectory image each rule hands `head_combine`, which keeps the 3 x 3 cells
        # around every set cell free.
        rules = {
            "3x3": tt,
            "5x5": grow(tt, 1),
            "7x7": grow(tt, 2),
            "link8+3": joined,
            "link8+5": grow(joined, 1),
        }
        for name, driven in rules.items():
            img = head_combine(own, prob, driven, p.head_threshold, p.threshold)
            img = torch.where(bt["mask"] > 0.5, bt["observed"], img)[:, 0].numpy()
            v = metrics.vts(img[multi], full[multi], unobs, p.threshold)
            o = metrics.oiou(img[multi], truth[multi], unobs, p.threshold)
            ps = []
            for m, rv in ref.items():
                good = ~np.isnan(v) & ~np.isnan(rv)
                pv = 1.0
                if np.any(v[good] != rv[good]):
                    pv = min(1.0, 7 * stats.wilcoxon(v[good], rv[good]).pvalue)
                ps.append(f"vs {m} p = {pv:.3g}")
            below = int((v[~np.isnan(v)] < 1).sum())
            print(
                f"CSP {q:.2f} 4cnet {name:8s} VTS {np.nanmean(v):.5f}  samples < 1: {below:2d}  "
                f"OIOU {np.nanmean(o):.4f}  " + "  ".join(ps)
            )


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "data/small")
