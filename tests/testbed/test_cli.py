"""The ``fourcnet`` command line built from the config types (tyro, issue 12): typed help with
one default per flag, choices from ``Literal`` fields, ``--x/--no-x`` booleans, the dashed
spellings of earlier releases, TOML and flag precedence, and one-line errors naming the field.
Parsing only: no trial runs."""

from __future__ import annotations

import re

import pytest

from testbed.app.bridge.cli import RobotArgs
from testbed.app.cli import COMMANDS, main
from testbed.app.run_cli import RunArgs, parse_trial_args
from testbed.app.study import StudyArgs
from testbed.core.cli import flag_overrides, normalise_argv, parse
from testbed.core.config import ConfigError, from_dict
from testbed.world.obstacles import ObstacleConfig


def _help(capsys, monkeypatch, argv: list[str]) -> str:
    """Return the stdout of ``fourcnet ARGV`` (a --help), which exits with 0."""
    monkeypatch.setenv("COLUMNS", "100")
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    assert exit_.value.code == 0
    return capsys.readouterr().out


def _groups(text: str) -> dict[str, str]:
    """Return ``{first flag: its help text}`` of every flag of a tyro help page (boxed on a
    terminal, plain when captured): a flag line and the lines indented under it, up to a
    rule, a box edge or a line indented no deeper than the flag (a section heading)."""
    groups: dict[str, list[str]] = {}
    current, indent = None, 0
    for line in text.splitlines():
        raw = line.rstrip().rstrip("│").rstrip().removeprefix("│")
        body = raw.strip()
        depth = len(raw) - len(raw.lstrip())
        if re.match(r"^--?[A-Za-z]", body):
            current, indent = body.split()[0].rstrip(","), depth
            groups[current] = [body]
        elif not body:
            continue
        elif current is not None and depth > indent and not re.fullmatch(r"[-─]+", body):
            groups[current].append(body)
        else:
            current = None
    return {k: " ".join(v) for k, v in groups.items()}


def test_fourcnet_help_lists_every_subcommand(capsys, monkeypatch):
    out = _help(capsys, monkeypatch, ["--help"])
    names = [c.name for c in COMMANDS]
    assert names == ["run", "view", "study", "train", "data", "eval", "build-db", "serve", "robot",
                     "predictors", "planners", "compare", "world"]
    for c in COMMANDS:
        assert re.search(rf"^  {re.escape(c.name)} +{re.escape(c.help)}$", out, re.M), c.name


def test_unknown_command_exits_2_with_the_closest_one(capsys):
    with pytest.raises(SystemExit) as exit_:
        main(["viwe"])
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1
    assert "invalid choice 'viwe'" in err[0] and "did you mean view?" in err[0]


@pytest.mark.parametrize(
    "command",
    [["run"], ["view"], ["study"], ["serve"], ["robot"], ["train"], ["data", "generate"],
     ["data", "predicted"], ["eval"], ["build-db"]],  # fmt: skip
    ids=" ".join,
)
def test_help_is_typed_with_one_default_per_flag(capsys, monkeypatch, command):
    groups = _groups(_help(capsys, monkeypatch, [*command, "--help"]))
    flags = {k: v for k, v in groups.items() if k not in ("-h", "-v")}
    assert len(flags) >= 2
    for flag, text in flags.items():
        assert not re.search(r"^-[-\w.]+ V\b", text), (flag, text)  # no untyped metavar
        assert text.count("(default:") + text.count("(required)") + text.count(
            "(repeatable)"
        ) == 1, (flag, text)
        assert "(default: 0) (default: None)" not in text


