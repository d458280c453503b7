"""Studies: a TOML grid of trials (paper Table II), validated up front and run resumably.

- `spec`: the study file (`load_study`), its grid of trials (`expand`, ``--only``), the
  trials ``--record`` records (`record_scope`) and the rows of results.csv (`row_of`,
  `StudyRun`);
- `runner`: the trials on local worker processes or Ray tasks (`run_one`, `run_study`);
- `report`: results.csv, table.md with its tests, and the figures (`write_report`);
- `cli`: ``fourcnet study`` (`StudyArgs`, `main`).

Importing this package imports neither numpy, torch nor MuJoCo (`report` is imported when a
report is written): spawned workers import it before their thread limits are set.
"""

from __future__ import annotations

from testbed.app.study.cli import StudyArgs, main
from testbed.app.study.runner import DEFAULT_RETRIES, collect, run_one, run_study
from testbed.app.study.spec import (
    COLUMNS,
    ENCODED,
    RECORD_ALL,
    RESULTS,
    Study,
    StudyRun,
    TrialSpec,
    expand,
    label,
    load_study,
    parse_only,
    parse_record,
    parse_size,
    read_summary,
    record_scope,
    recorded,
    row_of,
)

__all__ = [
    "COLUMNS",
    "DEFAULT_RETRIES",
    "ENCODED",
    "RECORD_ALL",
    "RESULTS",
    "Study",
    "StudyArgs",
    "StudyRun",
    "TrialSpec",
    "collect",
    "expand",
    "label",
    "load_study",
    "main",
    "parse_only",
    "parse_record",
    "parse_size",
    "read_summary",
    "record_scope",
    "recorded",
    "row_of",
    "run_one",
    "run_study",
]
