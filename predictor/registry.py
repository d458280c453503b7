"""Predictors selectable by name (``fourcnet run --predictor NAME``)."""

from __future__ import annotations

import functools
import zipfile
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from predictor.base import NonPredictive, Oracle, Predictor
from predictor.baselines import DatabasePredictor, Inpaint
from predictor.baselines.db import DEFAULT_DATABASE
from testbed.core.config import UserError
from testbed.core.maps import GridMap


class DatabaseError(UserError, FileNotFoundError):
    """The DB baseline's map database is missing or unreadable; build it with build-db."""


@functools.lru_cache(maxsize=1)
def _database(path: Path, mtime_ns: int) -> DatabasePredictor:
    """Return the DB database at ``path``, loaded once per file version (it can be 0.5 GB)."""
    return DatabasePredictor.load(path)


def _db(ctx: Context) -> Predictor:
    """Return DB on ``assets/weights/db_small.npz``; raise naming the file if it is missing."""
    path = DEFAULT_DATABASE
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


def _learned(kind: str, **kw):
    """Return a factory of a learned predictor (weights from assets/weights, default preset;
    without a resolution the predictor works on the preset's own grid)."""

    def factory(ctx: Context) -> Predictor:
        from predictor import learned

        common = {"resolution": ctx.resolution, "seed": ctx.seed, "device": ctx.device}
        if ctx.weights is not None:
            common["root"] = Path(ctx.weights)
        if kind == "reg":
            return learned.RegressionPredictor(**common)
        if kind == "aem":
            return learned.AEMPredictor(**common, **kw)
        return learned.FourCNet(**common, **kw)

    return factory


def _oracle(part: str = "all") -> Callable[[Context], Predictor]:
    def make(ctx: Context) -> Predictor:
        if ctx.truth is None:
            raise ValueError(
                f"predictor {Oracle.name_for(part)!r} needs the world's ground truth "
                "(trials only)"
            )
        return Oracle(ctx.truth, part)

    return make


NEEDS_WORLD = frozenset(Oracle.name_for(part) for part in Oracle.PARTS)
"""Predictors that read the world's ground truth (the oracles): trials only, not eval or
data."""

# The shipped 4cnet's map network (map and obstacle logits in one pass, no MPN): map_net_ft.
_SHIPPED_MAP = {"use_mpn": False, "map_net": True, "map_stem": "map_net_ft"}

