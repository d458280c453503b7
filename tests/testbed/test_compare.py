"""`fourcnet compare`: two studies' results.csv, trial by trial."""

from __future__ import annotations

import shutil
from pathlib import Path

from testbed.app.catalog_cli import main_compare

REFERENCE = Path(__file__).parents[1] / "reference" / "table2.csv"


def test_the_same_results_compare_equal(capsys) -> None:
    assert main_compare([str(REFERENCE), str(REFERENCE)]) == 0
    assert "54 shared trials, 0 difference(s)" in capsys.readouterr().out


def test_a_changed_coverage_is_named_and_fails(tmp_path: Path, capsys) -> None:
    lines = REFERENCE.read_text().splitlines()
    row = lines[5].split(",")
    row[7] = f"{float(row[7]) + 0.0001:.4f}"
    lines[5] = ",".join(row)
    (tmp_path / "results.csv").write_text("\n".join(lines) + "\n")
    assert main_compare([str(REFERENCE), str(tmp_path)]) == 1
    out = capsys.readouterr().out
    assert f"{row[14]}: team_coverage" in out and "1 difference(s)" in out
    # Within a tolerance it is equal.
    assert main_compare([str(REFERENCE), str(tmp_path), "--tolerance", "0.001"]) == 0


def test_a_missing_trial_fails_unless_allowed(tmp_path: Path) -> None:
    lines = REFERENCE.read_text().splitlines()
    (tmp_path / "results.csv").write_text("\n".join(lines[:-1]) + "\n")
    assert main_compare([str(REFERENCE), str(tmp_path)]) == 1
    assert main_compare([str(REFERENCE), str(tmp_path), "--no-require-all"]) == 0


def test_an_unreadable_file_is_a_user_error(tmp_path: Path) -> None:
    from testbed.app.cli import main

    shutil.copy(REFERENCE, tmp_path / "a.csv")
    assert main(["compare", str(tmp_path / "a.csv"), str(tmp_path / "missing")]) == 2
