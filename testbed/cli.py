"""The ``fourcnet`` command: run a trial, open its recording.

Every TrialConfig field is a flag (nested fields joined by dashes: ``--terrain-size 30,30``,
``--sim-comms-csp 0.5``); ``--config FILE.toml`` reads the same fields from TOML, and flags
override the file.
"""

from __future__ import annotations

import argparse
import sys
import tomllib
from pathlib import Path
from typing import Any

from testbed.config import ConfigError, add_flags, collect_flags, from_dict, merge


def _trial_config(ns: argparse.Namespace) -> Any:
    from testbed.trial import TrialConfig

    data: dict[str, Any] = {}
    if ns.config is not None:
        path = Path(ns.config)
        if not path.is_file():
            raise ConfigError(f"--config {path}: no such file")
        try:
            data = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise ConfigError(f"--config {path}: not valid TOML ({exc})") from None
        data.pop("trials", None)
    data = merge(data, collect_flags(ns, TrialConfig))
    return from_dict(TrialConfig, data)


def _cmd_run(ns: argparse.Namespace) -> int:
    from testbed.trial import Trial

    cfg = _trial_config(ns)
    trial = Trial(cfg, out_root=Path(ns.out), viewer=ns.viewer)
    print(
        f"trial {cfg.trial_id}: {cfg.robots} robots, {cfg.terrain.size[0]:g} x "
        f"{cfg.terrain.size[1]:g} m, predictor {cfg.predictor}, budget {cfg.budget} "
        f"({trial.budget:.1f} per robot), seed {cfg.seed}"
    )
    summary = trial.run(progress=not ns.no_progress)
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
    from testbed.viewer import view

    return view(Path(ns.target), web=ns.web, port=ns.port)


def build_parser() -> argparse.ArgumentParser:
    """Return the argument parser of the ``fourcnet`` command."""
    from testbed.trial import TrialConfig

    p = argparse.ArgumentParser(prog="fourcnet", description=__doc__.splitlines()[0])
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
    return p


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    ns = build_parser().parse_args(argv)
    try:
        return int(ns.func(ns))
    except ConfigError as exc:
        print(f"fourcnet: config error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