# Each factory receives the trial's context; only the oracle may look at the ground truth.
_FACTORIES: dict[str, Callable[[Context], Predictor]] = {
    "npe": lambda ctx: NonPredictive(),
    "oracle": _oracle(),
    # What the oracle's advantage is made of: the true obstacles only, or the true heights
    # of free ground only (the rest filled as NPE fills it).
    "oracle-obstacles": _oracle("obstacles"),
    "oracle-heights": _oracle("heights"),
    "inpaint": lambda ctx: Inpaint("telea"),
    "inpaint-ns": lambda ctx: Inpaint("ns"),
    "db": _db,
    "unet-reg": _learned("reg"),
    "aem": _learned("aem", trajectory=False),
    "taem": _learned("aem", trajectory=True),
    # The shipped 4CNet pipeline: CMTP tokens -> the map network (map and obstacle decisions
    # in one pass) -> CN. The consistency MPN does not change its prior measurably
    # (docs/training.md), so it is off by default and selectable as 4cnet-cm. Since session
    # 16 the map network is map_net_ft, the best in the loop (session 11's fine-tune on the
    # sparse and garden families; Table II in docs/results.md); 4cnet-base keeps map_net.
    "4cnet": _learned("4cnet", name="4cnet", **_SHIPPED_MAP),
    "4cnet-nocn": _learned("4cnet", name="4cnet", use_cn=False, **_SHIPPED_MAP),
    "4cnet-nohead": _learned("4cnet", name="4cnet", obstacle_head=False, **_SHIPPED_MAP),
    # Session 5-15's 4cnet: the map network trained on the sparse D_MT and in-loop samples
    # (map_net), before fine-tuning; the shipped CN was trained on its maps (4cnet-map).
    "4cnet-base": _learned("4cnet", name="4cnet-base", use_mpn=False, map_net=True),
    "4cnet-base-nocn": _learned("4cnet", name="4cnet-base", use_cn=False, use_mpn=False,
                                map_net=True),
    # Session 4's pipeline: the unet-reg prior and the separate obstacle head (two passes).
    "4cnet-sep": _learned("4cnet", name="4cnet-sep", use_mpn=False, map_net=False),
    # With the consistency MPN sampling the map (mean of the sidecar's samples_default).
    "4cnet-cm": _learned("4cnet", name="4cnet-cm"),
    # The same, with the spread of the MPN's samples as the uncertainty in place of the CN
    # (what the generative part could add: an uncertainty of its own; docs/training.md).
    "4cnet-cm-spread": _learned("4cnet", name="4cnet-cm-spread", confidence="spread"),
    "4cnet-paper": _learned("4cnet", name="4cnet-paper"),
    # The MPN's own map (no head, no CN): what D_PM holds and the CN is trained to judge.
    "4cnet-mpn": _learned("4cnet", name="4cnet", use_cn=False, obstacle_head=False),
    # Session 8: the map network conditioned on the spatial CMTP encoder's tokens through
    # position-aware cross-attention (weights map_net_traj + traj_encoder_spatial; the CN is
    # 4cnet's). Selectable beside 4cnet until it wins in the loop (docs/results.md).
    "4cnet-traj": _learned("4cnet", name="4cnet-traj", use_mpn=False, map_net=True,
                           map_stem="map_net_traj"),
    "4cnet-traj-nocn": _learned("4cnet", name="4cnet-traj", use_cn=False, use_mpn=False,
                                map_net=True, map_stem="map_net_traj"),
    # Its no-trajectory-encoder ablation at inference: the encoder sees an empty image.
    "4cnet-traj-noenc": _learned("4cnet", name="4cnet-traj-noenc", use_mpn=False,
                                 map_net=True, map_stem="map_net_traj", blind_encoder=True),
    # Session 11: 4cnet-base's map network fine-tuned on two world families (sparse D_MT and
    # the garden family, `fourcnet train map --finetune`; docs/results.md, "Session 11: a
    # generator family held out from training"). The same pipeline as 4cnet since session
    # 16; the name stays for the studies and tables that use it.
    "4cnet-ft": _learned("4cnet", name="4cnet-ft", **_SHIPPED_MAP),
    # The map network's own map (no obstacle decisions, no CN): what the CN judges (D_PM,
    # `fourcnet data predicted --predictor 4cnet-map`); 4cnet-base-map is 4cnet-base's.
    "4cnet-map": _learned(
        "4cnet", name="4cnet-map", use_cn=False, obstacle_head=False, **_SHIPPED_MAP
    ),
    "4cnet-base-map": _learned(
        "4cnet", name="4cnet-base-map", use_cn=False, obstacle_head=False, use_mpn=False,
        map_net=True,
    ),
}


@dataclass(frozen=True)
class Context:
    """What a predictor may be built from: the world's truth (oracle only), grid, seed, and
    the folder of learned weights (None = the shipped ``assets/weights``)."""

    truth: GridMap | None = None
    resolution: float | None = None
    seed: int = 0
    weights: Path | None = None
    device: str = "cpu"


def register(name: str, factory: Callable[[Context], Predictor]) -> None:
    """Register ``factory(context) -> Predictor`` under ``name``."""
    _FACTORIES[name] = factory


def names() -> list[str]:
    """Return the registered predictor names."""
    return sorted(_FACTORIES)


def make(
    name: str,
    truth: GridMap | None = None,
    resolution: float | None = None,
    seed: int = 0,
    weights: str | Path | None = None,
    device: str = "cpu",
) -> Predictor:
    """Return the predictor called ``name``; raise naming the valid choices.

    ``device`` ("cpu", "cuda", "cuda:N", "auto") is where a learned predictor's networks
    run; the other methods are numpy and ignore it.
    """
    if name not in _FACTORIES:
        raise ValueError(f"unknown predictor {name!r}; choose one of {', '.join(names())}")
    ctx = Context(truth, resolution, seed, Path(weights) if weights else None, device)
    return _FACTORIES[name](ctx)
