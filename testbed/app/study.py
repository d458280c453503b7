"""Studies: a TOML grid of trials (paper Table II), validated up front and run resumably.

A study file has three tables::

    [study]                  # name (the output folder), reference method, description
    [base]                   # TrialConfig fields shared by every trial (nested tables)
    [grid]                   # axes: predictor, world, size ("15x15"), budget, layout, seed,
                             # and any dotted TrialConfig field ("sim.comms.csp", robots)

Every trial of the grid's product is built with `testbed.app.worlds.trial_config` before anything
runs. Trial folders are ``<out>/<name>/<cell-id>``: the cell id is the trial id
(method, world and size, team, layout, budget, seed) followed by every other grid axis
(``__csp-0.5``), so cells never share a folder. A trial runs in ``<out>/<name>/.running/``
and its folder is moved into place once its summary is written; a folder whose summary.json
parses and has ``team_coverage`` is complete and is skipped on a rerun. A trial that raises is
recorded as failed (``error.txt``) and rerun next time. Local processes and Ray tasks both
call `run_one`, so the two backends give the same rows.

This module imports neither torch nor MuJoCo at import time: spawned workers set their thread
limits before the first trial imports them.
"""

from __future__ import annotations

import itertools
import json
import math
import os
import re
import shutil
import sys
import time
import traceback
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Annotated, Any

import tyro

from testbed.core.config import ConfigError, load_toml, merge
from testbed.core.tasks import THREAD_ENV, ray_tasks

ENCODED = ("predictor", "world", "size", "robots", "layout", "budget", "seed")
"""Grid axes that TrialConfig.trial_id already spells; every other axis is added to the
cell id."""
COLUMNS = ("predictor", "world", "size", "budget", "layout", "seed")
"""The first columns of results.csv (from each trial's resolved config)."""
RESULTS = ("team_coverage", "sweep_limit", "efficiency")
"""Summary values copied into results.csv: team coverage (% of the map), the sweep limit (the
most coverage the budgets could buy, %) and efficiency (coverage as % of the sweep limit);
read with ``.get`` so a summary without one leaves it empty."""
DEFAULT_RETRIES = 2
"""Times a trial is resubmitted after its worker process died (not after it raised)."""
_RUNNING = ".running"
_STUDY_KEYS = {"name", "reference", "description"}


@dataclass(frozen=True)
class Study:
    """A parsed, checked study file."""

    path: Path
    """The TOML file it was read from."""
    name: str
    """Study name: the output folder ``<out>/<name>/`` and every trial's TrialConfig.study."""
    reference: str | None
    """Method the Wilcoxon tests compare against (one of the predictor values), or None."""
    description: str
    """Free text, copied into table.md."""
    base: dict[str, Any]
    """Nested TrialConfig fields shared by every trial."""
    axes: tuple[tuple[str, tuple[Any, ...]], ...]
    """Grid axes in file order: ``(key, values)``; key ``size`` or a dotted TrialConfig path."""

    def values(self, axis: str) -> tuple[Any, ...]:
        """Return the values of grid axis ``axis`` (empty when it is not a grid axis)."""
        return dict(self.axes).get(axis, ())


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a study: what a worker needs to run it and to name its row."""

    study: str
    """Study name."""
    cell: tuple[tuple[str, Any], ...]
    """The grid value of every axis, in axis order."""
    data: dict[str, Any] = field(hash=False)
    """Nested TrialConfig fields (base + cell), as given to `trial_config`."""
    config: dict[str, Any] = field(hash=False)
    """The resolved TrialConfig as a dict (what config.json holds)."""
    cell_id: str
    """Folder name inside the study folder."""
    out: str
    """Absolute path of the study folder ``<out>/<name>``."""

    @property
    def folder(self) -> Path:
        """Return the trial's folder ``<out>/<name>/<cell-id>``."""
        return Path(self.out) / self.cell_id

    @property
    def scratch(self) -> Path:
        """Return the folder the trial runs in before it is moved into place."""
        return Path(self.out) / _RUNNING / self.cell_id


# -- the study file --------------------------------------------------------------------------


