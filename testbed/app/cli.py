"""The ``fourcnet`` command: a table of subcommands, each parsed from its own typed arguments.

``fourcnet --help`` lists the table without importing any command; ``fourcnet CMD ...``
imports only CMD's module and calls its ``main(argv, prog)``, whose flags come from a frozen
arguments dataclass through `testbed.core.cli.parse` (tyro). Errors are one line on stderr:
a user error (ConfigError, UserError) exits with 2, a run that could not finish (RunFailed)
with 1, Ctrl-C with 130 and SIGTERM (handled like Ctrl-C, `testbed.core.signals`) with 143;
a full, read-only or forbidden output path is one line too (`testbed.core.runio.write_error`);
a misspelt command or flag exits with 2 naming the closest one.
"""

from __future__ import annotations

import difflib
import importlib
import signal
import sys
from dataclasses import dataclass

from testbed.core.config import ConfigError, RunFailed, UserError
from testbed.core.runio import write_error
from testbed.core.signals import exit_code, handle_sigterm


@dataclass(frozen=True)
class Command:
    """One ``fourcnet`` subcommand: its name, one-line help and ``module:function`` entry."""

    name: str
    """What follows ``fourcnet`` on the command line."""
    help: str
    """One line for ``fourcnet --help``."""
    entry: str
    """``package.module:function``; the function takes ``(argv, prog)`` and returns the exit
    code."""


COMMANDS: tuple[Command, ...] = (
    Command("run", "run one exploration trial (default: 15 x 15 m, 3 robots)",
            "testbed.app.run_cli:main"),
    Command("view", "open a run's recording in the rerun viewer", "testbed.app.view_cli:main"),
    Command("study", "run a study file's grid of trials (paper Table II): resumable, local or "
            "Ray", "testbed.app.study:main"),
    Command("train", "train a network (cmtp, reg, mpn, cn, aem, taem, obstacle = 4cnet's head)",
            "predictor.train.cli:main"),
    Command("data", "generate or inspect map-prediction datasets (generate, from-trials, "
            "predicted, info)", "testbed.app.trial_data:main_data"),
    Command("eval", "evaluate predictors on a dataset split (paper Table I)",
            "predictor.eval_cli:main_eval"),
    Command("build-db", "build the DB baseline's map database", "predictor.eval_cli:main_build_db"),
    Command("serve", "serve a world over Zenoh with ROS 2 messages (hardware-in-the-loop "
            "stand-in)", "testbed.app.bridge.cli:main_serve"),
    Command("robot", "run one robot's 4CNet-E stack against `fourcnet serve`",
            "testbed.app.bridge.cli:main_robot"),
    Command("predictors", "list the installed map predictors (core, experimental, plugins)",
            "testbed.app.catalog_cli:main_predictors"),
    Command("planners", "list the installed exploration planners (core, experimental, plugins)",
            "testbed.app.catalog_cli:main_planners"),
    Command("compare", "check that two studies' results.csv agree trial by trial",
            "testbed.app.catalog_cli:main_compare"),
    Command("world", "import survey data (point cloud, GeoTIFF DEM, ROS map) as a world file",
            "testbed.app.world_cli:main"),
)  # fmt: skip


def usage() -> str:
    """Return the text of ``fourcnet --help``: usage and the table of subcommands."""
    width = max(len(c.name) for c in COMMANDS)
    lines = [
        "usage: fourcnet [-h] COMMAND ...",
        "",
        "MuJoCo multi-robot exploration testbed with a learned map predictor (4CNet-E).",
        "",
        "commands:",
        *(f"  {c.name:<{width}}  {c.help}" for c in COMMANDS),
        "",
        "`fourcnet COMMAND --help` shows a command's typed flags and their defaults.",
    ]
    return "\n".join(lines)


def _dispatch(argv: list[str]) -> int:
    """Run the subcommand named by ``argv[0]`` with the rest of ``argv``."""
    if not argv:
        print(usage(), file=sys.stderr)
        raise SystemExit(2)
    if argv[0] in ("-h", "--help"):
        print(usage())
        raise SystemExit(0)  # as every subcommand's --help does
    name, rest = argv[0], argv[1:]
    by_name = {c.name: c for c in COMMANDS}
    if name not in by_name:
        close = difflib.get_close_matches(name, sorted(by_name), 1, 0.6)
        hint = f" (did you mean {close[0]}?)" if close else ""
        print(
            f"fourcnet: error: invalid choice {name!r}: choose a command from "
            f"{', '.join(by_name)}{hint}; see `fourcnet --help`",
            file=sys.stderr,
        )
        raise SystemExit(2)
    module, _, function = by_name[name].entry.partition(":")
    fn = getattr(importlib.import_module(module), function)
    return int(fn(rest, prog=f"fourcnet {name}"))


def main(argv: list[str] | None = None) -> int:
    """Run the command line; return the exit code."""
    argv = sys.argv[1:] if argv is None else list(argv)
    previous = handle_sigterm()  # SIGTERM runs the same cleanup as Ctrl-C
    try:
        return _dispatch(argv)
    except ConfigError as exc:
        _say("config error", exc)
        return 2
    except UserError as exc:  # weights, datasets, the DB, run and output folders
        _say("error", exc)
        return 2
    except RunFailed as exc:  # a valid run that could not finish (physics divergence, NaN loss)
        _say("run failed", exc)
        return 1
    except OSError as exc:  # a full or unwritable output no error above anticipated
        err = write_error(exc)
        if err is None:
            raise
        full = isinstance(err, RunFailed)
        _say("run failed" if full else "error", err)
        return 1 if full else 2
    except KeyboardInterrupt as exc:
        code = exit_code(exc)
        who = "by SIGTERM" if code == 143 else "by the user"
        _say("interrupted", f"stopped {who}; complete runs and datasets are kept")
        return code
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _say(kind: str, exc: BaseException | str) -> None:
    """Print ``fourcnet: <kind>: <message>`` on one line to stderr."""
    msg = " ".join(line.strip() for line in str(exc).splitlines() if line.strip())
    print(f"fourcnet: {kind}: {msg}", file=sys.stderr)


if __name__ == "__main__":
    sys.exit(main())
