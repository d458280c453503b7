"""Storage: exact round trip, memory maps, hash checks, resume, and clear errors."""

from __future__ import annotations

import json
import os
from pathlib import Path

import numpy as np
import pytest

from predictor.data import DatasetError, MapDataset, describe, generate, make_map_samples
from predictor.data.store import MANIFEST, val_test_maps
from tests.predictor.data.conftest import SEED, TINY


def test_samples_round_trip_exactly(tiny_all: MapDataset) -> None:
    for g in (0, 5, 11):
        want = make_map_samples(TINY, SEED, g // TINY.samples_per_map)[g % TINY.samples_per_map]
        got = tiny_all[g]
        assert set(got) == set(want)
        for k, v in want.items():
            np.testing.assert_array_equal(got[k], v, err_msg=k)


def test_batch_images_and_memory_maps(tiny_dir: Path) -> None:
    ds = MapDataset(tiny_dir, split="train")
    idx = np.array([3, 0, len(ds) - 1])
    b = ds.batch(idx)
    for j, i in enumerate(idx):
        for k, v in ds[int(i)].items():
            np.testing.assert_array_equal(b[k][j], v, err_msg=k)
    assert b["observed"].dtype == bool and b["trajectories"].shape == (3, 3, 32, 32)
    im = ds.images(idx, csp=0.5)
    assert all(v.dtype in (np.float32, np.bool_) for v in im.values())
    np.testing.assert_allclose(im["truth_image"], b["truth"] / 255.0, atol=1e-7)
    np.testing.assert_array_equal(im["observed_image"], im["truth_image"] * b["observed"])
    np.testing.assert_array_equal(im["trajectory"], b["trajectories"][:, 1])
    np.testing.assert_array_equal(ds.trajectory(idx, 0.25), b["trajectories"][:, 0])
    assert isinstance(ds._shard(0)["truth"], np.memmap)
    with pytest.raises(ValueError, match="CSP 0.7"):
        ds.images(idx, csp=0.7)
    assert [s["map_id"] for s in ds] == ds.batch(np.arange(len(ds)))["map_id"].tolist()


def test_corrupt_shard_names_the_file_and_resume_repairs_it(tiny_copy: Path) -> None:
    victim = tiny_copy / "shard-00001" / "truth.npy"
    raw = bytearray(victim.read_bytes())
    raw[-7] ^= 0xFF
    victim.write_bytes(bytes(raw))
    with pytest.raises(DatasetError) as err:
        MapDataset(tiny_copy)
    assert str(victim) in str(err.value) and "regenerate" in str(err.value)
    MapDataset(tiny_copy, verify=False)  # opening unchecked still works
    generate(tiny_copy, TINY, seed=SEED, workers=1, progress=False)
    assert len(MapDataset(tiny_copy, split="all")) == TINY.count


def test_resume_keeps_finished_shards_and_rewrites_a_deleted_one(tiny_copy: Path) -> None:
    before = {p.parent.name: p.stat().st_mtime_ns for p in tiny_copy.glob("shard-*/truth.npy")}
    old = json.loads((tiny_copy / MANIFEST).read_text())
    for p in (tiny_copy / "shard-00002").iterdir():
        p.unlink()
    (tiny_copy / "shard-00002").rmdir()
    new = generate(tiny_copy, TINY, seed=SEED, workers=1, progress=False)
    after = {p.parent.name: p.stat().st_mtime_ns for p in tiny_copy.glob("shard-*/truth.npy")}
    assert after["shard-00000"] == before["shard-00000"]
    assert after["shard-00001"] == before["shard-00001"]
    assert new["shards"] == old["shards"]
    generate(tiny_copy, TINY, seed=SEED, workers=1, resume=False, progress=False)
    again = {p.parent.name: p.stat().st_mtime_ns for p in tiny_copy.glob("shard-*/truth.npy")}
    assert again["shard-00000"] != before["shard-00000"]


def test_missing_manifest_or_version_mismatch_names_the_path(tiny_copy: Path) -> None:
    mpath = tiny_copy / MANIFEST
    m = json.loads(mpath.read_text())
    m["version"] = "fourcnet-data/0"
    mpath.write_text(json.dumps(m))
    with pytest.raises(DatasetError, match="generator version") as err:
        MapDataset(tiny_copy)
    assert str(mpath) in str(err.value)
    os.remove(mpath)
    with pytest.raises(DatasetError, match="not found") as err:
        MapDataset(tiny_copy)
    assert str(mpath) in str(err.value)


def test_describe_and_split_argument(tiny_dir: Path) -> None:
    text = describe(tiny_dir)
    assert "tiny" in text and "12 (train" in text and "3," in text
    with pytest.raises(ValueError, match="split must be one of train, val, test"):
        MapDataset(tiny_dir, split="validation")
    with pytest.raises(IndexError):
        MapDataset(tiny_dir, split="test", verify=False)[100]


def test_val_and_test_split_the_held_out_maps(tiny_dir: Path) -> None:
    held = MapDataset(tiny_dir, split="heldout", verify=False)
    val = MapDataset(tiny_dir, split="val", verify=False)
    test = MapDataset(tiny_dir, split="test", verify=False)
    train = MapDataset(tiny_dir, split="train", verify=False)
    assert len(val) + len(test) == len(held) == held.manifest["counts"]["test"]
    assert len(train) + len(held) == held.manifest["counts"]["total"]
    assert not set(val.map_ids[val.global_indices]) & set(test.map_ids[test.global_indices])
    v, t = val_test_maps([9, 2, 5, 7, 1])
    assert v.tolist() == [2, 7] and t.tolist() == [1, 5, 9]