def _flatten(table: Mapping[str, Any], prefix: str = "") -> dict[str, Any]:
    out: dict[str, Any] = {}
    for k, v in table.items():
        if isinstance(v, Mapping):
            out.update(_flatten(v, f"{prefix}{k}."))
        else:
            out[f"{prefix}{k}"] = v
    return out


def _nest(path: str, value: Any) -> dict[str, Any]:
    out: dict[str, Any] = value
    for part in reversed(path.split(".")):
        out = {part: out}
    return out


def parse_size(value: Any, where: str) -> tuple[float, float]:
    """Return a world size ``(x, y)`` in metres from ``"15x15"``, ``15`` or ``[15, 15]``."""
    try:
        if isinstance(value, str):
            parts = [float(p) for p in value.lower().split("x")]
        elif isinstance(value, int | float) and not isinstance(value, bool):
            parts = [float(value)]
        else:
            parts = [float(p) for p in value]
    except (TypeError, ValueError):
        parts = []
    if len(parts) == 1:
        parts = parts * 2
    if len(parts) != 2:
        raise ConfigError(f"{where} = {value!r}: a size is 'WxH' in metres, e.g. '15x15'")
    return parts[0], parts[1]


def label(axis: str, value: Any) -> str:
    """Return the text of a grid value in results.csv and on the command line (``15x15``)."""
    if axis == "size":
        return "x".join(f"{v:g}" for v in value)
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, float):
        return f"{value:.12g}"
    if isinstance(value, list | tuple):
        return ",".join(label("", v) for v in value)
    return str(value)


def _axis_data(axis: str, value: Any) -> dict[str, Any]:
    if axis == "size":
        return {"terrain": {"size": list(value)}}
    return _nest(axis, value)


def load_study(path: Path) -> Study:
    """Return the checked study of TOML file ``path`` (ConfigError naming the file and key)."""
    path = Path(path)
    data = load_toml(path, "study file")
    unknown = sorted(set(data) - {"study", "base", "grid"})
    if unknown:
        raise ConfigError(f"{path}: unknown table [{unknown[0]}]; a study has [study], [base], "
                          "[grid]")
    head = data.get("study")
    if not isinstance(head, Mapping):
        raise ConfigError(f"{path}: missing [study] table with name = \"...\"")
    bad = sorted(set(head) - _STUDY_KEYS)
    if bad:
        raise ConfigError(f"{path}: unknown key [study] {bad[0]}; valid: "
                          f"{', '.join(sorted(_STUDY_KEYS))}")
    name = head.get("name")
    if not isinstance(name, str) or not re.fullmatch(r"[A-Za-z0-9][A-Za-z0-9._-]*", name):
        raise ConfigError(f"{path}: [study] name = {name!r}; use a plain folder name "
                          "(letters, digits, . _ -)")
    reference = head.get("reference")
    if reference is not None and not isinstance(reference, str):
        raise ConfigError(f"{path}: [study] reference = {reference!r}; expected a method name")
    description = head.get("description", "")
    if not isinstance(description, str):
        raise ConfigError(f"{path}: [study] description must be a string")

    base = data.get("base", {})
    if not isinstance(base, Mapping):
        raise ConfigError(f"{path}: [base] must be a table of TrialConfig fields")
    base = dict(base)
    if "study" in base:
        raise ConfigError(f"{path}: [base] study: the study's [study] name sets it; remove it")
    if "size" in base:
        size = parse_size(base.pop("size"), f"{path}: [base] size")
        base = merge(base, {"terrain": {"size": list(size)}})

    grid = data.get("grid", {})
    if not isinstance(grid, Mapping):
        raise ConfigError(f"{path}: [grid] must be a table of axes (key = [values])")
    axes: list[tuple[str, tuple[Any, ...]]] = []
    flat_base = _flatten(base)
    for key, values in _flatten(grid).items():
        where = f"{path}: [grid] {key}"
        axis = "size" if key == "terrain.size" else key
        if axis == "study":
            raise ConfigError(f"{where}: the study's [study] name sets it; remove it")
        if any(a == axis for a, _ in axes):
            raise ConfigError(f"{where}: the axis is given twice (size and terrain.size)")
        if not isinstance(values, list) or not values:
            raise ConfigError(f"{where} = {values!r}: an axis is a non-empty list; put a fixed "
                              "value in [base]")
        field_path = "terrain.size" if axis == "size" else axis
        if field_path in flat_base or any(k.startswith(field_path + ".") for k in flat_base):
            raise ConfigError(f"{where}: also set in [base]; keep it in one place")
        if axis == "size":
            values = [parse_size(v, where) for v in values]
        labels = [label(axis, v) for v in values]
        dup = next((lab for lab in labels if labels.count(lab) > 1), None)
        if dup is not None:
            raise ConfigError(f"{where}: value {dup} is listed twice")
        axes.append((axis, tuple(values)))
    study = Study(path, name, reference, description, base, tuple(axes))
    methods = study.values("predictor") or (base.get("predictor", "4cnet"),)
    if reference is not None and reference not in methods:
        raise ConfigError(f"{path}: [study] reference = {reference!r} is not one of the "
                          f"methods ({', '.join(map(str, methods))})")
    return study


