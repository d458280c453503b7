"""Running a study: its unfinished trials on local worker processes or Ray tasks, resumably.

A trial runs in ``<out>/<name>/.running/`` and its folder is moved into place once its
summary is written; a folder whose summary.json parses and has ``team_coverage`` is complete
and is skipped on a rerun. A trial that raises is recorded as failed (``error.txt``) and rerun
next time. With ``record`` (``fourcnet study --record N``) the first N trials of each table
cell run with recording on: a finished one without ``recording.rrd`` runs again (the same
trial, so the same result; a rerun whose team coverage differs from the stored one is
listed in `StudyRun.differed`), and the finished folder is replaced only once the rerun is
complete. Local processes and Ray tasks both call `run_one`, so the two backends give the
same rows. `run_study` writes the report (`testbed.app.study.report`) at the end, and also
when interrupted.

This module imports neither numpy, torch nor MuJoCo at import time: spawned workers import it
and set their thread limits before the first trial imports them.
"""

from __future__ import annotations

import ctypes
import fcntl
import json
import math
import multiprocessing
import os
import shutil
import signal
import time
import traceback
from collections.abc import Iterator, Mapping, Sequence
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from pathlib import Path
from typing import Any

from testbed.app.study.spec import (
    RUNNING,
    Study,
    StudyRun,
    TrialSpec,
    expand,
    read_summary,
    record_scope,
    recorded,
    row_of,
    study_digest,
)
from testbed.core.config import ConfigError
from testbed.core.runio import (
    OutputError,
    OutputFull,
    ensure_dir,
    write_error,
    write_text_atomic,
    writing,
)
from testbed.core.tasks import THREAD_ENV, ray_tasks

DEFAULT_RETRIES = 2
"""Times a trial is resubmitted after its worker process died (not after it raised)."""
TEARDOWN_S = 5.0
"""Seconds stopped workers get to exit before they are killed (SIGKILL)."""
FULL_DISK_S = 2.0
"""Seconds the study folder's file system may stay full while no trial finishes before the
study stops with `OutputFull` (its workers are then stopped within `TEARDOWN_S`)."""


def _output_fault(exc: BaseException) -> Exception | None:
    """Return the one-line error when ``exc`` is a failed write (full disk, read-only or
    forbidden output), else None: such a study cannot go on, so it is not a failed trial."""
    if isinstance(exc, OutputFull | OutputError) and not isinstance(exc, ConfigError):
        return exc
    return write_error(exc)


# -- one trial -------------------------------------------------------------------------------


def _record_failure(spec: TrialSpec, tb: str, run_dir: Path | None) -> None:
    """Keep what the trial wrote (moved into its folder) and write error.txt beside it."""
    folder = spec.folder
    if folder.exists():
        shutil.rmtree(folder)
    if run_dir is not None and run_dir.is_dir():
        os.rename(run_dir, folder)
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "config.json").is_file():
        write_text_atomic(folder / "config.json", json.dumps(spec.config, indent=2) + "\n")
    write_text_atomic(folder / "error.txt", tb)
    shutil.rmtree(spec.scratch, ignore_errors=True)


def run_one(spec: TrialSpec) -> dict[str, Any]:
    """Return the row of one trial after running it into its folder (failures recorded).

    The trial runs under ``<study>/.running/<cell-id>/``; once its summary is written the
    whole folder is renamed to ``<study>/<cell-id>`` (one atomic step). Any exception of the
    trial (physics divergence included) gives a failed row and ``error.txt``; interrupts
    (KeyboardInterrupt, SystemExit) propagate and leave no folder behind.
    """
    # Imported here: the trial pulls in torch and MuJoCo, which a worker may import only
    # after `_init_worker` has set its thread limits.
    from testbed.app.trial import Trial
    from testbed.app.worlds import trial_config

    t0 = time.perf_counter()
    run_dir: Path | None = None
    # A finished trial run again to record it stays in place until its rerun is complete.
    finished = read_summary(spec.folder) is not None
    try:
        for stale in (spec.scratch,) if finished else (spec.folder, spec.scratch):
            if stale.exists():
                shutil.rmtree(stale)
        trial = Trial(trial_config(spec.data), out_root=spec.scratch)
        run_dir = trial.run_dir
        summary = trial.run()
        if spec.folder.exists():
            shutil.rmtree(spec.folder)
        os.rename(run_dir, spec.folder)
        shutil.rmtree(spec.scratch, ignore_errors=True)
        return row_of(spec, summary)
    except Exception as exc:
        fault = _output_fault(exc)
        if fault is not None:  # the disk is full or unwritable: stop the study, keep nothing
            for partial in (spec.scratch,) if finished else (spec.scratch, spec.folder):
                shutil.rmtree(partial, ignore_errors=True)
            if fault is exc:
                raise
            raise fault from None
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        try:
            _record_failure(spec, traceback.format_exc(), run_dir)
        except OSError as rec_exc:
            fault = write_error(rec_exc, spec.folder)
            if fault is None:
                raise
            raise fault from None
        error = f"{type(exc).__name__}: {first}"[:300]
        return row_of(spec, None, error=error, wall=time.perf_counter() - t0)


