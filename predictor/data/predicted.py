"""The predicted-map dataset D_PM (paper Section V): a predictor's output for every sample.

The paper trains the confidence network on pairs of predicted and ground-truth maps, the
predictions made by the MPN from partial maps of D_MT. `generate_predicted` runs any
predictor behind the project's interface (`predictor.base.Predictor`) over every sample of a
map-trajectory dataset and stores the predicted image as uint8 (round(255 * image)) in
shards that mirror the source's one to one. Inputs per sample:

- observed image = truth / 255 * observed mask (unobserved cells 0), float32;
- mask = the observed mask;
- trajectories = the trajectory image at CSP `csp` (default 1.0: no dropout, the paper's
  D_PM pairs each prediction with "the corresponding" trajectory of D_MT).

The output directory holds only ``predicted.npy`` per shard; `MapDataset` opens it joined
with its source (a relative path and the source manifest's sha256 in the manifest), so the
split, truth and trajectories come from the source and never diverge from it.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path
from typing import Any

import numpy as np
from tqdm import tqdm

from predictor.base import Predictor
from predictor.data.store import (
    GENERATOR_VERSION,
    KIND_MAP,
    KIND_PREDICTED,
    MANIFEST,
    PREDICTED_FIELDS,
    MapDataset,
    ShardWriter,
    check_shard,
    remove_stale_temporaries,
    sha256_file,
    shard_table,
    write_json_atomic,
)


def quantise(image: np.ndarray) -> np.ndarray:
    """Return float images in [0, 1] as uint8 round(255 * image) (clipped)."""
    return np.rint(255.0 * np.clip(np.asarray(image, dtype=np.float32), 0.0, 1.0)).astype(np.uint8)


def generate_predicted(
    dataset: MapDataset | str | Path,
    predictor: Predictor,
    out_dir: str | Path,
    batch_size: int = 32,
    progress: bool = True,
    csp: float = 1.0,
    resume: bool = True,
) -> dict:
    """Return the manifest after writing `predictor`'s maps for every sample into `out_dir`.

    `dataset` is a map-trajectory dataset (path or `MapDataset`; all its samples are used,
    whatever split it was opened with). Shards already written for the same source, predictor
    name and `csp` and still intact are kept when `resume` is set.
    """
    if batch_size < 1:
        raise ValueError(f"batch_size must be >= 1, got {batch_size}")
    src_path = Path(dataset.path if isinstance(dataset, MapDataset) else dataset)
    if isinstance(dataset, MapDataset) and dataset.split == "all":
        src = dataset
    else:
        src = MapDataset(src_path, split="all", verify=not isinstance(dataset, MapDataset))
    if src.kind != KIND_MAP:
        raise ValueError(f"{src_path} is a {src.kind} dataset; give a map-trajectory dataset")
    src.csp_index(csp)  # fails early, naming the CSPs the source has
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    if out.resolve() == src.path.resolve():
        raise ValueError(f"out_dir {out} is the source dataset; choose another directory")
    src_sha = sha256_file(src.path / MANIFEST)
    name = str(getattr(predictor, "name", type(predictor).__name__))
    key_text = json.dumps(
        {"version": GENERATOR_VERSION, "source": src_sha, "predictor": name, "csp": csp},
        sort_keys=True,
    )
    key = hashlib.sha256(key_text.encode()).hexdigest()
    remove_stale_temporaries(out)
    (out / MANIFEST).unlink(missing_ok=True)
    shards = src.manifest["shards"]
    records: list[dict[str, Any]] = []
    with tqdm(
        total=sum(s["count"] for s in shards), unit="sample", desc="predict", disable=not progress
    ) as bar:
        for s in shards:
            expect = {"key": key, "index": s["index"], "start": s["start"], "count": s["count"]}
            rec = check_shard(out / s["name"], expect) if resume else None
            if rec is None:
                rec = _predict_shard(src, predictor, out, s, key, batch_size, csp)
            records.append(rec)
            bar.update(s["count"])
    thresholds = {float(r["threshold"]) for r in records}
    if len(thresholds) != 1:
        raise ValueError(f"predictor {name!r} returned several thresholds {sorted(thresholds)}")
    manifest = _manifest(src, out, records, name, thresholds.pop(), csp, src_sha)
    manifest["key"] = key
    write_json_atomic(out / MANIFEST, manifest)
    return manifest


def _predict_shard(
    src: MapDataset,
    predictor: Predictor,
    out: Path,
    shard: dict,
    key: str,
    batch_size: int,
    csp: float,
) -> dict:
    """Return the record of one predicted shard after predicting and writing it."""
    writer = ShardWriter(PREDICTED_FIELDS, shard["count"], src.cells)
    threshold = None
    for b0 in range(0, shard["count"], batch_size):
        idx = np.arange(shard["start"] + b0, shard["start"] + min(b0 + batch_size, shard["count"]))
        x = src.images(idx, csp=csp)
        pred = predictor.predict(x["observed_image"], x["mask"], x["trajectory"])
        image = np.asarray(pred.image)
        if image.shape != x["mask"].shape:
            raise ValueError(
                f"predictor returned images of shape {image.shape} for inputs {x['mask'].shape}"
            )
        if threshold is not None and float(pred.threshold) != threshold:
            raise ValueError(f"predictor changed its threshold within shard {shard['name']}")
        threshold = float(pred.threshold)
        writer.add_batch({"predicted": quantise(image)})
    meta = {"key": key, "index": shard["index"], "start": shard["start"], "threshold": threshold}
    return writer.write(out, shard["name"], meta)


def _manifest(
    src: MapDataset,
    out: Path,
    records: list[dict],
    name: str,
    threshold: float,
    csp: float,
    src_sha: str,
) -> dict:
    """Return the manifest of a predicted-map dataset."""
    m = src.manifest
    return {
        "format": "fourcnet-dataset",
        "kind": KIND_PREDICTED,
        "version": GENERATOR_VERSION,
        "preset": m["preset"],
        "seed": m["seed"],
        "counts": m["counts"],
        "split": m["split"],
        "source": {
            "path": os.path.relpath(src.path.resolve(), out.resolve()),
            "manifest_sha256": src_sha,
        },
        "predictor": {"name": name, "threshold": threshold, "csp": csp},
        **shard_table(PREDICTED_FIELDS, records, out),
        "regenerate": (
            f"generate_predicted({str(src.path)!r}, <predictor {name!r}>, {str(out)!r}, csp={csp})"
        ),
    }