# -- expansion -------------------------------------------------------------------------------


def parse_only(items: Sequence[str]) -> dict[str, list[str]]:
    """Return ``{axis: [values]}`` of ``--only AXIS=V1,V2`` arguments."""
    out: dict[str, list[str]] = {}
    for item in items:
        axis, sep, vals = item.partition("=")
        values = [v.strip() for v in vals.split(",") if v.strip()]
        if not sep or not axis.strip() or not values:
            raise ConfigError(f"--only {item!r}: expected AXIS=V1,V2 (e.g. predictor=npe,4cnet)")
        out.setdefault(axis.strip(), []).extend(values)
    return out


def _matches(axis: str, value: Any, text: str) -> bool:
    if label(axis, value) == text:
        return True
    if axis == "size":
        try:
            return parse_size(text, "") == tuple(value)
        except ConfigError:
            return False
    if isinstance(value, int | float) and not isinstance(value, bool):
        try:
            return float(text) == float(value)
        except ValueError:
            return False
    return False


def _select(study: Study, only: Mapping[str, Sequence[str]]) -> dict[str, tuple[Any, ...]]:
    """Return the grid axes restricted by ``only`` (ConfigError for unknown axes or values)."""
    axes = dict(study.axes)
    for axis, texts in only.items():
        key = "size" if axis == "terrain.size" else axis
        if key not in axes:
            raise ConfigError(f"--only {axis}: not a grid axis of {study.path}; axes: "
                              f"{', '.join(axes) or '(none)'}")
        keep = []
        for text in texts:
            hit = [v for v in axes[key] if _matches(key, v, text)]
            if not hit:
                raise ConfigError(f"--only {axis}={text}: not in the grid of {study.path}; "
                                  f"values: {', '.join(label(key, v) for v in axes[key])}")
            keep += [v for v in hit if v not in keep]
        axes[key] = tuple(v for v in axes[key] if v in keep)  # grid order
    return axes


def _extras_names(axes: Sequence[str]) -> dict[str, str]:
    """Return the cell-id name of each axis trial_id does not spell (last field name if unique)."""
    extra = [a for a in axes if a not in ENCODED]
    short = {a: a.rsplit(".", 1)[-1] for a in extra}
    counts = {s: list(short.values()).count(s) for s in short.values()}
    return {a: (s if counts[s] == 1 else a.replace(".", "-")) for a, s in short.items()}


def _safe(text: str) -> str:
    return re.sub(r"[^A-Za-z0-9._-]+", "_", text)