def test_run_help_shows_types_choices_and_bool_pairs(capsys, monkeypatch):
    groups = _groups(_help(capsys, monkeypatch, ["run", "--help"]))
    assert groups["--record"].startswith("--record, --no-record")
    assert groups["--progress"].startswith("--progress, --no-progress")
    assert groups["--layout"].startswith("--layout {opposite,center,random}")
    assert groups["--budget"].startswith("--budget {low,medium,high}")
    assert groups["--planner"].startswith("--planner STR") and "(default: visibility)" in groups[
        "--planner"
    ]
    assert groups["--planning.territory.mode"].startswith(
        "--planning.territory.mode {none,starts,balanced}"
    )
    assert "(default: 1.0)" in groups["--planning.navigation.max-speed"]
    assert groups["--terrain.size"].startswith("--terrain.size FLOAT FLOAT")
    assert "(default: 15.0 15.0)" in groups["--terrain.size"]
    assert groups["--robots"].startswith("--robots INT") and "Team size." in groups["--robots"]
    assert "(default: sparse)" in groups["--world"]


def test_help_shows_the_defaults_of_the_toml_file_and_the_world(capsys, monkeypatch, tmp_path):
    toml = tmp_path / "t.toml"
    toml.write_text("robots = 2\n[terrain]\nsize = [20, 20]\n")
    groups = _groups(_help(capsys, monkeypatch, ["run", "--config", str(toml), "--world",
                                                  "garden", "--help"]))  # fmt: skip
    assert "(default: 2)" in groups["--robots"]
    assert "(default: 20.0 20.0)" in groups["--terrain.size"]
    assert "(default: 0.2)" in groups["--terrain.obstacles.fraction"]  # garden's 20 %
    assert "(default: garden)" in groups["--world"]


def test_old_dashed_flags_and_precedence_flags_over_toml_over_world(tmp_path):
    toml = tmp_path / "x.toml"
    toml.write_text("robots = 2\nseed = 5\n[terrain.obstacles]\nfraction = 0.15\n")
    argv = ["--predictor", "npe", "--budget", "low", "--terrain-size", "30,30", "--no-record",
            "--seed", "2", "--world", "garden", "--config", str(toml)]  # fmt: skip
    args, cfg = parse_trial_args(RunArgs, argv, "fourcnet run")
    assert (cfg.predictor, cfg.budget, cfg.terrain.size, cfg.record) == ("npe", "low",
                                                                          (30.0, 30.0), False)
    assert cfg.seed == 2  # the flag beats the TOML's 5
    assert cfg.robots == 2 and cfg.terrain.obstacles.fraction == 0.15  # the TOML beats garden
    assert cfg.world == "garden" and cfg.terrain.hills == 0.6  # garden beats the defaults
    assert args.config == toml and args.progress
    _, cfg = parse_trial_args(
        RunArgs, ["--record", "false", "--sim-comms-csp=0.5", "--no-progress"], "fourcnet run"
    )
    assert cfg.record is False and cfg.sim.comms.csp == 0.5 and cfg.world == "sparse"


def test_new_spellings_parse_to_the_same_config():
    old = ["--terrain-size", "30,30", "--sim-comms-csp", "0.5", "--record", "false",
           "--planning-utility-custom-weights", "1,-2,-3"]  # fmt: skip
    new = ["--terrain.size", "30", "30", "--sim.comms.csp", "0.5", "--no-record",
           "--planning.utility.custom-weights", "1", "-2", "-3"]  # fmt: skip
    assert normalise_argv(old, RunArgs) == new
    a = parse_trial_args(RunArgs, old, "fourcnet run")[1]
    b = parse_trial_args(RunArgs, new, "fourcnet run")[1]
    assert a.terrain.size == b.terrain.size == (30.0, 30.0)
    assert a.planning.utility.weights == b.planning.utility.weights == (1.0, -2.0, -3.0)
    assert a.sim.comms.csp == b.sim.comms.csp == 0.5 and not a.record and not b.record


def test_repeatable_flags_are_not_split_at_commas():
    argv = ["runs/table2.toml", "--only", "predictor=npe,4cnet", "--only", "seed=0"]
    assert normalise_argv(argv, StudyArgs) == argv
    args = parse(StudyArgs, argv, "fourcnet study")
    assert args.only == ("predictor=npe,4cnet", "seed=0") and args.progress


