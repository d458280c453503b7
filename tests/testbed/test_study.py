"""Studies: grid expansion and checks, resumable runs, failures, kills, report, Ray."""

from __future__ import annotations

import csv
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from scipy import stats as sps

from testbed.app.study import StudyRun, expand, load_study, parse_only, run_study
from testbed.app.study import spec as st
from testbed.app.study.report import table_markdown
from testbed.core.config import ConfigError
from testbed.world.physics import PhysicsDivergence

ROOT = Path(__file__).resolve().parents[2]
# Tiny, fast trials (about 0.4 s each): 6 x 6 m, 2 robots, low budget, a few obstacles.
BASE = """
[base]
record = false
max_time = 5.0
log_period = 0.2
budget = "low"
terrain.size = [6.0, 6.0]
terrain.obstacles.fraction = 0.05
"""


def write_study(
    tmp_path: Path,
    grid: str,
    *,
    name: str = "tiny",
    reference: str = "oracle",
    base: str = BASE + "robots = 2\n",
    head: str = "",
) -> Path:
    path = tmp_path / f"{name}.toml"
    ref = f'reference = "{reference}"\n' if reference else ""
    path.write_text(f'[study]\nname = "{name}"\n{ref}{head}\n{base}\n[grid]\n{grid}\n')
    return path


def read_csv(path: Path) -> list[dict[str, str]]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def summaries(folder: Path) -> dict[str, bytes]:
    return {p.parent.name: p.read_bytes() for p in folder.glob("*/summary.json")}


def test_expansion_only_and_folder_names(tmp_path, monkeypatch):
    base = BASE.replace("terrain.size = [6.0, 6.0]\n", "")
    path = write_study(
        tmp_path,
        base=base,
        grid="""
predictor = ["npe", "oracle"]
size = ["6x6", [8, 8]]
"sim.comms.csp" = [0.5, 1.0]
robots = [2, 3]
seed = [0, 1, 2]
""",
    )
    study = load_study(path)
    specs = expand(study, tmp_path / "out")
    assert len(specs) == 2 * 2 * 2 * 2 * 3
    ids = [s.cell_id for s in specs]
    assert len(set(ids)) == len(ids)  # csp is not in the trial id, yet every cell has a folder
    assert ids[0] == "npe__sparse-6x6__r2__opposite__low__s0__csp-0.5"
    assert {s.folder.parent for s in specs} == {(tmp_path / "out" / "tiny").resolve()}
    last = specs[-1]
    assert last.config["terrain"]["size"] == [8.0, 8.0]
    assert last.config["sim"]["comms"]["csp"] == 1.0 and last.config["study"] == "tiny"
    assert st.row_of(last, None)["size"] == "8x8"

    only = parse_only(["predictor=oracle", "seed=0,2", "sim.comms.csp=1", "size=8x8"])
    sub = expand(study, tmp_path / "out", only)
    assert len(sub) == 1 * 1 * 1 * 2 * 2
    assert {s.config["predictor"] for s in sub} == {"oracle"}
    assert {s.config["seed"] for s in sub} == {0, 2}
    assert {s.cell_id for s in sub} <= set(ids)

    # Were csp spelled by the trial id, two cells would share a folder: refused up front.
    monkeypatch.setattr(st, "ENCODED", (*st.ENCODED, "sim.comms.csp"))
    with pytest.raises(ConfigError, match="both make trial folder"):
        expand(study, tmp_path / "out")