def expand(
    study: Study, out: Path, only: Mapping[str, Sequence[str]] | None = None
) -> list[TrialSpec]:
    """Return every trial of the (sub-)grid, each TrialConfig built and checked.

    ``out`` is the root of study folders (the study's folder is ``out/<name>``). Errors name
    the file and the key: ``[base]``, ``[grid] KEY = VALUE`` for a value that is wrong on its
    own, or the grid cell for a combination that is.
    """
    from testbed.app.worlds import trial_config
    from testbed.core.config import to_dict

    axes = _select(study, only or {})
    keys = list(axes)
    base = merge(study.base, {"study": study.name})

    def build(cell: Mapping[str, Any]) -> tuple[dict[str, Any], Any]:
        data = base
        for k, v in cell.items():
            data = merge(data, _axis_data(k, v))
        return data, trial_config(data)

    # Name the culprit: [base] on its own, then each grid value on its own over [base]; the
    # product below catches combinations that are wrong only together.
    try:
        build({})
    except ConfigError as exc:
        raise ConfigError(f"{study.path}: [base]: {exc}") from None
    for k, values in study.axes:
        for v in values:
            try:
                build({k: v})
            except ConfigError as exc:
                raise ConfigError(f"{study.path}: [grid] {k} = {label(k, v)}: {exc}") from None

    names = _extras_names(keys)
    study_dir = str(Path(out).resolve() / study.name)
    specs: list[TrialSpec] = []
    seen: dict[str, tuple[tuple[str, Any], ...]] = {}
    for combo in itertools.product(*(axes[k] for k in keys)):
        cell = dict(zip(keys, combo, strict=True))
        try:
            data, cfg = build(cell)
        except ConfigError as exc:
            where = ", ".join(f"{k}={label(k, v)}" for k, v in cell.items())
            raise ConfigError(f"{study.path}: [grid] cell {where}: {exc}") from None
        cell_id = cfg.trial_id + "".join(
            f"__{_safe(names[k])}-{_safe(label(k, v))}" for k, v in cell.items() if k in names
        )
        key = tuple(cell.items())
        if cell_id in seen:
            raise ConfigError(
                f"{study.path}: [grid] cells {dict(seen[cell_id])} and {cell} both make trial "
                f"folder {cell_id}; make the axes differ in a field the folder name spells"
            )
        seen[cell_id] = key
        specs.append(TrialSpec(study.name, key, data, to_dict(cfg), cell_id, study_dir))
    return specs


# -- one trial -------------------------------------------------------------------------------


def read_summary(folder: Path) -> dict[str, Any] | None:
    """Return the summary of a complete trial folder (valid summary.json), else None."""
    try:
        summary = json.loads((Path(folder) / "summary.json").read_text())
    except (OSError, ValueError):
        return None
    if not isinstance(summary, dict) or not isinstance(summary.get("team_coverage"), int | float):
        return None
    return summary


def row_of(
    spec: TrialSpec,
    summary: Mapping[str, Any] | None,
    error: str = "",
    wall: float | None = None,
) -> dict[str, Any]:
    """Return the results.csv row of a trial: its axes, status, results (None if failed)."""
    cfg = spec.config
    row: dict[str, Any] = {
        "predictor": cfg["predictor"],
        "world": cfg["world"],
        "size": label("size", cfg["terrain"]["size"]),
        "budget": cfg["budget"],
        "layout": cfg["layout"],
        "seed": cfg["seed"],
    }
    for k, v in spec.cell:
        if k not in COLUMNS:
            row[k] = label(k, v)
    ok = summary is not None
    row["status"] = "ok" if ok else "failed"
    for k in RESULTS:
        v = summary.get(k) if ok else None
        row[k] = float(v) if isinstance(v, int | float) else None
    row["sim_time"] = float(summary["sim_time"]) if ok and "sim_time" in summary else None
    for col, key in (("robots_tipped", "tipped_over"), ("robots_gave_up", "gave_up")):
        row[col] = sum(bool(r.get(key)) for r in summary.get("robots", [])) if ok else None
    row["wall_s"] = float(summary.get("wall_time", 0.0)) if ok else wall
    row["trial"] = spec.cell_id
    row["error"] = error
    return row


def _write_text_atomic(path: Path, text: str) -> None:
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        tmp.write_text(text)
        os.replace(tmp, path)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def _record_failure(spec: TrialSpec, tb: str, run_dir: Path | None) -> None:
    """Keep what the trial wrote (moved into its folder) and write error.txt beside it."""
    folder = spec.folder
    if folder.exists():
        shutil.rmtree(folder)
    if run_dir is not None and run_dir.is_dir():
        os.rename(run_dir, folder)
    folder.mkdir(parents=True, exist_ok=True)
    if not (folder / "config.json").is_file():
        _write_text_atomic(folder / "config.json", json.dumps(spec.config, indent=2) + "\n")
    _write_text_atomic(folder / "error.txt", tb)
    shutil.rmtree(spec.scratch, ignore_errors=True)