def test_robot_planner_flags_override_only_what_is_given():
    argv = ["--id", "1", "--planning.navigation.max-speed", "0.3", "--plan-mode", "sync",
            "--planner", "paper"]  # fmt: skip
    args = parse(RobotArgs, argv, "fourcnet robot")
    assert (args.id, args.plan_mode, args.planner) == (1, "sync", "paper")
    assert flag_overrides(args, argv, "planner_fields") == {"navigation": {"max_speed": 0.3}}
    assert args.net.connect == ("tcp/127.0.0.1:7447",)


@pytest.mark.parametrize(
    ("toml", "needle"),
    [
        ('robots = 2\nbudgett = "low"\n', "unknown config key budgett"),
        ("[terrain]\nsise = [15, 15]\n", "unknown config key TrialConfig.terrain.sise"),
        ('robots = "3"\n', "TrialConfig.robots: expected an integer, got '3'"),
        ("robots = 3.0\n", "TrialConfig.robots: expected an integer, got 3.0"),
        ('max_time = "60"\n', "TrialConfig.max_time: expected a number, got '60'"),
        ('record = "no"\n', "TrialConfig.record: expected true or false, got 'no'"),
        ('layout = "diagonal"\n', "TrialConfig.layout = 'diagonal'; choose one of opposite,"),
        ("[planning.territory]\nmode = 3\n", "TerritoryConfig.mode = 3; choose one of none,"),
        ('planner = "greedy"\n', "TrialConfig.planner: unknown planner 'greedy'; choose one"),
        ('[terrain]\nsize = "30,30"\n', "TerrainConfig.size: expected a list, got '30,30'"),
    ],
)
def test_toml_unknown_keys_and_wrong_types_exit_2_naming_them(tmp_path, capsys, toml, needle):
    path = tmp_path / "bad.toml"
    path.write_text(toml)
    assert main(["run", "--config", str(path), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fourcnet: config error:") and needle in err[0]
    assert not (tmp_path / "o").exists()


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["--layout", "diagonal"], "TrialConfig.layout (--layout) = 'diagonal'; choose one of"),
        (["--seed", "two"], "TrialConfig.seed (--seed): expected an integer"),
        (["--robots", "0"], "TrialConfig.robots = 0 is out of range"),
        (["--terrain-obstacles-kinds", "bush,tree"], "ObstacleConfig.kinds"),
    ],
)
def test_bad_flag_values_exit_2_naming_the_field(tmp_path, capsys, argv, needle):
    assert main(["run", *argv, "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("fourcnet: config error:") and needle in err[0]


@pytest.mark.parametrize(
    ("argv", "needle"),
    [
        (["run", "--robts", "3"], "unrecognized arguments: --robts 3 (did you mean --robots?)"),
        (["run", "--terrain-sise", "3,3"], "(did you mean --terrain.size?)"),
        (["run", "--terrain.size", "3"], "--terrain.size: expected 2 values"),
        (["view"], "the following arguments are required: RUN"),
        (["study"], "the following arguments are required: FILE"),
        (["robot"], "the following arguments are required: --id"),
    ],
)
def test_usage_errors_exit_2_with_one_line(capsys, argv, needle):
    with pytest.raises(SystemExit) as exit_:
        main(argv)
    err = capsys.readouterr().err.strip().splitlines()
    assert exit_.value.code == 2 and len(err) == 1, err
    assert err[0].startswith(f"fourcnet {argv[0]}: error:") and needle in err[0]
    assert f"see `fourcnet {argv[0]} --help`" in err[0]


def test_from_dict_checks_literal_fields_and_their_tuples():
    assert from_dict(ObstacleConfig, {"kinds": ["hedge", "bush"]}).kinds == ("hedge", "bush")
    with pytest.raises(ConfigError, match=r"ObstacleConfig.kinds = 'tree'; choose one of bush,"):
        from_dict(ObstacleConfig, {"kinds": ["hedge", "tree"]})
