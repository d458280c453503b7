"""Registries of predictors and planners, read from package entry points.

Every method, the core's own included, is an entry point in one of two groups::

    [project.entry-points."fourcnet.predictors"]
    npe = "predictor.catalog:npe"

    [project.entry-points."fourcnet.planners"]
    nearest-frontier = "planner.catalog:nearest_frontier"

The value names a *factory*: ``factory(ctx: Context) -> object of the protocol``. A factory
module must be cheap to import (no torch, no MuJoCo at module level): listing the methods
imports every factory module. `component` marks a factory with its tier (``"core"`` for the
paper's methods, ``"experimental"`` for ablations and variants) and a one-line summary.

Because the registry is read from installed package metadata, a method registered by a
pip-installed package is known in every process: ``fourcnet run``, a study's spawned and Ray
workers, ``fourcnet eval``, the bridge. `register` adds one in-process (tests, notebooks);
spawned workers do not see those.
"""

from __future__ import annotations

import dataclasses
import importlib.metadata
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from testbed.core.config import ConfigError, UserError

TIERS = ("core", "experimental", "plugin")
CORE_DISTRIBUTION = "fourcnet"


@dataclass(frozen=True)
class Context:
    """What a component may be built from (one per trial, robot stack or evaluation)."""

    resolution: float | None = None
    """Map resolution in metres per cell; None = the component's own (a learned preset's)."""
    seed: int = 0
    """Trial seed; a component draws its random numbers from generators derived from it."""
    robot: int = 0
    """Index of the robot a per-robot component (a planner) serves: with `seed`, it keys the
    component's own generator (e.g. ``numpy.random.SeedSequence([seed, robot])``)."""
    device: str = "cpu"
    """Where networks run: cpu, cuda, cuda:N or auto."""
    weights: Path | None = None
    """Folder of learned weights; None = the shipped weights (`predictor.weights.weights_dir`)."""
    config: Any = None
    """The component's config (planners: the trial's `PlannerConfig`); None if it has none."""
    truth: Any = None
    """The world's ground truth (a `GridMap`) in trials, for the oracles only; None elsewhere."""


@dataclass(frozen=True)
class Entry:
    """One registered method."""

    name: str
    target: str
    """``module:attribute`` of its factory."""
    distribution: str
    """The installed package that registers it (`CORE_DISTRIBUTION` for the core)."""
    tier: str
    summary: str
    factory: Callable[[Context], Any] | None = None


class PluginError(UserError, RuntimeError):
    """A registered entry point cannot be imported or is not a factory."""


def component(tier: str = "core", summary: str = "") -> Callable:
    """Mark ``factory`` with its tier and one-line summary (read by ``fourcnet predictors``)."""
    if tier not in TIERS:
        raise ValueError(f"tier {tier!r}: choose one of {', '.join(TIERS)}")

    def mark(factory: Callable) -> Callable:
        factory.fourcnet_tier = tier
        factory.fourcnet_summary = summary or (factory.__doc__ or "").strip().split("\n")[0]
        return factory

    return mark


