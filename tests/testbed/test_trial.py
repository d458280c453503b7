import dataclasses
import json

import numpy as np
import pytest

from testbed.app.cli import main
from testbed.app.rrd import read_entity_paths, read_scalar_series, read_text_log
from testbed.app.trial import Trial, TrialConfig, budget_for
from testbed.core.config import ConfigError, from_dict
from testbed.world.terrain import TerrainConfig


def test_two_robot_trial_finishes_explores_and_keeps_budgets(small_trial):
    trial, s = small_trial.trial, small_trial.summary
    run = trial.run_dir
    assert run == small_trial.out_root / "default" / "npe__sparse-8x8__r2__opposite__high__s1"
    for name in ("config.json", "summary.json", "metrics.jsonl", "recording.rrd"):
        assert (run / name).is_file()
    assert s["team_coverage"] > small_trial.first_view + 10
    assert s["sim_time"] < trial.cfg.max_time  # ended because budgets/frontiers ran out
    for r in s["robots"]:
        # A robot stops at the first tick past its budget: at most one tick of motion over.
        assert r["energy_used"] <= r["energy_budget"] + 0.15
        # No robot drives into an obstacle: at most a brush of a few ticks (0.1 s each). A
        # brush of 1-3 ticks, a body side against a bush while squeezing past, happens in
        # about half of the sparse world's 15 and 30 m oracle trials, and in this one.
        assert r["obstacle_contact_ticks"] <= 5
        assert not r["tipped_over"] and not r["gave_up"]
        # The stall guard's back-offs are counted; in this open world no wheel is ever held.
        assert r["stall_backoffs"] == 0
        assert r["distance"] > 1.0
        assert {"mse_unobserved", "oiou_unobserved", "mse_map", "oiou_map"} <= set(r["prediction"])
    on_disk = json.loads((run / "summary.json").read_text())
    assert on_disk["team_coverage"] == pytest.approx(s["team_coverage"])
    rows = [json.loads(line) for line in (run / "metrics.jsonl").read_text().splitlines()]
    assert len(rows) >= 5 and rows[-1]["team_coverage"] >= rows[0]["team_coverage"]
    config = json.loads((run / "config.json").read_text())
    assert from_dict(TrialConfig, config) == trial.cfg  # the run folder reproduces the trial


def test_recording_has_the_trial_entities(small_trial):
    rrd = small_trial.trial.run_dir / "recording.rrd"
    paths = read_entity_paths(rrd)
    for e in (
        "world/terrain",
        "world/obstacles",
        "world/robots/robot0/pose",
        "world/robots/robot0/scan",
        "world/robots/robot0/path",
        "world/robots/robot0/goal",
        "robots/robot0/observed",
        "robots/robot0/predicted",
        "robots/robot0/confidence",
        "robots/robot1/trajectories",
        "robots/robot1/energy_used",
        "team/coverage",
    ):
        assert e in paths, e
    cov = read_scalar_series(rrd, "team/coverage")
    assert cov[-1] == pytest.approx(small_trial.summary["team_coverage"], abs=2.0)
    assert np.all(np.diff(cov) >= -1e-9)  # team coverage never shrinks


def test_same_seed_same_trial_with_or_without_recording(small_trial, tmp_path):
    # The shared trial was recorded; the same config and seed without recording must give
    # the same trial: the seed fixes it, and logging only observes.
    cfg = dataclasses.replace(small_trial.trial.cfg, record=False)
    a, b = small_trial.summary, Trial(cfg, out_root=tmp_path).run()
    for key in ("team_coverage", "sim_time", "planning_cycles"):
        assert a[key] == b[key]
    for ra, rb in zip(a["robots"], b["robots"], strict=True):
        assert ra["energy_used"] == rb["energy_used"] and ra["distance"] == rb["distance"]


def test_oracle_covers_more_than_npe_in_the_garden(tmp_path):
    # In the garden world knowing the map pays. Low budgets keep each trial to ~2 s wall.
    # The oracle is ahead on every seed 0-5 (by 1.1-3.9 coverage points with territories on).
    from testbed.app.worlds import trial_config

    cov = {}
    for pred in ("npe", "oracle"):
        cfgs = [
            trial_config(
                {"world": "garden", "seed": s, "predictor": pred, "budget": "low", "record": False}
            )
            for s in (0, 2, 3)
        ]
        cov[pred] = [Trial(c, tmp_path).run()["team_coverage"] for c in cfgs]
    assert np.mean(cov["oracle"]) > np.mean(cov["npe"]) + 1.0, cov


def test_each_robot_plans_in_the_territory_nearest_its_start(tmp_path):
    cfg = TrialConfig(robots=3, terrain=TerrainConfig(size=(8.0, 8.0)), seed=1, record=False)
    trial = Trial(cfg, out_root=tmp_path)
    masks = np.stack(trial.territories)
    assert masks.shape == (3, *trial.terrain.grid.shape)
    assert (masks.sum(axis=0) == 1).all()  # the team's territories partition the world
    for i, pose in enumerate(trial.starts):
        assert masks[i][tuple(trial.terrain.grid.world_to_cell(np.array(pose[:2])))]
    planning = cfg.planning
    none = dataclasses.replace(planning.territory, mode="none")
    alone = dataclasses.replace(cfg, planning=dataclasses.replace(planning, territory=none))
    assert Trial(alone, out_root=tmp_path).territories == [None, None, None]