@pytest.mark.parametrize(
    ("head", "grid", "base", "match"),
    [
        ("", "seed = [0]\n[grids]\nx = 1", None, r"unknown table \[grids\]"),
        ("refrence = 'npe'\n", "seed = [0]", None, r"unknown key \[study\] refrence"),
        ("", '"sim.comms.cps" = [0.5]', None, r"\[grid\] sim.comms.cps = 0.5: unknown config key"),
        (
            "",
            'budget = ["low", "huge"]',
            BASE.replace('budget = "low"\n', ""),
            r"\[grid\] budget = huge: TrialConfig.budget",
        ),
        ("", "seed = 0", None, "non-empty list"),
        ("", "seed = [0, 0]", None, "value 0 is listed twice"),
        ("", "robots = [2, 3]", None, r"\[grid\] robots: also set in \[base\]"),
        (
            'reference = "4cnet"\n',
            'predictor = ["npe"]',
            None,
            r"reference = '4cnet' is not one of the methods \(npe\)",
        ),
        (
            "",
            "seed = [0]",
            BASE.replace("max_time = 5.0", "max_time = -1.0"),
            r"\[base\]: .*max_time",
        ),
        ("", 'size = ["6x"]', BASE.replace("terrain.size = [6.0, 6.0]\n", ""), "'WxH'"),
    ],
)
def test_bad_study_files_name_the_file_and_key(tmp_path, head, grid, base, match):
    kw = {} if base is None else {"base": base}
    path = write_study(tmp_path, grid, head=head, reference="", **kw)
    with pytest.raises(ConfigError, match=match) as err:
        expand(load_study(path), tmp_path / "out")
    assert str(path) in str(err.value)


def test_bad_only_names_the_axis_and_values(tmp_path):
    study = load_study(write_study(tmp_path, 'predictor = ["npe", "oracle"]\nseed = [0, 1]'))
    with pytest.raises(ConfigError, match="not a grid axis.*axes: predictor, seed"):
        expand(study, tmp_path, parse_only(["layout=center"]))
    with pytest.raises(ConfigError, match="seed=7: not in the grid.*values: 0, 1"):
        expand(study, tmp_path, parse_only(["seed=7"]))
    with pytest.raises(ConfigError, match="AXIS=V1,V2"):
        parse_only(["seed"])


def test_study_runs_resumes_and_writes_the_report(tmp_path):
    path = write_study(tmp_path, 'predictor = ["npe", "oracle", "inpaint"]\nseed = [0, 1, 2, 3, 4]')
    study = load_study(path)
    out = tmp_path / "out"
    first = run_study(study, out, only=parse_only(["seed=0,1"]))
    assert (first.ran, first.skipped, first.failed) == (6, 0, 0)
    folder = out / "tiny"
    kept = summaries(folder)
    assert len(kept) == 6 and len(read_csv(folder / "results.csv")) == 6

    second = run_study(study, out)
    assert (second.ran, second.skipped) == (9, 6)
    after = summaries(folder)
    assert {k: after[k] for k in kept} == kept  # resumed, not rerun
    assert run_study(study, out).ran == 0

    rows = read_csv(folder / "results.csv")
    assert list(rows[0])[:8] == [
        "predictor",
        "world",
        "size",
        "budget",
        "layout",
        "seed",
        "status",
        "team_coverage",
    ]
    assert {"sweep_limit", "wall_s", "error", "trial"} <= set(rows[0])
    assert len(rows) == 15 and {r["status"] for r in rows} == {"ok"}
    assert {r["size"] for r in rows} == {"6x6"}
    for r in rows:
        summary = json.loads((folder / r["trial"] / "summary.json").read_text())
        assert float(r["team_coverage"]) == pytest.approx(summary["team_coverage"], rel=1e-5)
        assert 0 < float(r["team_coverage"]) <= 100
        assert int(r["exchanges"]) == sum(b["exchanges"] for b in summary["robots"])

    table = (folder / "table.md").read_text()
    assert "| world | size | budget | npe | oracle | inpaint |" in table
    cov = [float(r["team_coverage"]) for r in rows if r["predictor"] == "npe"]
    assert f"{np.mean(cov):.1f} ± {np.std(cov, ddof=1):.1f} (n=5)" in table
    assert "| all | 5 |" in table and "oracle vs npe" in table
    assert "## Trajectory exchanges (per trial, summed over the robots)" in table
    assert "skipped: no trial of this study was recorded" in table
    for png in ("coverage_energy.png", "budget_bars.png"):
        assert (folder / png).stat().st_size > 5000
    assert not list(folder.rglob("*.tmp")) and not (folder / ".running").exists()
    assert (folder / "study.toml").read_text() == path.read_text()

    # Finished trials copied in from a study of another name but the same settings count as
    # finished: the study name places a trial's folder and changes nothing in it.
    other = path.with_name("renamed.toml")
    other.write_text(path.read_text().replace('name = "tiny"', 'name = "renamed"'))
    shutil.copytree(folder, out / "renamed")  # each config.json still says study "tiny"
    copied = run_study(load_study(other), out)
    assert (copied.ran, copied.skipped) == (0, 15)
    assert len(read_csv(out / "renamed" / "results.csv")) == 15

    # Finished trials that ran with other settings are never mixed into the table.
    path.write_text(path.read_text().replace("max_time = 5.0", "max_time = 4.0"))
    with pytest.raises(ConfigError, match="15 finished trials .*other settings.*max_time"):
        run_study(load_study(path), out)


