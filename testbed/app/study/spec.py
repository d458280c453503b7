"""A study file, its grid of trials and the rows of its results table.

A study file has three tables::

    [study]                  # name (the output folder), reference method, description
    [base]                   # TrialConfig fields shared by every trial (nested tables)
    [grid]                   # axes: predictor, world, size ("15x15"), budget, layout, seed,
                             # and any dotted TrialConfig field ("sim.comms.csp", robots)

`load_study` checks the file; `expand` builds every trial of the grid's product with
`testbed.app.worlds.trial_config` before anything runs. Trial folders are
``<out>/<name>/<cell-id>``: the cell id is the trial id (method, world and size, team, layout,
budget, seed) followed by every other grid axis (``__csp-0.5``), so cells never share a
folder. `record_scope` picks the trials ``--record`` records (the first N of each table cell,
in the grid's seed order) and `recorded` turns a trial into its recorded twin (same cell id:
`record` only observes). `row_of` makes a trial's row of results.csv from its summary.

This module imports neither numpy, torch nor MuJoCo at import time: spawned study workers
import it before their thread limits are set.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import re
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

from testbed.core.config import ConfigError, load_toml, merge, to_dict

ENCODED = ("predictor", "world", "size", "robots", "layout", "budget", "seed", "planner")
"""Grid axes that TrialConfig.trial_id already spells; every other axis is added to the
cell id."""
COLUMNS = ("predictor", "world", "size", "budget", "layout", "seed")
"""The first columns of results.csv (from each trial's resolved config)."""
RESULTS = ("team_coverage", "sweep_limit", "efficiency")
"""Summary values copied into results.csv: team coverage (% of the map), the sweep limit (the
most coverage the budgets could buy, %) and efficiency (coverage as % of the sweep limit);
read with ``.get`` so a summary without one leaves it empty."""
RUNNING = ".running"
"""The folder inside a study folder where trials run before they are moved into place."""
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
        return Path(self.out) / RUNNING / self.cell_id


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


def study_digest(path: Path) -> str:
    """Return the sha256 of a study file's parsed content (comments and layout left out)."""
    data = load_toml(Path(path), "study file")
    text = json.dumps(data, sort_keys=True, default=str)
    return hashlib.sha256(text.encode()).hexdigest()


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
    # Imported here, not at module level: the trial config pulls in the simulator (numpy,
    # MuJoCo), and workers import this module before their thread limits are set.
    from testbed.app.worlds import trial_config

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


# -- recording on demand ---------------------------------------------------------------------

RECORD_ALL = "all"
"""``--record all``: every trial of each cell."""


def parse_record(text: str) -> int | str:
    """Return the ``--record`` value: a number of trials per cell (1 or more) or `RECORD_ALL`."""
    value = text.strip().lower()
    if value == RECORD_ALL:
        return RECORD_ALL
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1:
        raise ConfigError(f"--record {text}: give the number of trials to record per cell (1 or "
                          "more, e.g. --record 1) or all")
    return n


def record_scope(specs: Sequence[TrialSpec], record: int | str) -> set[str]:
    """Return the cell ids of the first ``record`` trials of each table cell of ``specs`` (all
    of them for `RECORD_ALL`): a table cell is every grid axis but ``seed``, and ``specs`` are
    in the grid's order, so its trials come in the grid's seed order."""
    cells: dict[tuple[tuple[str, Any], ...], list[str]] = {}
    for spec in specs:
        key = tuple((k, label(k, v)) for k, v in spec.cell if k != "seed")
        cells.setdefault(key, []).append(spec.cell_id)
    n = None if record == RECORD_ALL else int(record)
    return {cid for ids in cells.values() for cid in ids[:n]}


def recorded(spec: TrialSpec) -> TrialSpec:
    """Return ``spec`` with `record` on; its cell id (the trial id) and results are the same,
    since the recording only observes the trial."""
    return replace(spec, data=merge(spec.data, {"record": True}),
                   config={**spec.config, "record": True})


# -- rows of results.csv ---------------------------------------------------------------------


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
    robots = summary.get("robots", []) if ok else []
    row["exchanges"] = sum(int(r.get("exchanges", 0)) for r in robots) if ok else None
    row["wall_s"] = float(summary.get("wall_time", 0.0)) if ok else wall
    row["trial"] = spec.cell_id
    row["error"] = error
    return row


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
    rerecorded: int = 0
    """Finished trials run again now, with recording on, for ``--record``."""
    differed: list[tuple[str, float, float]] = field(default_factory=list)
    """Of those, ``(cell id, stored, rerun)`` team coverage of each whose rerun gave another
    team coverage than its stored summary."""