def _error_of(folder: Path) -> str:
    try:
        lines = [ln for ln in (folder / "error.txt").read_text().splitlines() if ln.strip()]
    except OSError:
        return ""
    return lines[-1].strip()[:300] if lines else "failed"


def collect(spec: TrialSpec) -> dict[str, Any] | None:
    """Return the row of a trial from its folder (done or failed), or None if it has not run."""
    summary = read_summary(spec.folder)
    if summary is not None:
        return row_of(spec, summary)
    if (spec.folder / "error.txt").is_file():
        return row_of(spec, None, error=_error_of(spec.folder))
    return None


_NOT_OUTCOMES = ("record", "study")
"""Fields that change what is logged or where, not what happens: `record`, and `study`, the
name of the folder a trial was written under (a finished trial copied in from another study
of the same settings counts as finished)."""


def _changed_fields(old: Mapping[str, Any], new: Mapping[str, Any], prefix: str = "") -> list:
    """Return the dotted fields present in both configs whose values differ."""
    out = []
    for k in old.keys() & new.keys():
        a, b = old[k], new[k]
        if isinstance(a, Mapping) and isinstance(b, Mapping):
            out += _changed_fields(a, b, f"{prefix}{k}.")
        elif a != b and not (a is None and isinstance(b, float) and not math.isfinite(b)):
            out.append(f"{prefix}{k}")  # (JSON stores a non-finite number as null)
    return sorted(out)


def _recover(spec: TrialSpec) -> dict[str, Any] | None:
    """Return the summary of a finished trial, moving one finished in scratch into place."""
    summary = read_summary(spec.folder)
    if summary is None:
        done = [p for p in spec.scratch.glob("*/*") if read_summary(p) is not None]
        if len(done) == 1:  # killed between the summary and the move
            if spec.folder.exists():
                shutil.rmtree(spec.folder)
            os.rename(done[0], spec.folder)
            summary = read_summary(spec.folder)
        shutil.rmtree(spec.scratch, ignore_errors=True)
    if summary is None:
        return None
    try:
        old = json.loads((spec.folder / "config.json").read_text())
    except (OSError, ValueError):
        return summary
    # Recording only observes (same seed, same trial), so a trial recorded by hand with
    # `fourcnet run --record true --overwrite` (for the map-sequence figure) still counts.
    changed = [f for f in _changed_fields(old, spec.config) if f not in _NOT_OUTCOMES]
    if changed:
        raise _Stale(spec.folder, changed)
    return summary


class _Stale(Exception):
    """A finished trial whose config.json differs from what the study file gives now."""

    def __init__(self, folder: Path, fields: list[str]) -> None:
        super().__init__(folder)
        self.folder, self.fields = folder, fields


# -- backends --------------------------------------------------------------------------------


def _init_worker() -> None:
    """Limit a worker process to one thread (set before torch is imported) and tie it to its
    parent: Ctrl-C is the parent's to handle (it stops the workers), and a killed study
    leaves no trial running."""
    os.environ.update(THREAD_ENV)
    import torch  # after the thread limits

    torch.set_num_threads(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.uname().sysname == "Linux":
        pr_set_pdeathsig = 1
        ctypes.CDLL(None).prctl(pr_set_pdeathsig, int(signal.SIGTERM))


def _died_row(spec: TrialSpec, why: str) -> dict[str, Any]:
    _record_failure(spec, why + "\n", None)
    return row_of(spec, None, error=why)


def _run_local(specs: list[TrialSpec], workers: int, retries: int) -> Iterator[dict[str, Any]]:
    """Yield the rows of ``specs`` run on ``workers`` spawned processes (in-process if 1)."""
    if workers <= 1:
        for spec in specs:
            yield run_one(spec)
        return
    ctx = multiprocessing.get_context("spawn")
    pending, tries = list(specs), dict.fromkeys((s.cell_id for s in specs), 0)
    while pending:
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker)
        futures = {pool.submit(run_one, s): s for s in pending}
        pending = []
        try:
            left = set(futures)
            full_since: float | None = None
            while left:
                done, left = wait(left, timeout=1.0, return_when=FIRST_COMPLETED)
                if not done:  # a worker stuck on a full disk must not hold the study
                    full_since = _still_full(specs[0].folder, full_since)
                    continue
                full_since = None
                for fut in done:
                    spec = futures[fut]
                    try:
                        row = fut.result()
                    except BrokenProcessPool:
                        tries[spec.cell_id] += 1
                        if tries[spec.cell_id] <= retries:
                            pending.append(spec)
                            continue
                        row = _died_row(spec, "WorkerLost: the worker process died")
                    yield row
        finally:
            _stop_pool(pool)