def test_table_statistics_match_scipy(tmp_path):
    path = write_study(tmp_path, 'predictor = ["npe", "oracle", "inpaint"]\nseed = [0, 1, 2]')
    study = load_study(path)
    specs = expand(study, tmp_path / "out")
    rng = np.random.default_rng(0)
    cov = {m: rng.normal(mu, 3, 6) for m, mu in (("npe", 40), ("oracle", 50), ("inpaint", 42))}
    rows = []
    for budget in ("low", "high"):
        for k, spec in enumerate(specs):
            seed = spec.config["seed"] + (3 if budget == "high" else 0)
            row = st.row_of(spec, {"team_coverage": cov[spec.config["predictor"]][seed]})
            row["budget"] = budget
            row["trial"] += f"_{budget}_{k}"
            rows.append(row)
    rows[0] = {**rows[0], "status": "failed", "team_coverage": None, "error": "Boom: x"}
    run = StudyRun(study, tmp_path, specs * 2, rows)
    table = table_markdown(run)
    # Blocks: (budget, seed); the failed npe trial (low, seed 0) drops its block.
    keep = [1, 2, 3, 4, 5]
    cols = np.stack([cov[m][keep] for m in ("npe", "oracle", "inpaint")])
    p_friedman = sps.friedmanchisquare(*cols).pvalue
    p_npe = min(1.0, 2 * sps.wilcoxon(cols[1], cols[0]).pvalue)
    assert f"| all | 5 | {p_friedman:.3g} | {p_npe:.3g} |" in table
    assert "(n=2, 1 failed)" in table and "- `" in table and "Boom: x" in table


def test_failed_trial_is_recorded_and_the_study_goes_on(tmp_path, monkeypatch):
    from testbed.app import trial as trial_mod

    path = write_study(tmp_path, 'predictor = ["npe", "oracle"]\nseed = [0, 1]')
    study = load_study(path)
    real_run = trial_mod.Trial.run

    def diverging(self, *a, **kw):
        if self.cfg.predictor == "npe" and self.cfg.seed == 1:
            raise PhysicsDivergence("MuJoCo warning BADQACC at t = 1.2 s")
        return real_run(self, *a, **kw)

    monkeypatch.setattr(trial_mod.Trial, "run", diverging)
    run = run_study(study, tmp_path / "out")
    assert (run.ran, run.failed) == (4, 1)
    bad = next(r for r in run.rows if r["status"] == "failed")
    assert bad["error"] == "PhysicsDivergence: MuJoCo warning BADQACC at t = 1.2 s"
    assert bad["team_coverage"] is None and bad["trial"].startswith("npe__")
    assert bad["trial"].endswith("__s1")
    folder = tmp_path / "out" / "tiny"
    assert "BADQACC" in (folder / bad["trial"] / "error.txt").read_text()
    assert not (folder / bad["trial"] / "summary.json").exists()
    assert sum(r["status"] == "failed" for r in read_csv(folder / "results.csv")) == 1
    table = (folder / "table.md").read_text()
    assert "1 failed" in table and "## Failed trials" in table

    monkeypatch.setattr(trial_mod.Trial, "run", real_run)
    again = run_study(study, tmp_path / "out")
    assert (again.ran, again.skipped, again.failed) == (1, 3, 0)  # only the failed one reran


