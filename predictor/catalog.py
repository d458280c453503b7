"""The core predictors' factories: the paper's methods, its baselines and the shipped default.

Each is an entry point of the ``fourcnet.predictors`` group (pyproject.toml), called as
``factory(ctx)`` with a `testbed.core.plugins.Context`. Importing this module imports
neither torch nor the networks: `fourcnet predictors` lists the methods without loading
them. A factory marked ``needs_truth`` reads the world's ground truth (``ctx.truth``): it
runs in trials only, not in ``fourcnet eval`` or ``fourcnet data predicted``.
"""

from __future__ import annotations

import functools
import zipfile
from pathlib import Path

from predictor.base import NonPredictive, Oracle, Predictor
from testbed.core.config import UserError
from testbed.core.plugins import Context, component

SHIPPED_MAP_NET = "map_net_ft"
"""Weights stem of the map network the shipped 4cnet runs."""


class DatabaseError(UserError, FileNotFoundError):
    """The DB baseline's map database is missing or unreadable; build it with build-db."""


def needs_truth(factory):
    """Mark ``factory`` as one that reads ``ctx.truth`` (trials only)."""
    factory.needs_truth = True
    return factory


def oracle_of(part: str, ctx: Context) -> Predictor:
    """Return the oracle that knows ``part`` of the ground truth (`Oracle.PARTS`)."""
    if ctx.truth is None:
        raise ValueError(
            f"predictor {Oracle.name_for(part)!r} needs the world's ground truth (trials only)"
        )
    return Oracle(ctx.truth, part)


def _learned_kw(ctx: Context) -> dict:
    """Return the constructor arguments every learned predictor takes from ``ctx``."""
    return {"resolution": ctx.resolution, "seed": ctx.seed, "device": ctx.device,
            "root": ctx.weights}


@component(tier="core", summary="NPE: unobserved cells are flat free ground (no prediction)")
def npe(ctx: Context) -> Predictor:
    """Return NPE."""
    return NonPredictive()


@needs_truth
@component(tier="core", summary="4CNet-E-UB: the world's true map (the upper bound)")
def oracle(ctx: Context) -> Predictor:
    """Return the oracle that knows the whole map."""
    return oracle_of("all", ctx)


@component(tier="core", summary="Telea inpainting of the unobserved cells (OpenCV)")
def inpaint(ctx: Context) -> Predictor:
    """Return Telea inpainting."""
    from predictor.baselines import Inpaint

    return Inpaint("telea")


@functools.lru_cache(maxsize=1)
def _database(path: Path, mtime_ns: int):
    """Return the DB database at ``path``, loaded once per file version (it can be 0.5 GB)."""
    from predictor.baselines import DatabasePredictor

    return DatabasePredictor.load(path)


@component(tier="core", summary="DB: the most similar map of a database, aligned and merged")
def db(ctx: Context) -> Predictor:
    """Return DB on ``db_small.npz`` of the weights folder; raise naming the file if it is
    missing."""
    from predictor.baselines.db import default_database

    path = default_database(ctx.weights)
    if not path.is_file():
        raise DatabaseError(
            f"predictor 'db' needs its map database {path}, which does not exist; build it "
            "with `fourcnet build-db --data DATASET` (e.g. data/small)"
        )
    try:
        return _database(path, path.stat().st_mtime_ns)
    except (OSError, ValueError, KeyError, EOFError, zipfile.BadZipFile) as exc:  # broken .npz
        raise DatabaseError(
            f"predictor 'db': {path} is not a readable map database ({exc}); rebuild it with "
            "`fourcnet build-db --data DATASET`"
        ) from None


@component(tier="core", summary="unet-reg: the U-Net as a direct map regressor")
def unet_reg(ctx: Context) -> Predictor:
    """Return unet-reg."""
    from predictor.learned import RegressionPredictor

    return RegressionPredictor(**_learned_kw(ctx))


@component(tier="core", summary="AEM: a fixed-window autoencoder slid over the map")
def aem(ctx: Context) -> Predictor:
    """Return AEM."""
    from predictor.learned import AEMPredictor

    return AEMPredictor(False, **_learned_kw(ctx))


@component(tier="core", summary="T-AEM: AEM with the CMTP trajectory embedding")
def taem(ctx: Context) -> Predictor:
    """Return T-AEM."""
    from predictor.learned import AEMPredictor

    return AEMPredictor(True, **_learned_kw(ctx))


@component(tier="core", summary="4CNet (shipped): CMTP tokens, the map network, its obstacle "
                                "logits and the CN")
def fourcnet(ctx: Context) -> Predictor:
    """Return the shipped 4CNet: the fine-tuned map network with its obstacle decisions and
    the confidence network."""
    from predictor.fourcnet import MapNetFourCNet

    return MapNetFourCNet("4cnet", map_stem=SHIPPED_MAP_NET, **_learned_kw(ctx))


@component(tier="core", summary="4CNet-C-E: the shipped 4CNet without the CN (uniform "
                                "uncertainty)")
def fourcnet_nocn(ctx: Context) -> Predictor:
    """Return the shipped 4CNet without the confidence network (the paper's 4CNet-C-E)."""
    from predictor.fourcnet import MapNetFourCNet

    return MapNetFourCNet("4cnet-nocn", map_stem=SHIPPED_MAP_NET, use_cn=False,
                          **_learned_kw(ctx))


@component(tier="core", summary="4CNet with the consistency MPN sampling on the unet-reg "
                                "prior, the obstacle head and the CN")
def fourcnet_cm(ctx: Context) -> Predictor:
    """Return 4CNet with the consistency MPN ``mpn`` (the mean of its samples refining the
    unet-reg prior), the obstacle head and the confidence network."""
    from predictor.fourcnet import MPNFourCNet

    return MPNFourCNet("4cnet-cm", stem="mpn", obstacle_head=True, **_learned_kw(ctx))


@component(tier="core", summary="4CNet, the paper's recipe: the MPN without a prior "
                                "(mpn_paper) and the CN")
def fourcnet_paper(ctx: Context) -> Predictor:
    """Return 4CNet with the paper-recipe MPN ``mpn_paper`` and the confidence network."""
    from predictor.fourcnet import MPNFourCNet

    return MPNFourCNet("4cnet-paper", stem="mpn_paper", obstacle_head=False,
                       **_learned_kw(ctx))
