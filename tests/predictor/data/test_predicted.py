"""D_PM: a predictor's maps stored beside their source dataset."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from predictor.base import NonPredictive
from predictor.data import DatasetError, MapDataset, generate_predicted


def test_non_predictive_keeps_observed_cells(tiny_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "dpm"
    m = generate_predicted(tiny_dir, NonPredictive(), out, batch_size=3, progress=False)
    assert m["predictor"] == {"name": "npe", "threshold": 0.8, "csp": 1.0}
    test = MapDataset(out, split="test")
    src = MapDataset(tiny_dir, split="test")
    assert len(test) == len(src)
    b = test.batch(np.arange(len(test)))
    np.testing.assert_array_equal(b["truth"], src.batch(np.arange(len(src)))["truth"])
    obs = b["observed"]
    np.testing.assert_array_equal(b["predicted"][obs], b["truth"][obs])
    assert (b["predicted"][~obs] < 204).all()  # NPE never predicts an obstacle
    im = test.images([0])
    assert im["predicted_image"].shape == (1, 32, 32)
    # A rerun keeps the intact shards; a damaged one is named on open.
    mtime = (out / "shard-00000" / "predicted.npy").stat().st_mtime_ns
    generate_predicted(tiny_dir, NonPredictive(), out, progress=False)
    assert (out / "shard-00000" / "predicted.npy").stat().st_mtime_ns == mtime
    victim = out / "shard-00001" / "predicted.npy"
    raw = bytearray(victim.read_bytes())
    raw[-1] ^= 1
    victim.write_bytes(bytes(raw))
    with pytest.raises(DatasetError, match=str(victim)):
        MapDataset(out)
