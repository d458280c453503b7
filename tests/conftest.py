"""Suite-wide setup: thread limits under pytest-xdist and the shared small trial.

Threads: each xdist worker gets ``cores // workers`` BLAS/OpenMP threads (set before any test
module imports torch or numpy). Two workers with torch's default of one thread per core
would put four spinning OpenMP threads on two cores (measured here with the machine busy:
the paper-preset tests of test_networks.py took 50 s with two threads, 26 s with one).
Subprocesses the tests start (trial CLI runs, bridge stacks, study workers) inherit the
limit.

``small_trial``: the default-ish two-robot 8 x 8 m trial that several tests only read (its
run folder, summary, metrics and recording), run once per worker process instead of once
per test.
"""

from __future__ import annotations

import os
import signal
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest

# A shell that starts a job in the background (`cmd &` in a script, nohup) makes it ignore
# SIGINT, and Python then never installs its Ctrl-C handler; the signal tests send SIGINT to
# in-process code and to subprocesses, so the suite restores it (exec'd children get the
# default action back and install Python's own handler).
if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
    signal.signal(signal.SIGINT, signal.default_int_handler)

_WORKERS = int(os.environ.get("PYTEST_XDIST_WORKER_COUNT", "1"))
if _WORKERS > 1:
    _THREADS = str(max(1, (os.cpu_count() or 1) // _WORKERS))
    for _var in ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS"):
        os.environ.setdefault(_var, _THREADS)


@dataclass(frozen=True)
class TrialRun:
    """A finished trial shared by the tests that only read it (never modify its outputs)."""

    trial: Any
    """The `testbed.app.trial.Trial` (its ``cfg``, ``run_dir``, ``sweep_limit``, ...)."""
    summary: dict[str, Any]
    """What ``Trial.run`` returned (the same as ``run_dir / "summary.json"``)."""
    first_view: float
    """The best single robot's coverage (%) before the first tick: what it saw at start."""
    out_root: Path
    """The ``out_root`` the trial wrote under (its run folder is ``out_root/default/<id>``)."""


@pytest.fixture(scope="session")
def small_trial(tmp_path_factory: pytest.TempPathFactory) -> TrialRun:
    """Return the shared recorded trial: 2 robots, npe, 8 x 8 m sparse world, high budget,
    seed 1 (about 2 s). Recording does not change a trial's outcome (test_trial checks it)."""
    from testbed.app.trial import Trial, TrialConfig
    from testbed.world.terrain import TerrainConfig

    cfg = TrialConfig(
        robots=2,
        terrain=TerrainConfig(size=(8.0, 8.0)),
        budget="high",
        predictor="npe",
        seed=1,
        record=True,
    )
    root = tmp_path_factory.mktemp("small-trial")
    trial = Trial(cfg, out_root=root)
    first_view = 100 * max(m.coverage() for m in trial.sim.maps)
    summary = trial.run()
    return TrialRun(trial=trial, summary=summary, first_view=first_view, out_root=root)


# The files that take longest, started first: with two xdist workers taking whole files
# (`--dist loadfile`), a long file left for the end would run alone on one core.
SLOW_FIRST = (
    "tests/testbed/test_study.py",
    "tests/test_faults_io.py",
    "tests/test_faults_bridge.py",
    "tests/testbed/test_bridge_e2e.py",
    "tests/test_packaging.py",
    "tests/test_faults_world.py",
    "tests/test_plugin.py",
    "tests/test_identity.py",
)


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """Run the files of `SLOW_FIRST` before the others (stable order otherwise)."""
    root = Path(str(config.rootpath))

    def rank(item: pytest.Item) -> int:
        rel = Path(str(item.path)).relative_to(root).as_posix()
        return SLOW_FIRST.index(rel) if rel in SLOW_FIRST else len(SLOW_FIRST)

    items.sort(key=rank)
