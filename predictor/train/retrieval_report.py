"""Held-out retrieval of a CMTP run's encoders, both ways, on the validation and test maps.

    python -m predictor.train.retrieval_report RUN_DIR [--data data/small] [--out FILE.json]

RUN_DIR is a ``fourcnet train cmtp`` run folder: its checkpoint holds the map encoder (only
the trajectory encoder is shipped) and its ``weights/`` the trajectory encoder it kept (the
last step, or the best validation step under early stopping). Beside the learned encoders it
reports a matcher with no learning, `overlap_retrieval`: a map scores by how few of the
trajectory's cells lie on its obstacles, which bounds what a trajectory can say about a map.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np
import torch

from predictor.train.cmtp import one_per_map, retrieval
from predictor.train.data import ArrayData
from testbed.core.runio import write_json_atomic


def overlap_retrieval(data: ArrayData, n: int = 1000, threshold: float = 0.9) -> dict[str, float]:
    """Return top-1/top-5 trajectory -> map retrieval of the no-learning overlap matcher over
    one sample per map (the first ``n`` samples with other robots, CSP 100 %): map j scores
    ``-(cells of trajectory i on obstacles of j)``; ties count against the true map."""
    idx = one_per_map(data, np.flatnonzero(data.n_robots[:n] > 0))
    obstacles = (data.truth[idx].astype(np.float32) / 255.0) > threshold
    traj = data.trajectories[idx, -1].astype(np.float32)
    score = -np.einsum("ixy,jxy->ij", traj, obstacles.astype(np.float32))
    t = np.arange(len(idx))
    rank = (score >= score[t, t][:, None]).sum(1) - 1
    return {
        "traj_to_map_top1": float((rank < 1).mean()),
        "traj_to_map_top5": float((rank < 5).mean()),
        "chance_top1": 1.0 / len(idx),
        "maps": int(len(idx)),
    }


def report(run_dir: Path, data_dir: Path) -> dict:
    """Return the retrieval figures of ``run_dir``'s kept encoders on val and test."""
    from predictor.data.store import MapDataset
    from predictor.learned import load_network
    from predictor.presets import get_preset

    run_dir = Path(run_dir)
    weights = sorted((run_dir / "weights").glob("traj_encoder*_*.safetensors"))
    if not weights:
        raise SystemExit(f"{run_dir / 'weights'} holds no traj_encoder*_<preset>.safetensors")
    stem, preset = weights[0].stem.rsplit("_", 1)
    p = get_preset(preset)
    traj, _ = load_network(stem, p, run_dir / "weights")
    st = torch.load(run_dir / "checkpoint.pt", map_location="cpu", weights_only=False)
    kept = traj.state_dict()
    last = all(torch.equal(kept[k], v) for k, v in st["modules"]["traj"].items())
    map_enc = p.weights_config(stem).build(1)
    map_enc.load_state_dict(st["modules"]["map"] if last else st["extra"]["best_map"])
    map_enc.eval()
    out: dict = {"weights": stem, "kept": "last" if last else "best"}
    for split in ("val", "test"):
        d = ArrayData.from_dataset(MapDataset(data_dir, split=split), 1000)
        out[split] = retrieval(map_enc, traj, d, 1000)
        out[f"{split}_overlap_matcher"] = overlap_retrieval(d)
    return out


def main(argv: list[str] | None = None) -> int:
    """Print (and optionally write) the report; return the exit code."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("run_dir", type=Path)
    ap.add_argument("--data", type=Path, default=Path("data/small"))
    ap.add_argument("--out", type=Path, default=None)
    args = ap.parse_args(argv)
    out = report(args.run_dir, args.data)
    print(json.dumps(out, indent=1))
    if args.out is not None:
        write_json_atomic(args.out, out)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
