"""Presets, size estimate, and the ``data`` commands."""

from __future__ import annotations

import argparse
from pathlib import Path

import pytest

from predictor.data import PRESETS, DataPreset, get_preset
from predictor.data.cli import add_data_commands, main
from testbed.core.config import ConfigError, from_dict, to_dict
from tests.predictor.data.conftest import TINY


def test_presets_and_errors() -> None:
    assert get_preset("small").cells == 64 and get_preset("small").count == 10_000
    assert get_preset("paper").cells == 224 and get_preset("paper").count == 75_000
    assert get_preset("small").resolution == 15.0 / 64
    with pytest.raises(ValueError, match="small, paper"):
        get_preset("huge")
    with pytest.raises(ConfigError, match="shard_size"):
        DataPreset(name="x", cells=32, count=10, shard_size=5, samples_per_map=2)
    with pytest.raises(ConfigError, match="coverage_max"):
        DataPreset(name="x", cells=32, count=10, coverage_min=0.5, coverage_max=0.2)
    for p in PRESETS.values():
        assert from_dict(DataPreset, to_dict(p)) == p


def test_expected_size_is_close(tiny_dir: Path) -> None:
    files = [p for p in tiny_dir.rglob("*") if p.is_file()]
    actual = sum(p.stat().st_size for p in files)
    assert 0.75 * actual <= TINY.expected_bytes() <= 1.25 * actual


def test_cli_generate_and_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "small8"
    args = ["data", "generate", "--preset", "small", "--count", "8", "--out", str(out)]
    assert main([*args, "--workers", "1", "--seed", "2", "--no-progress"]) == 0
    assert main(["data", "info", str(out)]) == 0
    text = capsys.readouterr().out
    assert "small: 64 x 64 cells" in text and "8 (train" in text
    assert main(["data", "info", str(tmp_path / "nothing")]) == 2  # a user error (issue 13)
    p = argparse.ArgumentParser()
    add_data_commands(p.add_subparsers(dest="command"))
    ns = p.parse_args(["data", "generate", "--out", "x", "--no-resume"])
    assert ns.preset == "small" and ns.no_resume and ns.count is None
