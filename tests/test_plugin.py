"""examples/plugin, installed as a package (`make test` installs it), works wherever a core
method does: listed by `fourcnet predictors` / `fourcnet planners`, run by `fourcnet run`, and
by a study's spawned workers and Ray workers, which know it only from its entry points."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
from pathlib import Path

import pytest

STUDY = """
[study]
name = "plugin"

[base]
robots = 2
record = false
max_time = 6.0
size = "8x8"
planner = "random-frontier"

[grid]
predictor = ["nearest-fill", "npe"]
seed = [0, 1]
"""


def fourcnet(*args: str, cwd: Path | None = None,
             timeout: float = 300) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "testbed.cli", *args], capture_output=True,
                          text=True, timeout=timeout, cwd=cwd)


@pytest.fixture(scope="module", autouse=True)
def installed() -> None:
    import importlib.metadata

    try:
        importlib.metadata.distribution("fourcnet-example-plugin")
    except importlib.metadata.PackageNotFoundError:
        pytest.fail("examples/plugin is not installed; `make test` installs it "
                    "(pip install -e examples/plugin)")


def test_the_plugin_is_listed_after_the_core() -> None:
    for kind, name in (("predictors", "nearest-fill"), ("planners", "random-frontier")):
        proc = fourcnet(kind)
        assert proc.returncode == 0, proc.stderr
        rows = [line.split() for line in proc.stdout.splitlines()[1:]]
        tiers = [r[1] for r in rows]
        assert [r for r in rows if r[0] == name][0][1:3] == ["plugin", "fourcnet-example-plugin"]
        assert tiers == sorted(tiers, key=["core", "experimental", "plugin"].index)


def test_an_unknown_name_lists_the_methods_and_the_plugin_package(tmp_path: Path) -> None:
    proc = fourcnet("run", "--predictor", "no-such-method", "--out", str(tmp_path))
    assert proc.returncode == 2
    assert "nearest-fill" in proc.stderr and "fourcnet-example-plugin" in proc.stderr
    assert "Traceback" not in proc.stderr


def _study(tmp_path: Path, *flags: str) -> list[dict[str, str]]:
    tmp_path.mkdir(parents=True, exist_ok=True)
    (tmp_path / "plugin.toml").write_text(STUDY)
    proc = fourcnet("study", str(tmp_path / "plugin.toml"), "--out", str(tmp_path / "out"),
                    *flags, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    with open(tmp_path / "out" / "plugin" / "results.csv", newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def two_workers(tmp_path_factory) -> tuple[Path, list[dict[str, str]]]:
    """The plugin study on two spawned workers: its folder and rows."""
    tmp = tmp_path_factory.mktemp("two")
    return tmp, _study(tmp, "--workers", "2")


def test_a_two_worker_study_runs_the_plugin_predictor_and_planner(two_workers) -> None:
    tmp_path, rows = two_workers
    assert len(rows) == 4 and {r["status"] for r in rows} == {"ok"}
    assert {r["predictor"] for r in rows} == {"nearest-fill", "npe"}
    for r in rows:
        summary = json.loads((tmp_path / "out" / "plugin" / r["trial"] / "summary.json")
                             .read_text())
        assert summary["predictor"] == r["predictor"]
        assert summary["planner"] == "random-frontier"
        assert float(r["team_coverage"]) > 0


def test_a_local_ray_study_gives_the_same_rows(two_workers, tmp_path: Path) -> None:
    on_ray = _study(tmp_path / "ray", "--ray", "auto")
    keep = ("trial", "status", "team_coverage")
    assert [{k: r[k] for k in keep} for r in on_ray] == [
        {k: r[k] for k in keep} for r in two_workers[1]]