def test_killed_study_keeps_finished_trials_and_resumes(tmp_path):
    path = write_study(tmp_path, 'predictor = ["npe", "oracle"]\nseed = [0, 1, 2, 3]')
    out = tmp_path / "out"
    folder = out / "tiny"
    cmd = [
        sys.executable,
        "-m",
        "testbed.app.cli",
        "study",
        str(path),
        "--out",
        str(out),
        "--workers",
        "2",
        "--no-progress",
    ]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
    try:
        deadline = time.monotonic() + 90
        while not summaries(folder) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        assert proc.poll() is None, proc.stderr.read().decode()
    finally:
        proc.kill()
        proc.wait()
    time.sleep(0.5)
    kept = summaries(folder)
    assert 1 <= len(kept) < 8
    time.sleep(0.5)
    assert summaries(folder) == kept  # the workers died with the study: nothing runs on

    run = run_study(load_study(path), out)
    assert run.ran == 8 - len(kept)
    after = summaries(folder)
    assert {k: after[k] for k in kept} == kept and len(after) == 8
    assert not list(folder.rglob("*.tmp")) and not (folder / ".running").exists()
    rows = read_csv(folder / "results.csv")
    assert len(rows) == 8 and {r["status"] for r in rows} == {"ok"}


def test_ray_tasks_give_the_same_results_as_local_workers(tmp_path):
    import ray  # the dev extra that `make install` installs

    path = write_study(tmp_path, 'predictor = ["npe", "oracle"]\nseed = [0, 1]')
    study = load_study(path)
    # One Ray CPU: one worker process to start (Ray's start-up is most of this test's time)
    # and no second trial competing with the other xdist worker; the 4 tasks queue on it.
    ray.init(num_cpus=1, include_dashboard=False, log_to_driver=False)
    try:
        on_ray = run_study(study, tmp_path / "ray", ray="auto")
    finally:
        ray.shutdown()
    local = run_study(study, tmp_path / "local", workers=1)  # workers=2: the kill test
    assert on_ray.ran == local.ran == 4 and on_ray.failed == 0

    def strip(rows):
        return [{k: v for k, v in r.items() if k != "wall_s"} for r in rows]

    assert strip(on_ray.rows) == strip(local.rows)
    for r in local.rows:
        a = json.loads((tmp_path / "ray" / "tiny" / r["trial"] / "summary.json").read_text())
        b = json.loads((tmp_path / "local" / "tiny" / r["trial"] / "summary.json").read_text())
        assert a["team_coverage"] == b["team_coverage"] and a["robots"] == b["robots"]


def test_a_recorded_trial_gives_the_map_sequence_figure(tmp_path):
    from testbed.app.rrd import latest_at, read_image_series

    base = BASE.replace("record = false", "record = true") + "robots = 2\n"
    path = write_study(tmp_path, 'predictor = ["oracle"]\nseed = [0]', base=base)
    run = run_study(load_study(path), tmp_path / "out")
    rrd = run.folder / run.rows[0]["trial"] / "recording.rrd"
    times, images = read_image_series(rrd, "robots/robot0/observed", "sim_time")
    assert len(images) >= 2 and np.all(np.diff(times) > 0)
    assert images[0].shape == (60, 60) and images[0].dtype == np.uint8  # 6 m at 0.1 m
    assert latest_at(times, images, times[0] - 1.0) is None
    assert latest_at(times, images, times[-1] + 5.0) is images[-1]
    assert (images[-1] > 0).sum() >= (images[0] > 0).sum()  # the observed area only grows
    assert (run.folder / "map_sequence.png").stat().st_size > 5000
    assert "`map_sequence.png`" in (run.folder / "table.md").read_text()