def run_one(spec: TrialSpec) -> dict[str, Any]:
    """Return the row of one trial after running it into its folder (failures recorded).

    The trial runs under ``<study>/.running/<cell-id>/``; once its summary is written the
    whole folder is renamed to ``<study>/<cell-id>`` (one atomic step). Any exception of the
    trial (physics divergence included) gives a failed row and ``error.txt``; interrupts
    (KeyboardInterrupt, SystemExit) propagate and leave no folder behind.
    """
    from testbed.app.trial import Trial
    from testbed.app.worlds import trial_config

    t0 = time.perf_counter()
    run_dir: Path | None = None
    try:
        for stale in (spec.folder, spec.scratch):
            if stale.exists():
                shutil.rmtree(stale)
        trial = Trial(trial_config(spec.data), out_root=spec.scratch)
        run_dir = trial.run_dir
        summary = trial.run()
        os.rename(run_dir, spec.folder)
        shutil.rmtree(spec.scratch, ignore_errors=True)
        return row_of(spec, summary)
    except Exception as exc:
        first = str(exc).strip().splitlines()[0] if str(exc).strip() else ""
        _record_failure(spec, traceback.format_exc(), run_dir)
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
    import signal

    os.environ.update(THREAD_ENV)
    import torch

    torch.set_num_threads(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    if os.uname().sysname == "Linux":
        import ctypes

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
    import multiprocessing
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
    from concurrent.futures.process import BrokenProcessPool

    ctx = multiprocessing.get_context("spawn")
    pending, tries = list(specs), dict.fromkeys((s.cell_id for s in specs), 0)
    while pending:
        pool = ProcessPoolExecutor(workers, mp_context=ctx, initializer=_init_worker)
        futures = {pool.submit(run_one, s): s for s in pending}
        pending = []
        try:
            left = set(futures)
            while left:
                done, left = wait(left, return_when=FIRST_COMPLETED)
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
            # Never wait for running trials on an interrupt: stop the workers.
            procs = list((getattr(pool, "_processes", None) or {}).values())
            for proc in procs:
                proc.terminate()
            for proc in procs:
                proc.join(timeout=10)
            pool.shutdown(wait=False, cancel_futures=True)


def _ray_trial(spec: TrialSpec) -> dict[str, Any]:
    """Return `run_one` of ``spec`` in a Ray worker limited to one thread."""
    os.environ.update(THREAD_ENV)
    import torch

    torch.set_num_threads(1)
    return run_one(spec)


def _run_ray(specs: list[TrialSpec], address: str, retries: int) -> Iterator[dict[str, Any]]:
    """Yield the rows of ``specs`` run as Ray tasks (`testbed.core.tasks.ray_tasks`); a
    trial whose worker or node was lost past ``retries`` is a failed row."""
    for i, row, error in ray_tasks(_ray_trial, specs, address, retries):
        yield row if error is None else _died_row(specs[i], error)


# -- the whole study -------------------------------------------------------------------------


@dataclass
class StudyRun:
    """What `run_study` did and every row of the study's grid that has a result."""

    study: Study
    """The study."""
    folder: Path
    """The study folder ``<out>/<name>``."""
    specs: list[TrialSpec]
    """Every trial of the full grid, in grid order."""
    rows: list[dict[str, Any]]
    """Rows of the full grid's trials that have run (ok or failed), in grid order."""
    ran: int = 0
    """Trials run now."""
    skipped: int = 0
    """Trials of the selection found complete and skipped."""
    failed: int = 0
    """Trials run now that failed."""


class _Lock:
    """An exclusive lock on the study folder (released by the kernel if the holder dies)."""

    def __init__(self, folder: Path) -> None:
        self.path = folder / ".lock"

    def __enter__(self) -> _Lock:
        import fcntl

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


def _progress(total: int, name: str, on: bool):
    if not on or total == 0:
        return None
    from tqdm import tqdm

    return tqdm(total=total, unit="trial", desc=f"study {name}", dynamic_ncols=True)


def run_study(
    study: Study,
    out: Path = Path("runs/out"),
    only: Mapping[str, Sequence[str]] | None = None,
    workers: int = 1,
    ray: str | None = None,
    progress: bool = False,
    retries: int = DEFAULT_RETRIES,
) -> StudyRun:
    """Return the run of ``study``: its unfinished (sub-)grid trials run, the report written.

    Trials whose folder holds a valid summary are skipped. ``workers`` local processes, or
    Ray tasks when ``ray`` is ``"auto"`` or a cluster address. results.csv, table.md and the
    plots cover every trial of the full grid that has run; they are written at the end and
    also when interrupted (KeyboardInterrupt re-raised after).
    """
    from testbed.app.study_report import write_report

    all_specs = expand(study, out)
    chosen = {s.cell_id for s in expand(study, out, only)} if only else None
    folder = Path(all_specs[0].out) if all_specs else Path(out).resolve() / study.name
    folder.mkdir(parents=True, exist_ok=True)
    run = StudyRun(study, folder, all_specs, [])
    with _Lock(folder):
        for tmp in folder.glob(".*.tmp"):
            tmp.unlink()
        rows: dict[str, dict[str, Any]] = {}
        todo, stale = [], []
        for spec in all_specs:
            if chosen is not None and spec.cell_id not in chosen:
                continue
            try:
                summary = _recover(spec)
            except _Stale as exc:
                stale.append(exc)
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
        shutil.rmtree(folder / _RUNNING, ignore_errors=True)
        run.skipped = (len(chosen) if chosen is not None else len(all_specs)) - len(todo)
        _write_text_atomic(folder / "study.toml", study.path.read_text())
        backend = _run_ray(todo, ray, retries) if ray else _run_local(todo, workers, retries)
        bar = _progress(len(todo), study.name, progress)
        try:
            for row in backend:
                rows[row["trial"]] = row
                run.ran += 1
                run.failed += row["status"] != "ok"
                if bar is not None:
                    bar.set_postfix(done=run.ran - run.failed, failed=run.failed,
                                    left=len(todo) - run.ran, refresh=False)
                    bar.update(1)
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
            shutil.rmtree(folder / _RUNNING, ignore_errors=True)
            write_report(run)
    return run


# -- command line ----------------------------------------------------------------------------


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


def main(argv: list[str], prog: str = "fourcnet study") -> int:
    """Run ``fourcnet study``; return the exit code (130 when interrupted)."""
    import signal

    from testbed.core.cli import parse

    args = parse(StudyArgs, argv, prog, StudyArgs.__doc__)
    study = load_study(args.file)
    only = parse_only(args.only)
    if args.workers < 1:
        raise ConfigError(f"--workers {args.workers}: give at least 1")
    previous = signal.getsignal(signal.SIGTERM)

    def _term(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt(f"signal {signum}")

    signal.signal(signal.SIGTERM, _term)  # a kill runs the same cleanup as Ctrl-C
    try:
        run = run_study(study, args.out, only, workers=args.workers, ray=args.ray,
                        progress=args.progress)
    except KeyboardInterrupt:
        print(f"fourcnet study: interrupted; finished trials are kept in "
              f"{args.out / study.name}; rerun the same command to resume")
        return 130
    finally:
        signal.signal(signal.SIGTERM, previous)
    ok = sum(r["status"] == "ok" for r in run.rows)
    failed = [r for r in run.rows if r["status"] == "failed"]
    print(f"study {study.name}: ran {run.ran} trials ({run.failed} failed), skipped "
          f"{run.skipped} finished; {ok} of {len(run.specs)} trials of the grid done")
    for name in ("results.csv", "table.md"):
        print(f"  {run.folder / name}")
    if failed:
        # A batch job must see it: exit 1 (a run that could not finish), as `fourcnet run`.
        print(f"fourcnet study: {len(failed)} trial(s) failed, e.g. {failed[0]['trial']}: "
              f"{failed[0]['error']} (each folder's error.txt has the traceback); rerun the "
              "same command to retry only those", file=sys.stderr)
        return 1
    return 0
