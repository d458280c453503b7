"""The ``fourcnet`` command: run a trial, open its recording.

Every TrialConfig field is a flag (nested fields joined by dashes: ``--terrain-size 30,30``,
``--sim-comms-csp 0.5``); ``--config FILE.toml`` reads the same fields from TOML, and flags
override the file.
"""

from __future__ import annotations

import argparse
import difflib
import sys
from pathlib import Path
from typing import Any, NoReturn

from testbed.core.config import (
    ConfigError,
    RunFailed,
    UserError,
    add_flags,
    collect_flags,
    load_toml,
    merge,
)


def _trial_config(ns: argparse.Namespace) -> Any:
    from testbed.app.trial import TrialConfig
    from testbed.app.worlds import trial_config

    data: dict[str, Any] = {}
    if ns.config is not None:
        data = load_toml(Path(ns.config), "--config")
        data.pop("trials", None)
    data = merge(data, collect_flags(ns, TrialConfig))
    return trial_config(data)


def _cmd_run(ns: argparse.Namespace) -> int:
    from testbed.app.trial import Trial
    from testbed.core.runio import check_run_folder, ensure_dir

    cfg = _trial_config(ns)
    # Refuse before building the world: a complete run is kept unless --overwrite, and a run
    # another process is writing is left to it.
    ensure_dir(Path(ns.out), "--out")
    check_run_folder(Path(ns.out) / cfg.study / cfg.trial_id, overwrite=ns.overwrite)
    trial = Trial(cfg, out_root=Path(ns.out), viewer=ns.viewer)
    print(
        f"trial {cfg.trial_id}: {cfg.robots} robots, {cfg.terrain.size[0]:g} x "
        f"{cfg.terrain.size[1]:g} m, predictor {cfg.predictor}, budget {cfg.budget} "
        f"({trial.budget:.1f} per robot), seed {cfg.seed}"
    )
    summary = trial.run(progress=not ns.no_progress, overwrite=ns.overwrite)
    print(
        f"team coverage {summary['team_coverage']:.1f}% in {summary['sim_time']:.1f} s simulated"
        f" ({summary['wall_time']:.1f} s wall, {summary['real_time_factor']:.1f}x real time), "
        f"contacts {summary['contacts_total']}"
    )
    for r in summary["robots"]:
        print(
            f"  {r['name']}: coverage {r['coverage']:.1f}%, energy {r['energy_used']:.1f}/"
            f"{r['energy_budget']:.1f}, distance {r['distance']:.1f} m, "
            f"exchanges {r['exchanges']}"
        )
    print(f"summary:   {trial.run_dir / 'summary.json'}")
    if cfg.record:
        print(
            f"recording: {trial.run_dir / 'recording.rrd'}   (open it: fourcnet view "
            f"{trial.run_dir})"
        )
    return 0


def _cmd_view(ns: argparse.Namespace) -> int:
    from testbed.app.viewer import view

    return view(Path(ns.target), web=ns.web, port=ns.port)


class OneLineParser(argparse.ArgumentParser):
    """An ArgumentParser (its subcommands inherit the class) whose errors are one line: the
    problem, the closest flag for a misspelt one, and where the help is; exit code 2."""

    def error(self, message: str) -> NoReturn:
        """Print ``<prog>: error: <message>`` on one line and exit with code 2."""
        hint = ""
        if message.startswith("unrecognized arguments: "):
            given = message.split(": ", 1)[1].split()[0].split("=")[0]
            close = difflib.get_close_matches(given, sorted(_option_strings(self)), 1, 0.75)
            hint = f" (did you mean {close[0]}?)" if close else ""
        self.exit(2, f"{self.prog}: error: {message}{hint}; see `{self.prog} --help`\n")


def _option_strings(parser: argparse.ArgumentParser) -> set[str]:
    """Return every --flag of ``parser`` and of its subcommands."""
    out: set[str] = set()
    for action in parser._actions:
        out.update(o for o in action.option_strings if o.startswith("--"))
        if isinstance(action, argparse._SubParsersAction):
            for sub in set(action.choices.values()):
                out |= _option_strings(sub)
    return out


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``fourcnet`` command."""
    from testbed.app.trial import TrialConfig

    p = OneLineParser(prog="fourcnet", description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="command", required=True)
    run = sub.add_parser(
        "run",
        help="run one exploration trial (default: 15 x 15 m, 3 robots)",
        formatter_class=argparse.ArgumentDefaultsHelpFormatter,
    )
    run.add_argument("--config", default=None, help="TOML file of TrialConfig fields")
    run.add_argument("--out", default="runs/out", help="root of run folders")
    run.add_argument("--viewer", action="store_true", help="stream live to a rerun viewer")
    run.add_argument("--no-progress", action="store_true", help="no progress bar")
    run.add_argument(
        "--overwrite",
        action="store_true",
        help="replace a complete run of the same trial id (the old folder stays until the "
        "new run finishes)",
    )
    add_flags(run, TrialConfig)
    run.set_defaults(func=_cmd_run)
    view = sub.add_parser("view", help="open a run's recording in the rerun viewer")
    view.add_argument("target", help="run folder or .rrd file")
    view.add_argument("--web", action="store_true", help="serve the web viewer on 127.0.0.1")
    view.add_argument("--port", type=int, default=9090, help="web viewer port")
    view.set_defaults(func=_cmd_view)
    from predictor.train.cli import add_train_commands

    add_train_commands(sub)
    from predictor.data.cli import add_data_commands

    add_data_commands(sub)
    from predictor.eval_cli import add_eval_command

    add_eval_command(sub)
    from testbed.app.study import add_study_command

    add_study_command(sub)
    from testbed.app.bridge.cli import add_bridge_commands

    add_bridge_commands(sub)
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    ns = build_parser().parse_args(argv)
    try:
        return int(ns.func(ns))
    except ConfigError as exc:
        _say("config error", exc)
        return 2
    except UserError as exc:  # weights, datasets, the DB, run and output folders
        _say("error", exc)
        return 2
    except RunFailed as exc:  # a valid run that could not finish (physics divergence, NaN loss)
        _say("run failed", exc)
        return 1
    except PermissionError as exc:  # an output path no error above anticipated
        _say("error", f"{exc.filename}: {exc.strerror}; pick a writable path")
        return 2
    except KeyboardInterrupt:
        _say("interrupted", "stopped by the user; complete runs and datasets are kept")
        return 130


def _say(kind: str, exc: BaseException | str) -> None:
    """Print ``fourcnet: <kind>: <message>`` on one line to stderr."""
    msg = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    print(f"fourcnet: {kind}: {msg}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
