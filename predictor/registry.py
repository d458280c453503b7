"""Predictors selectable by name (``fourcnet run --predictor NAME``, ``fourcnet eval``).

The names come from the ``fourcnet.predictors`` entry points of the installed packages
(`testbed.core.plugins`): the core methods (`predictor.catalog`), the experimental ones
(`experiments.predictors`) and any plugin's. `fourcnet predictors` lists them, core first.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from predictor.base import Predictor
from testbed.core.maps import GridMap
from testbed.core.plugins import Context, Registry

__all__ = ["PREDICTORS", "Context", "make", "names", "needs_world", "register"]

PREDICTORS = Registry("fourcnet.predictors", "predictor")
"""Every registered predictor, by name."""


def names(tier: str | None = None) -> list[str]:
    """Return the registered predictor names (of one tier: core, experimental, plugin)."""
    return PREDICTORS.names(tier)


def register(name: str, factory: Callable[[Context], Predictor], tier: str = "plugin",
             summary: str = "") -> None:
    """Register ``factory(context) -> Predictor`` under ``name`` in this process (spawned
    study workers do not see it: for those, register an entry point in an installed
    package)."""
    PREDICTORS.register(name, factory, tier, summary)


def needs_world(name: str) -> bool:
    """Return whether predictor ``name`` reads the world's ground truth (its factory is
    marked ``needs_truth``): such a predictor runs in trials only, not in eval or data."""
    return bool(getattr(PREDICTORS.get(name).factory, "needs_truth", False))


def __getattr__(attr: str) -> Any:
    if attr == "NEEDS_WORLD":  # computed on each use: plugins and registrations count
        return frozenset(n for n in names() if needs_world(n))
    raise AttributeError(f"module {__name__!r} has no attribute {attr!r}")


NEEDS_WORLD: frozenset[str]
"""The predictors that read the world's ground truth (the oracles): trials only."""


def make(
    name: str,
    truth: GridMap | None = None,
    resolution: float | None = None,
    seed: int = 0,
    weights: str | Path | None = None,
    device: str = "cpu",
) -> Predictor:
    """Return the predictor called ``name``; an unknown name raises ConfigError listing the
    names by tier and the installed plugins.

    ``truth`` is the world's ground truth (read by the oracles only), ``resolution`` the map
    grid in metres per cell (None: a learned predictor's preset grid), ``weights`` the folder
    of learned weights (None: `testbed.core.resources.weights_dir`), ``device`` ("cpu",
    "cuda", "cuda:N", "auto") where a learned predictor's networks run.
    """
    ctx = Context(resolution=resolution, seed=seed, device=device,
                  weights=Path(weights) if weights else None, truth=truth)
    return PREDICTORS.make(name, ctx)
