"""Experimental predictors (entry points of ``fourcnet.predictors``, tier experimental).

- ``oracle-obstacles`` / ``oracle-heights``: the true obstacles only, or the true terrain
  heights of free ground only (the rest filled as NPE fills it): what each part of a perfect
  map is worth.
- ``4cnet-sep``: the unet-reg prior with the separate obstacle head and the CN, the prior
  that ``4cnet-cm``'s MPN refines (the MPN study's reference).

Importing this module imports neither torch nor the networks.
"""

from __future__ import annotations

from predictor.base import Predictor
from predictor.catalog import needs_truth, oracle_of
from testbed.core.plugins import Context, component


@needs_truth
@component(tier="experimental", summary="the true obstacles only; unobserved free ground "
                                        "as NPE fills it")
def oracle_obstacles(ctx: Context) -> Predictor:
    """Return the oracle that knows the obstacles."""
    return oracle_of("obstacles", ctx)


@needs_truth
@component(tier="experimental", summary="the true heights of free ground only; no "
                                        "unobserved obstacle")
def oracle_heights(ctx: Context) -> Predictor:
    """Return the oracle that knows the terrain heights of free ground."""
    return oracle_of("heights", ctx)


@component(tier="experimental", summary="4CNet on the unet-reg prior with the separate "
                                        "obstacle head and the CN (no MPN)")
def fourcnet_sep(ctx: Context) -> Predictor:
    """Return the separate-head 4CNet: unet-reg's map, the obstacle head's decisions, the
    CN."""
    from predictor.fourcnet import SeparateHeadFourCNet

    return SeparateHeadFourCNet("4cnet-sep", resolution=ctx.resolution, seed=ctx.seed,
                                device=ctx.device, root=ctx.weights)
