"""The core methods give the same trials as the reference results in tests/reference/.

The references were written by the code before the registries and the planner protocol
(trials are deterministic). This file re-runs a few of them in the suite; the whole check is
a command (docs/results.md):

    fourcnet study runs/table2.toml --only size=15x15 --only budget=medium --out OUT
    fourcnet compare tests/reference/table2.csv OUT/table2
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

REFERENCE = Path(__file__).parent / "reference"
EXACT = json.loads((REFERENCE / "team_coverage_exact.json").read_text())
TABLE2 = ["--world", "hilly-garden", "--terrain.size", "15", "15", "--budget", "medium",
          "--sim.comms.csp", "1.0", "--robots", "3"]

CASES = [
    # (reference key, flags)
    ("table2/npe__hilly-garden-15x15__r3__center__medium__s2",
     ["--predictor", "npe", "--layout", "center", "--seed", "2", *TABLE2]),
    ("table2/4cnet__hilly-garden-15x15__r3__random__medium__s3",
     ["--predictor", "4cnet", "--layout", "random", "--seed", "3", *TABLE2]),
    ("paper_planner/oracle__hilly-garden-15x15__r3__opposite__medium__s4__p-paper",
     ["--predictor", "oracle", "--planner", "paper", "--layout", "opposite", "--seed", "4",
      *TABLE2]),
    ("default/4cnet__sparse-15x15__r3__opposite__medium__s0", []),
]


@pytest.mark.parametrize("key,flags", CASES, ids=[c[0].split("/")[0] for c in CASES])
def test_core_trial_matches_the_reference(key: str, flags: list[str], tmp_path: Path) -> None:
    # The flags go through `fourcnet run`'s own parsing (presets, files, flags), in-process.
    from testbed.app.run_cli import RunArgs, parse_trial_args
    from testbed.app.trial import Trial

    args, cfg = parse_trial_args(RunArgs, ["--no-record", "--no-progress", *flags],
                                 "fourcnet run")
    summary = Trial(cfg, out_root=tmp_path).run()
    assert cfg.trial_id == key.split("/")[1]
    assert summary["team_coverage"] == EXACT[key]
    on_disk = json.loads((tmp_path / cfg.study / cfg.trial_id / "summary.json").read_text())
    assert on_disk["team_coverage"] == EXACT[key]