def test_budget_rule_is_size_independent_and_ordered():
    base = TrialConfig()
    lo, med, hi = (budget_for(TrialConfig(budget=b)) for b in ("low", "medium", "high"))
    assert lo < med < hi and hi == pytest.approx(3 * lo)
    # medium: 0.4 * 225 m^2 / (2 * 1.5 m) / 3 robots
    assert budget_for(base) == pytest.approx(0.4 * 225 / 3.0 / 3)
    big = TrialConfig(terrain=TerrainConfig(size=(30.0, 30.0)))
    assert budget_for(big) == pytest.approx(4 * budget_for(base))  # same share of the area
    assert budget_for(TrialConfig(budget_energy=12.5)) == 12.5


def test_bad_trial_config_names_the_field():
    with pytest.raises(ConfigError, match="TrialConfig.budget"):
        TrialConfig(budget="huge")
    with pytest.raises(ConfigError, match="TrialConfig.predictor"):
        TrialConfig(predictor="magic")
    with pytest.raises(ConfigError, match="unknown config key robts"):
        from_dict(TrialConfig, {"robts": 3})
    with pytest.raises(ConfigError, match="UtilityConfig.info_radius"):
        from_dict(TrialConfig, {"planning": {"utility": {"info_radius": -1}}})
    with pytest.raises(ConfigError, match="unknown planner 'greedy'; choose one of .*visibility"):
        TrialConfig(planner="greedy")


def test_the_planner_is_built_by_name_and_named_in_the_trial_id(tmp_path):
    from planner.nearest import NearestFrontier
    from planner.paper import PaperUtility
    from planner.visibility import VisibilityUtility

    base = TrialConfig(robots=2, terrain=TerrainConfig(size=(8.0, 8.0)), record=False)
    assert base.planner == "visibility" and "__p-" not in base.trial_id
    for name, utility in (("visibility", VisibilityUtility), ("paper", PaperUtility),
                          ("nearest-frontier", NearestFrontier)):  # fmt: skip
        cfg = dataclasses.replace(base, planner=name)
        trial = Trial(cfg, out_root=tmp_path)
        assert all(type(p.utility) is utility for p in trial.planners)
        # The visibility gain reads the LiDAR's range unless the config gives one.
        assert trial.planners[0].config.utility.sensor_range == cfg.sim.lidar_range
        if name != "visibility":
            assert cfg.trial_id == f"{base.trial_id}__p-{name}"


def test_cli_runs_a_trial_with_flags_and_reports_config_errors(tmp_path, capsys):
    code = main(
        [
            "run",
            "--robots",
            "2",
            "--terrain-size",
            "8,8",
            "--budget",
            "low",
            "--seed",
            "4",
            "--predictor",
            "oracle",
            "--no-progress",
            "--record",
            "false",
            "--out",
            str(tmp_path),
        ]
    )
    out = capsys.readouterr().out
    assert code == 0
    assert "team coverage" in out and "oracle__sparse-8x8__r2__opposite__low__s4" in out
    run = tmp_path / "default" / "oracle__sparse-8x8__r2__opposite__low__s4"
    summary = json.loads((run / "summary.json").read_text())
    assert summary["predictor"] == "oracle" and len(summary["robots"]) == 2
    assert main(["run", "--robots", "0", "--out", str(tmp_path)]) == 2
    assert "TrialConfig.robots" in capsys.readouterr().err
    toml = tmp_path / "study.toml"
    toml.write_text('robots = 2\nbudgett = "low"\n')
    assert main(["run", "--config", str(toml), "--out", str(tmp_path)]) == 2
    assert "unknown config key budgett" in capsys.readouterr().err


def test_a_robot_that_tips_over_is_reported_and_the_trial_goes_on(tmp_path, capsys):
    cfg = TrialConfig(
        robots=2, terrain=TerrainConfig(size=(8.0, 8.0)), seed=1, record=True, budget="high"
    )
    calls = []

    def flip_robot0(trial, active, *_):
        calls.append(trial.sim.time)
        if len(calls) == 2:  # at the second planning cycle, roll robot0 onto its back
            root = trial.sim.world._root[0]
            x, y, z = root.qpos[:3]
            root.qpos = np.array([x, y, z + 0.2, 0.0, 1.0, 0.0, 0.0])

    trial = Trial(cfg, out_root=tmp_path, on_plan=flip_robot0)
    s = trial.run()
    r0, r1 = s["robots"]
    assert r0["tipped_over"] and r0["tipped_at"] == pytest.approx(calls[1], abs=0.15)
    assert r0["energy_used"] < 0.5 * r0["energy_budget"]  # it stopped where it fell
    assert not r1["tipped_over"] and r1["tipped_at"] is None
    assert r1["energy_used"] > 0.9 * r1["energy_budget"]  # its teammate explored on
    events = read_text_log(trial.run_dir / "recording.rrd")
    assert f"robot0 tipped over at t={r0['tipped_at']:.1f} s" in events
    assert not any(e.startswith("robot1 tipped") for e in events)