def _still_full(folder: Path, since: float | None) -> float | None:
    """Return since when the file system of ``folder`` has been full (None: it is not);
    raise `OutputFull` once that is longer than `FULL_DISK_S` with no trial finishing."""
    try:
        full = os.statvfs(folder).f_bavail == 0
    except OSError:
        full = False
    if not full:
        return None
    now = time.monotonic()
    since = now if since is None else since
    if now - since > FULL_DISK_S:
        raise OutputFull(f"{folder}: no space left on the device (ENOSPC); free some space or "
                         "pick another output folder (--out), then rerun")
    return since


def _stop_pool(pool: ProcessPoolExecutor) -> None:
    """Stop the workers of ``pool`` within `TEARDOWN_S` seconds (SIGTERM, then SIGKILL) and
    shut it down without waiting for running trials: a study never hangs on its workers."""
    procs = list((getattr(pool, "_processes", None) or {}).values())
    for proc in procs:
        proc.terminate()
    deadline = time.monotonic() + TEARDOWN_S
    for proc in procs:
        proc.join(timeout=max(0.0, deadline - time.monotonic()))
    for proc in procs:
        if proc.is_alive():
            proc.kill()
            proc.join(timeout=1.0)
    pool.shutdown(wait=False, cancel_futures=True)


def _ray_trial(spec: TrialSpec) -> dict[str, Any]:
    """Return `run_one` of ``spec`` in a Ray worker limited to one thread."""
    os.environ.update(THREAD_ENV)
    import torch  # after the thread limits

    torch.set_num_threads(1)
    return run_one(spec)


def _run_ray(specs: list[TrialSpec], address: str, retries: int) -> Iterator[dict[str, Any]]:
    """Yield the rows of ``specs`` run as Ray tasks (`testbed.core.tasks.ray_tasks`); a
    trial whose worker or node was lost past ``retries`` is a failed row."""
    for i, row, error in ray_tasks(_ray_trial, specs, address, retries):
        yield row if error is None else _died_row(specs[i], error)




# -- the whole study -------------------------------------------------------------------------


class _Lock:
    """An exclusive lock on the study folder (released by the kernel if the holder dies)."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / ".lock"

    def __enter__(self) -> _Lock:
        with writing(self.path):
            self._f = open(self.path, "w")  # noqa: SIM115 - closed in __exit__
        try:
            fcntl.flock(self._f, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            self._f.close()
            raise ConfigError(f"{self.path.parent} is in use by another fourcnet study; wait "
                              "for it or give another --out") from None
        return self

    def __exit__(self, *exc: object) -> None:
        self._f.close()


STUDY_RECORD = "study.json"
"""The study folder's record of the study file it was made from: path and content hash."""


def _claim(folder: Path, study: Study, overwrite: bool) -> None:
    """Record ``study``'s file in ``folder``/study.json; raise ConfigError when the folder was
    made from another study file of the same name (other path and other content) and not
    ``overwrite``. The same file, even edited, resumes; so does a copy of it elsewhere, and a
    folder copied in under another study name."""
    digest = study_digest(study.path)
    path = str(Path(study.path).resolve())
    try:
        old = json.loads((folder / STUDY_RECORD).read_text())
    except (OSError, ValueError):
        old = None
    if isinstance(old, dict) and not overwrite:
        # A folder copied in under another study name is that study's to take over.
        same_name = old.get("name", study.name) == study.name
        if same_name and old.get("file") != path and old.get("sha256") != digest:
            raise ConfigError(
                f"{folder} holds study {study.name!r} made from {old.get('file')}, not "
                f"{study.path}; its results.csv and table.md would be replaced: give another "
                "--out, rename the [study] name, or use --overwrite"
            )
    record = {"name": study.name, "file": path, "sha256": digest}
    write_text_atomic(folder / STUDY_RECORD, json.dumps(record, indent=2) + "\n")


