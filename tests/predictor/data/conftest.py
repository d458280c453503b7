"""Shared fixtures: one tiny dataset (32 x 32 cells, 12 samples, 3 shards) per test session."""

from __future__ import annotations

import shutil
from pathlib import Path

import pytest

from predictor.data import DataPreset, MapDataset, generate

TINY = DataPreset(
    name="tiny",
    cells=32,
    world_size=7.5,  # same 0.234 m cells as the small preset, a quarter of the area
    count=12,
    shard_size=4,
    samples_per_map=2,
)
SEED = 3


@pytest.fixture(scope="session")
def tiny_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Return a generated tiny dataset made with two worker processes (do not modify it)."""
    out = tmp_path_factory.mktemp("data") / "tiny"
    generate(out, TINY, seed=SEED, workers=2, progress=False)
    return out


@pytest.fixture(scope="session")
def tiny_all(tiny_dir: Path) -> MapDataset:
    """Return the tiny dataset opened with split "all"."""
    return MapDataset(tiny_dir, split="all")


@pytest.fixture()
def tiny_copy(tiny_dir: Path, tmp_path: Path) -> Path:
    """Return a private copy of the tiny dataset that a test may damage."""
    dst = tmp_path / "copy"
    shutil.copytree(tiny_dir, dst)
    return dst
