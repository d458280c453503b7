"""``fourcnet study``: run a study file's grid and write its report."""

from __future__ import annotations

import os
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from testbed.app.study.runner import run_study
from testbed.app.study.spec import load_study, parse_only, parse_record
from testbed.core.cli import parse
from testbed.core.config import ConfigError
from testbed.core.signals import exit_code, handle_sigterm


@dataclass(frozen=True)
class StudyArgs:
    """Expand the grid of a study TOML file, skip finished trials, run the rest and write
    results.csv, table.md and plots to OUT/<name>/."""

    file: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="FILE")]
    """Study TOML file (e.g. runs/table2.toml)."""
    only: Annotated[
        tuple[str, ...], tyro.conf.UseAppendAction, tyro.conf.arg(metavar="AXIS=V1,V2")
    ] = ()
    """Run only these values of a grid axis (repeatable: --only predictor=npe,4cnet --only
    seed=0)."""
    out: Path = Path("runs/out")
    """Root of the study folders."""
    workers: int = max(1, os.cpu_count() or 1)
    """Local worker processes (1 = run in this process)."""
    ray: str | None = None
    """Run trials as Ray tasks: 'auto' (a running cluster or a new local one) or a cluster
    address."""
    progress: bool = True
    """Show a progress bar."""
    overwrite: bool = False
    """Run into a study folder made from another study file of the same [study] name (its
    results.csv and table.md then cover this file's grid)."""
    record: Annotated[str | None, tyro.conf.arg(metavar="N")] = None
    """Record the first N trials (or all) of each table cell, in the grid's seed order:
    unfinished ones run with recording on, finished ones without recording.rrd run
    again with it (the same trial, so the same result). A cell is every grid axis but
    seed."""


def main(argv: list[str], prog: str = "fourcnet study") -> int:
    """Run ``fourcnet study``; return the exit code (130 on Ctrl-C, 143 on SIGTERM)."""
    args = parse(StudyArgs, argv, prog, StudyArgs.__doc__)
    study = load_study(args.file)
    only = parse_only(args.only)
    record = parse_record(args.record) if args.record is not None else None
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give at least 1")
    handle_sigterm()  # a kill runs the same cleanup as Ctrl-C (also when called directly)
    try:
        run = run_study(study, args.out, only, workers=args.workers, ray=args.ray,
                        progress=args.progress, overwrite=args.overwrite, record=record)
    except KeyboardInterrupt as exc:
        code = exit_code(exc)
        how = "by SIGTERM" if code == 143 else "by Ctrl-C"
        print(f"fourcnet study: interrupted {how}; finished trials are kept in "
              f"{args.out / study.name}; rerun the same command to resume", file=sys.stderr)
        return code
    ok = sum(r["status"] == "ok" for r in run.rows)
    failed = [r for r in run.rows if r["status"] == "failed"]
    again = (f", {run.rerecorded} of them finished trials run again to record them"
             if run.rerecorded else "")
    print(f"study {study.name}: ran {run.ran} trials ({run.failed} failed{again}), skipped "
          f"{run.skipped} finished; {ok} of {len(run.specs)} trials of the grid done")
    if run.differed:
        trial, old, new = run.differed[0]
        print(f"fourcnet study: warning: {len(run.differed)} trial(s) run again to record them "
              f"gave another team coverage than stored, e.g. {trial}: {new:.6g} % (stored "
              f"{old:.6g} %); their folders now hold the rerun", file=sys.stderr)
    for name in ("results.csv", "table.md"):
        print(f"  {run.folder / name}")
    if failed:
        # A batch job must see it: exit 1 (a run that could not finish), as `fourcnet run`.
        print(f"fourcnet study: {len(failed)} trial(s) failed, e.g. {failed[0]['trial']}: "
              f"{failed[0]['error']} (each folder's error.txt has the traceback); rerun the "
              "same command to retry only those", file=sys.stderr)
        return 1
    return 0