class Registry:
    """Named factories of one kind (``"predictor"`` or ``"planner"``) from one entry-point
    group, loaded on first use."""

    def __init__(self, group: str, kind: str) -> None:
        self.group = group
        self.kind = kind
        self._entries: dict[str, Entry] | None = None
        self._local: dict[str, Entry] = {}

    def _load(self) -> dict[str, Entry]:
        if self._entries is None:
            found: dict[str, Entry] = {}
            for ep in importlib.metadata.entry_points(group=self.group):
                dist = ep.dist.name if ep.dist is not None else "?"
                if ep.name in found and found[ep.name].target != ep.value:
                    raise PluginError(
                        f"{self.kind} {ep.name!r} is registered twice ({found[ep.name].target} "
                        f"by {found[ep.name].distribution}, {ep.value} by {dist}); uninstall one"
                    )
                found[ep.name] = self._entry(ep.name, ep.value, dist, ep.load)
            self._entries = found
        return {**self._entries, **self._local}

    def _entry(self, name: str, target: str, dist: str, load: Callable[[], Any]) -> Entry:
        try:
            factory = load()
        except Exception as exc:  # a broken plugin names itself, it does not crash the list
            raise PluginError(
                f"{self.kind} {name!r} ({target}, from package {dist}) failed to import: "
                f"{type(exc).__name__}: {exc}; fix or uninstall that package"
            ) from None
        if not callable(factory):
            raise PluginError(f"{self.kind} {name!r}: {target} (package {dist}) is not a "
                              "factory function")
        default_tier = "core" if dist == CORE_DISTRIBUTION else "plugin"
        tier = getattr(factory, "fourcnet_tier", default_tier)
        if dist != CORE_DISTRIBUTION and tier != "experimental":
            tier = "plugin"  # only this repository's own methods are core
        summary = getattr(factory, "fourcnet_summary", "") or (
            (factory.__doc__ or "").strip().split("\n")[0]
        )
        return Entry(name, target, dist, tier, summary, factory)

    def register(self, name: str, factory: Callable[[Context], Any], tier: str = "plugin",
                 summary: str = "") -> None:
        """Register ``factory`` under ``name`` in this process only (not in spawned workers:
        for those, register an entry point in an installed package)."""
        if tier not in TIERS:
            raise ValueError(f"tier {tier!r}: choose one of {', '.join(TIERS)}")
        target = f"{getattr(factory, '__module__', '?')}:{getattr(factory, '__name__', '?')}"
        self._local[name] = Entry(name, target, "(in-process)", tier, summary, factory)

    def unregister(self, name: str) -> None:
        """Drop an in-process registration (tests)."""
        self._local.pop(name, None)

    def entries(self) -> list[Entry]:
        """Return every entry, core first, then experimental, then plugins, each by name."""
        return sorted(self._load().values(), key=lambda e: (TIERS.index(e.tier), e.name))

    def names(self, tier: str | None = None) -> list[str]:
        """Return the registered names (of one tier, if given), sorted."""
        return sorted(e.name for e in self._load().values() if tier is None or e.tier == tier)

    def get(self, name: str) -> Entry:
        """Return the entry ``name``; ConfigError listing the names and plugins if unknown."""
        entries = self._load()
        if name not in entries:
            raise ConfigError(self.unknown(name))
        return entries[name]

    def unknown(self, name: str) -> str:
        """Return the message for an unknown ``name``: the names by tier and the plugins."""
        entries = self._load()
        parts = []
        for tier in TIERS:
            names = sorted(e.name for e in entries.values() if e.tier == tier)
            if names:
                parts.append(f"{tier}: {', '.join(names)}")
        plugins = sorted({e.distribution for e in entries.values()
                          if e.distribution != CORE_DISTRIBUTION})
        installed = f"; installed plugin packages: {', '.join(plugins)}" if plugins else (
            "; no plugin packages installed")
        return (f"unknown {self.kind} {name!r}; choose one of ({'; '.join(parts)}){installed} "
                f"(`fourcnet {self.kind}s` lists them)")

    def make(self, name: str, ctx: Context | None = None, **fields: Any) -> Any:
        """Return the component ``name`` built by its factory from ``ctx`` (or from
        ``Context(**fields)``)."""
        entry = self.get(name)
        if ctx is None:
            ctx = Context(**fields)
        elif fields:
            ctx = dataclasses.replace(ctx, **fields)
        return entry.factory(ctx)


def describe(registry: Registry) -> str:
    """Return the table that ``fourcnet predictors`` / ``fourcnet planners`` prints."""
    rows = [(e.name, e.tier, e.distribution, e.summary) for e in registry.entries()]
    width = max([len(r[0]) for r in rows] + [4])
    tw = max([len(r[1]) for r in rows] + [4])
    dw = max([len(r[2]) for r in rows] + [7])
    lines = [f"{'name':<{width}}  {'tier':<{tw}}  {'package':<{dw}}  summary"]
    lines += [f"{n:<{width}}  {t:<{tw}}  {d:<{dw}}  {s}" for n, t, d, s in rows]
    return "\n".join(lines)
