"""Data presets, size estimate, and the ``data`` commands (typed flags, one-line errors)."""

from __future__ import annotations

from pathlib import Path

import pytest

from predictor.data import DataPreset
from predictor.data.cli import GenerateArgs, main
from predictor.presets import PRESETS
from testbed.core.cli import parse
from testbed.core.config import ConfigError, from_dict, to_dict
from tests.predictor.data.conftest import TINY


def test_data_presets_and_errors() -> None:
    with pytest.raises(ConfigError, match="shard_size"):
        DataPreset(name="x", cells=32, count=10, shard_size=5, samples_per_map=2)
    with pytest.raises(ConfigError, match="coverage_max"):
        DataPreset(name="x", cells=32, count=10, coverage_min=0.5, coverage_max=0.2)
    for p in PRESETS.values():  # what a manifest stores reads back as the same preset
        assert from_dict(DataPreset, to_dict(p.data)) == p.data


def test_expected_size_is_close(tiny_dir: Path) -> None:
    files = [p for p in tiny_dir.rglob("*") if p.is_file()]
    actual = sum(p.stat().st_size for p in files)
    assert 0.75 * actual <= TINY.expected_bytes() <= 1.25 * actual


def test_cli_generate_and_info(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "small8"
    args = ["generate", "--preset", "small", "--count", "8", "--out", str(out)]
    assert main([*args, "--workers", "1", "--seed", "2", "--no-progress"], "fourcnet data") == 0
    assert main(["info", str(out)], "fourcnet data") == 0
    text = capsys.readouterr().out
    assert "small: 64 x 64 cells" in text and "8 (train" in text
    ns = parse(GenerateArgs, ["--out", "x", "--no-resume"], prog="fourcnet data generate")
    assert ns.preset == "small" and ns.resume is False and ns.count is None
    assert ns.out == Path("x") and ns.progress is True


def test_cli_help_is_typed_and_mistakes_are_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as exit_:
        main(["generate", "--help"], "fourcnet data")
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "--preset {small,paper}" in text and "--resume, --no-resume" in text
    assert "--count {None}|INT" in text and "(required)" in text  # --out has no default
    assert main(["--help"], "fourcnet data") == 0
    listing = capsys.readouterr().out
    assert all(f"  {c} " in listing for c in ("generate", "predicted", "info"))
    for argv, needle in (
        (["sample"], "invalid choice 'sample'"),
        ([], "give a command"),
        (["generate", "--preset", "huge", "--out", "x"], None),
        (["info"], "required"),
    ):
        try:
            main(argv, "fourcnet data")
        except SystemExit as exc:
            assert exc.code == 2, argv
            err = capsys.readouterr().err.strip().splitlines()
            assert len(err) == 1 and needle in err[0], (argv, err)
        except ConfigError as exc:  # a bad value: the fourcnet command prints it, exit 2
            assert needle is None and "huge" in str(exc) and "small, paper" in str(exc)
        else:
            raise AssertionError(f"{argv} was accepted")
