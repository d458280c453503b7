"""Recording on demand: ``fourcnet study --record N|all`` records finished trials by running
only those again (same trial id, same results), and ``fourcnet run --config config.json``
reruns a run from its own resolved config."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from testbed.app.cli import main
from testbed.app.run_cli import RunArgs, parse_trial_args
from testbed.app.worlds import trial_config
from testbed.core.config import load_config_file, to_dict
from testbed.core.runio import write_json_atomic
from testbed.world.presets import world_names

# One robot on a 6 x 6 m world for 3 simulated seconds: about 0.3 s a trial.
STUDY = """
[study]
name = "rec"

[base]
record = false
robots = 1
max_time = 3.0
log_period = 0.5
budget = "low"
terrain.size = [6.0, 6.0]
terrain.obstacles.fraction = 0.05

[grid]
predictor = ["npe", "oracle"]
seed = [0, 1]
"""


def _study(tmp_path: Path, *extra: str) -> int:
    path = tmp_path / "rec.toml"
    if not path.exists():
        path.write_text(STUDY)
    return main(["study", str(path), "--out", str(tmp_path / "out"), "--workers", "1",
                 "--no-progress", *extra])


def _coverage(folder: Path) -> dict[str, float]:
    """Return ``{trial folder: team coverage}`` of every finished trial of a study folder."""
    return {p.parent.name: json.loads(p.read_text())["team_coverage"]
            for p in folder.glob("*/summary.json")}


def _recorded(folder: Path) -> set[str]:
    return {p.parent.name for p in folder.glob("*/recording.rrd")}


def test_record_reruns_only_the_chosen_finished_trials_with_the_same_results(tmp_path, capsys):
    folder = tmp_path / "out" / "rec"
    assert _study(tmp_path) == 0
    stored = _coverage(folder)
    assert len(stored) == 4 and not _recorded(folder)
    claim = (folder / "study.json").read_text()

    # The first trial (seed 0) of each cell: the two finished seed-0 trials run again.
    capsys.readouterr()
    assert _study(tmp_path, "--record", "1") == 0
    out, err = capsys.readouterr()
    assert "ran 2 trials (0 failed, 2 of them finished trials run again" in out
    assert "skipped 2 finished" in out and "warning" not in err
    assert _recorded(folder) == {t for t in stored if t.endswith("__s0")}
    assert len(_recorded(folder)) == 2
    assert _coverage(folder) == stored  # same trial ids, same team coverage
    assert (folder / "study.json").read_text() == claim  # still the same study
    assert (folder / "map_sequence.png").is_file()

    # A stored summary that a rerun does not reproduce gives one warning line naming it.
    odd = next(t for t in stored if t.endswith("__s1"))
    summary = json.loads((folder / odd / "summary.json").read_text())
    write_json_atomic(folder / odd / "summary.json", summary | {"team_coverage": 99.5})
    assert _study(tmp_path, "--record", "all") == 0
    out, err = capsys.readouterr()
    assert "ran 2 trials" in out and "skipped 2 finished" in out
    warning = [ln for ln in err.splitlines() if "warning" in ln]
    assert len(warning) == 1 and odd in warning[0] and "99.5" in warning[0]
    assert _recorded(folder) == set(stored)
    assert _coverage(folder) == stored  # the folder holds the rerun

    # Everything recorded: nothing runs.
    assert _study(tmp_path, "--record", "all") == 0
    assert "ran 0 trials (0 failed), skipped 4 finished" in capsys.readouterr().out


def test_record_runs_unfinished_trials_in_scope_with_recording(tmp_path, capsys):
    folder = tmp_path / "out" / "rec"
    assert _study(tmp_path, "--record", "1", "--only", "predictor=npe") == 0
    assert "ran 2 trials (0 failed)" in capsys.readouterr().out
    assert sorted(_coverage(folder)) == ["npe__sparse-6x6__r1__opposite__low__s0",
                                         "npe__sparse-6x6__r1__opposite__low__s1"]
    assert _recorded(folder) == {"npe__sparse-6x6__r1__opposite__low__s0"}
    config = json.loads((folder / "npe__sparse-6x6__r1__opposite__low__s0" / "config.json")
                        .read_text())
    assert config["record"] is True  # the recorded run's own config says so


@pytest.mark.parametrize("value", ["-1", "0", "foo", "1.5"])
def test_bad_record_values_exit_2_with_one_line(tmp_path, capsys, value):
    assert _study(tmp_path, "--record", value) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and f"--record {value}" in err[0] and "all" in err[0]
    assert not (tmp_path / "out").exists()


def _npz_world(path: Path) -> Path:
    rng = np.random.default_rng(0)
    heights = (0.2 * rng.random((40, 50))).astype(np.float32)
    mask = np.zeros((40, 50), bool)
    mask[10:14, 5:30] = True
    np.savez(path, heights=heights, obstacles=mask, resolution=np.float64(0.1))
    return path


def test_config_json_gives_back_the_same_trial_config(tmp_path):
    world = str(_npz_world(tmp_path / "yard.npz"))
    configs = [trial_config({"world": w}) for w in world_names()]
    configs += [trial_config({"world": "garden", "terrain": {"file": world}, "seed": 3}),
                trial_config({"sim": {"comms": {"csp": 0.25}}, "budget_energy": 7.5})]
    for i, cfg in enumerate(configs):
        path = tmp_path / f"c{i}" / "config.json"
        path.parent.mkdir()
        write_json_atomic(path, to_dict(cfg))  # as a trial writes it
        back = parse_trial_args(RunArgs, ["--config", str(path)], "fourcnet run")[1]
        assert back == cfg and back.trial_id == cfg.trial_id
        assert trial_config(load_config_file(path, "--config")) == cfg


def test_run_config_json_reproduces_the_run(tmp_path, capsys):
    flags = ["--terrain.size", "6", "6", "--robots", "1", "--max-time", "3", "--predictor",
             "npe", "--seed", "2", "--no-record", "--no-progress"]
    assert main(["run", *flags, "--out", str(tmp_path / "a")]) == 0
    (first,) = (tmp_path / "a" / "default").iterdir()
    assert main(["run", "--config", str(first / "config.json"), "--no-progress", "--out",
                 str(tmp_path / "b")]) == 0
    again = tmp_path / "b" / "default" / first.name  # the same trial id
    a, b = (json.loads((d / "summary.json").read_text()) for d in (first, again))
    assert a["team_coverage"] == b["team_coverage"] and a["trial_id"] == b["trial_id"]
    assert json.loads((again / "config.json").read_text()) == json.loads(
        (first / "config.json").read_text())


def test_bad_config_json_exits_2_naming_the_file_and_line(tmp_path, capsys):
    path = tmp_path / "config.json"
    path.write_text('{\n  "seed": 1,\n  "robots": 2,\n}\n')
    assert main(["run", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and str(path) in err[0] and "line 4" in err[0]
    path.write_text('{"seed": "one"}')
    assert main(["run", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    assert "TrialConfig.seed" in capsys.readouterr().err
