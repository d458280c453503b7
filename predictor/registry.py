"""Predictors selectable by name (``fourcnet run --predictor NAME``)."""

from __future__ import annotations

from collections.abc import Callable

from predictor.base import NonPredictive, Oracle, Predictor
from testbed.maps import GridMap

# Each factory receives the world's ground truth; only the oracle may look at it.
_FACTORIES: dict[str, Callable[[GridMap], Predictor]] = {
    "npe": lambda truth: NonPredictive(),
    "oracle": lambda truth: Oracle(truth),
}


def register(name: str, factory: Callable[[GridMap], Predictor]) -> None:
    """Register ``factory(truth) -> Predictor`` under ``name``."""
    _FACTORIES[name] = factory


def names() -> list[str]:
    """Return the registered predictor names."""
    return sorted(_FACTORIES)


def make(name: str, truth: GridMap) -> Predictor:
    """Return the predictor called ``name``; raise naming the valid choices."""
    if name not in _FACTORIES:
        raise ValueError(f"unknown predictor {name!r}; choose one of {', '.join(names())}")
    return _FACTORIES[name](truth)
