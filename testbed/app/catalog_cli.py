"""``fourcnet predictors`` / ``fourcnet planners``: list the installed methods, core first;
``fourcnet compare``: check that two studies gave the same outcomes, trial by trial."""

from __future__ import annotations

import csv
import importlib
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Annotated

import tyro

from testbed.core.cli import parse
from testbed.core.config import UserError
from testbed.core.plugins import describe

_REGISTRIES = {"predictor": "predictor.registry:PREDICTORS", "planner": "planner.registry:PLANNERS"}


@dataclass(frozen=True)
class ListArgs:
    """List the registered methods: name, tier (core, experimental, plugin), the package that
    registers it and a one-line summary. Plugins register through the entry-point groups
    ``fourcnet.predictors`` and ``fourcnet.planners`` (docs/extending.md)."""

    names_only: bool = False
    """Print the names only, one per line."""


def registry(kind: str):
    """Return the registry of ``kind`` ("predictor" or "planner")."""
    module, _, attr = _REGISTRIES[kind].partition(":")
    return getattr(importlib.import_module(module), attr)


def _list(kind: str, argv: list[str], prog: str) -> int:
    args = parse(ListArgs, argv, prog, ListArgs.__doc__)
    reg = registry(kind)
    if args.names_only:
        print("\n".join(e.name for e in reg.entries()))
    else:
        print(describe(reg))
    return 0


def main_predictors(argv: list[str], prog: str = "fourcnet predictors") -> int:
    """Run ``fourcnet predictors``; return the exit code."""
    return _list("predictor", argv, prog)


def main_planners(argv: list[str], prog: str = "fourcnet planners") -> int:
    """Run ``fourcnet planners``; return the exit code."""
    return _list("planner", argv, prog)


@dataclass(frozen=True)
class CompareArgs:
    """Compare two studies' results.csv trial by trial (rows matched by their trial id):
    exit 0 when every shared trial has the same value of each compared column, 1 when any
    differs (each difference printed), 2 when a file cannot be read. A regression check:
    the same study file run by two versions of the code."""

    old: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="OLD")]
    """A study folder (holding results.csv) or a results.csv file."""
    new: Annotated[Path, tyro.conf.Positional, tyro.conf.arg(metavar="NEW")]
    """The other study folder or results.csv."""
    columns: tuple[str, ...] = ("team_coverage",)
    """Columns whose values must agree."""
    tolerance: float = 0.0
    """Largest absolute difference counted as equal (0 = exactly equal as written)."""
    require_all: bool = True
    """Fail when a trial of OLD is missing from NEW."""


def read_results(path: Path) -> dict[str, dict[str, str]]:
    """Return ``{trial id: row}`` of a study folder's (or file's) results.csv."""
    file = path / "results.csv" if path.is_dir() else path
    try:
        with open(file, newline="") as fh:
            rows = list(csv.DictReader(fh))
    except OSError as exc:
        raise UserError(f"{file}: cannot read results ({exc.strerror}); give a study folder "
                        "or its results.csv") from None
    if rows and "trial" not in rows[0]:
        raise UserError(f"{file}: no 'trial' column; is this a study's results.csv?")
    return {row["trial"]: row for row in rows}


def differences(old: dict[str, dict[str, str]], new: dict[str, dict[str, str]],
                columns: tuple[str, ...], tolerance: float = 0.0) -> list[str]:
    """Return one line per shared trial and column whose values differ."""
    out = []
    for trial in sorted(set(old) & set(new)):
        for col in columns:
            if col not in old[trial] or col not in new[trial]:
                raise UserError(f"column {col!r} is missing from one of the results files")
            a, b = old[trial][col], new[trial][col]
            if a == b:
                continue
            try:
                same = math.isclose(float(a), float(b), rel_tol=0.0, abs_tol=tolerance) and (
                    tolerance > 0)
            except ValueError:
                same = False
            if not same:
                out.append(f"{trial}: {col} {a} -> {b}")
    return out


def main_compare(argv: list[str], prog: str = "fourcnet compare") -> int:
    """Run ``fourcnet compare``; return the exit code."""
    args = parse(CompareArgs, argv, prog, CompareArgs.__doc__)
    old, new = read_results(args.old), read_results(args.new)
    diff = differences(old, new, args.columns, args.tolerance)
    missing = sorted(set(old) - set(new))
    for line in diff:
        print(line)
    if missing and args.require_all:
        print(f"{len(missing)} trial(s) of OLD missing from NEW, e.g. {missing[0]}")
    shared = len(set(old) & set(new))
    print(f"{shared} shared trials, {len(diff)} difference(s) in {', '.join(args.columns)}")
    return 1 if diff or (missing and args.require_all) else 0