def _progress(total: int, name: str, on: bool):
    if not on or total == 0:
        return None
    from tqdm import tqdm  # only when a bar is shown

    return tqdm(total=total, unit="trial", desc=f"study {name}", dynamic_ncols=True)


def run_study(
    study: Study,
    out: Path = Path("runs/out"),
    only: Mapping[str, Sequence[str]] | None = None,
    workers: int = 1,
    ray: str | None = None,
    progress: bool = False,
    retries: int = DEFAULT_RETRIES,
    overwrite: bool = False,
    record: int | str | None = None,
) -> StudyRun:
    """Return the run of ``study``: its unfinished (sub-)grid trials run, the report written.

    Trials whose folder holds a valid summary are skipped. ``workers`` local processes, or
    Ray tasks when ``ray`` is ``"auto"`` or a cluster address. results.csv, table.md and the
    plots cover every trial of the full grid that has run; they are written at the end and
    also when interrupted (KeyboardInterrupt re-raised after). The folder's ``study.json``
    names the study file it was made from and the hash of its parsed content; another file
    (other path, other content) of the same name is refused unless ``overwrite``. A full or
    unwritable disk stops the study with `OutputFull` / `OutputError` (no report written).

    ``record`` (a number of trials per cell or ``"all"``, `spec.parse_record`) records the
    first trials of each table cell of the selection, in the grid's seed order: unfinished
    ones run with recording on, finished ones without ``recording.rrd`` run again with it.
    """
    # Imported here: the report needs numpy, scipy and matplotlib, which workers (they
    # import this module) must not load before their thread limits are set.
    from testbed.app.study.report import write_report

    all_specs = expand(study, out)
    chosen = {s.cell_id for s in expand(study, out, only)} if only else None
    folder = Path(all_specs[0].out) if all_specs else Path(out).resolve() / study.name
    ensure_dir(folder, "--out")
    run = StudyRun(study, folder, all_specs, [])
    with _Lock(folder):
        for tmp in folder.glob(".*.tmp"):
            tmp.unlink()
        rows: dict[str, dict[str, Any]] = {}
        todo, stale = [], []
        selected = [s for s in all_specs if chosen is None or s.cell_id in chosen]
        to_record = record_scope(selected, record) if record is not None else set()
        stored: dict[str, float] = {}  # team coverage of finished trials rerun to record them
        for spec in selected:
            try:
                summary = _recover(spec)
            except _Stale as exc:
                stale.append(exc)
                continue
            if spec.cell_id in to_record:
                if summary is None:
                    todo.append(recorded(spec))
                    continue
                if not (spec.folder / "recording.rrd").is_file():
                    stored[spec.cell_id] = float(summary["team_coverage"])
                    todo.append(recorded(spec))
                    continue
            if summary is not None:
                rows[spec.cell_id] = row_of(spec, summary)
            else:
                todo.append(spec)
        if stale:
            raise ConfigError(
                f"{len(stale)} finished trials of {folder} ran with other settings than "
                f"{study.path} gives now (e.g. {stale[0].folder.name}: "
                f"{', '.join(stale[0].fields[:3])}); delete them to rerun, or use another --out"
            )
        _claim(folder, study, overwrite)
        shutil.rmtree(folder / RUNNING, ignore_errors=True)
        run.skipped = len(selected) - len(todo)
        write_text_atomic(folder / "study.toml", study.path.read_text())
        backend = _run_ray(todo, ray, retries) if ray else _run_local(todo, workers, retries)
        bar = _progress(len(todo), study.name, progress)
        failed_write = False
        try:
            for row in backend:
                rows[row["trial"]] = row
                run.ran += 1
                run.failed += row["status"] != "ok"
                if row["trial"] in stored:
                    run.rerecorded += 1
                    old, new = stored[row["trial"]], row["team_coverage"]
                    if new is not None and new != old:
                        run.differed.append((row["trial"], old, new))
                if bar is not None:
                    bar.set_postfix(done=run.ran - run.failed, failed=run.failed,
                                    left=len(todo) - run.ran, refresh=False)
                    bar.update(1)
        except BaseException as exc:
            failed_write = _output_fault(exc) is not None
            raise
        finally:
            backend.close()  # stops workers still running when interrupted
            if bar is not None:
                bar.close()
            for spec in all_specs:
                if spec.cell_id not in rows:
                    row = collect(spec)
                    if row is not None:
                        rows[spec.cell_id] = row
            run.rows = [rows[s.cell_id] for s in all_specs if s.cell_id in rows]
            shutil.rmtree(folder / RUNNING, ignore_errors=True)
            if not failed_write:  # a full or unwritable disk takes no report either
                write_report(run)
    return run
