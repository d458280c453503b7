"""Paired tests across methods, as the paper reports them (Table I and Table II).

Every method is measured on the same blocks (a test sample, or a trial's world, size, budget,
layout and seed). A Friedman test asks whether any method differs; post-hoc Wilcoxon
signed-rank tests compare a reference method with each other method, their p-values
Bonferroni-corrected by the number of comparisons. numpy and scipy only, so both the
predictor harness and the study report use it.
"""

from __future__ import annotations

import numpy as np
from scipy import stats

MIN_BLOCKS = 5
"""Fewest complete blocks a test is run on; below it the test is left out."""


def friedman(cols: np.ndarray) -> tuple[float, int] | None:
    """Return ``(p, blocks used)`` of a Friedman test over ``cols [methods, blocks]``, or None.

    Blocks with a non-finite value for any method (a failed trial, an undefined metric) are
    dropped. None when fewer than 3 methods or fewer than `MIN_BLOCKS` complete blocks remain.
    """
    cols = np.asarray(cols, dtype=np.float64)
    ok = np.isfinite(cols).all(axis=0)
    if cols.shape[0] < 3 or ok.sum() < MIN_BLOCKS:
        return None
    with np.errstate(all="ignore"):
        p = stats.friedmanchisquare(*cols[:, ok]).pvalue
    return float(p), int(ok.sum())


def wilcoxon_vs(
    cols: np.ndarray, methods: list[str], reference: str
) -> dict[str, tuple[float, int]]:
    """Return ``{method: (Bonferroni p, blocks used)}`` of ``reference`` against each method.

    ``cols [methods, blocks]``; each pair drops the blocks where either value is non-finite.
    A pair with fewer than `MIN_BLOCKS` blocks, or identical values everywhere, is left out
    (the test is undefined). The correction multiplies by the number of other methods,
    capped at 1. Empty when ``reference`` is not among ``methods``.
    """
    if reference not in methods:
        return {}
    cols = np.asarray(cols, dtype=np.float64)
    others = [m for m in methods if m != reference]
    r = cols[methods.index(reference)]
    out: dict[str, tuple[float, int]] = {}
    for m in others:
        o = cols[methods.index(m)]
        good = np.isfinite(r) & np.isfinite(o)
        if good.sum() < MIN_BLOCKS or np.allclose(r[good], o[good]):
            continue
        p = stats.wilcoxon(r[good], o[good]).pvalue
        out[m] = (float(min(1.0, p * len(others))), int(good.sum()))
    return out