def test_the_study_package_imports_neither_numpy_torch_nor_mujoco():
    # Spawned workers import it (their initializer and run_one) before their thread limits
    # are set; the report (numpy, scipy, matplotlib) is imported when a report is written.
    code = (
        "import sys, testbed.app.study, testbed.app.study.runner\n"
        "print(sorted({'numpy', 'torch', 'mujoco', 'scipy'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                         text=True, timeout=60, check=True).stdout
    assert out.strip() == "[]"


def test_report_files_are_replaced_whole_with_the_default_mode(tmp_path, monkeypatch):
    # The report's files go through runio.write_bytes_atomic: a failed write leaves the old
    # file and no temporary file; a written one has the mode open() gives.
    from testbed.core import runio

    path = tmp_path / "table.md"
    runio.write_text_atomic(path, "old\n")
    assert path.stat().st_mode & 0o777 == runio.default_file_mode()

    def no_space(fd):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(runio.os, "fsync", no_space)
    with pytest.raises(runio.OutputFull, match="table.md: no space left"):
        runio.write_bytes_atomic(path, b"new\n")
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["table.md"]


def test_study_command_exits_1_naming_a_failed_trial(tmp_path, monkeypatch, capsys):
    from testbed.app import trial as trial_mod
    from testbed.app.study import main

    path = write_study(tmp_path, 'predictor = ["npe"]\nseed = [1]', reference="npe")

    def diverging(self, *a, **kw):
        raise PhysicsDivergence("MuJoCo warning BADQACC at t = 1.2 s")

    monkeypatch.setattr(trial_mod.Trial, "run", diverging)
    code = main([str(path), "--out", str(tmp_path / "out"), "--workers", "1", "--no-progress"])
    err = capsys.readouterr().err
    assert code == 1
    assert "1 trial(s) failed" in err and "npe__" in err and "BADQACC" in err


_RUNS = Path(__file__).resolve().parents[2] / "runs"
_STUDY_FILES = [
    p
    for p in sorted(_RUNS.glob("*.toml")) + sorted((_RUNS / "studies").glob("*.toml"))
    if "[study]" in p.read_text()
]


@pytest.mark.parametrize("path", _STUDY_FILES, ids=lambda p: p.name)
def test_every_shipped_study_file_expands(path, tmp_path):
    # The study files the docs cite must parse and build every trial config of their grid.
    study = load_study(path)
    specs = expand(study, tmp_path)
    n = 1
    for _, values in study.axes:
        n *= len(values)
    assert len(specs) == n > 0


def test_robots_lost_to_a_roll_over_or_giving_up_are_counted(tmp_path, monkeypatch):
    from testbed.app import trial as trial_mod

    real_summary = trial_mod.Trial.summary

    def one_tipped(self, wall):
        s = real_summary(self, wall)
        if self.cfg.predictor == "oracle" and self.cfg.seed == 1:
            s["robots"][0]["tipped_over"], s["robots"][0]["tipped_at"] = True, 1.5
            s["robots"][1]["gave_up"] = True
        return s

    monkeypatch.setattr(trial_mod.Trial, "summary", one_tipped)
    run_study(load_study(write_study(tmp_path, 'predictor = ["npe", "oracle"]\nseed = [0, 1]')),
              tmp_path / "out")
    folder = tmp_path / "out" / "tiny"
    rows = {r["trial"]: r for r in read_csv(folder / "results.csv")}
    lost = {t: (r["robots_tipped"], r["robots_gave_up"]) for t, r in rows.items()}
    bad = next(t for t in rows if t.startswith("oracle__") and t.endswith("__s1"))
    assert lost.pop(bad) == ("1", "1")
    assert set(lost.values()) == {("0", "0")}
    table = (folder / "table.md").read_text()
    assert "## Robots that tipped over" in table and f"`{bad}`: 1" in table
