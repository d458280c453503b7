"""Training as data: one `NetSpec` per network that ``fourcnet train NET`` trains.

A spec says which weights the network writes (its stem, ``<stem>_<preset>.safetensors``),
what it learns from (D_MT, or D_PM for the CN), which networks it needs from the weights
folder, its default optimiser settings (small preset), how it is trained (``fit``: the
architecture config it builds is the one saved), which of the ablation flags apply, and how
the result is calibrated before the one save: ``threshold`` (the obstacle threshold of the
predictor ``calibrator`` builds around the new network), ``head`` (the obstacle head's
probability threshold against the MPN's map) or None. `predictor.train.cli` runs every spec
through the same loop.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from typing import TYPE_CHECKING, Any, Literal

from predictor.presets import TRAJ_ENCODER, Preset

if TYPE_CHECKING:
    from torch import nn

    from predictor.base import Predictor
    from predictor.learned import Given
    from predictor.train.data import ArrayData
    from predictor.train.loop import TrainConfig, Trainer

Flags = Any
"""The parsed flags of ``fourcnet train`` (`predictor.train.cli.TrainArgs`, whose choices are
this module's names), typed loosely so that this module does not import the CLI."""
NetName = Literal["cmtp", "reg", "mpn", "cn", "aem", "taem", "obstacle", "map"]
"""The networks ``fourcnet train`` trains (the keys of `SPECS`; a test keeps them equal)."""
LossName = Literal["lpips-sobel", "mse", "pseudo-huber", "mse-sobel"]
"""The MPN's consistency distances (`predictor.losses.LOSSES`; a test keeps them equal)."""


@dataclass
class Job:
    """What a spec's ``fit`` gets: the flags, preset, optimiser settings, the training and
    validation arrays, the run folder, the run's weights folder (its inputs) and the device
    the networks it loads and calibrates run on."""

    args: Flags
    preset: Preset
    cfg: TrainConfig
    data: ArrayData
    val: ArrayData
    run_dir: Path
    wdir: Path
    device: str = "cpu"
    stem: str = ""
    """The weights stem the run writes."""

    @cached_property
    def traj(self) -> nn.Module:
        """Return the frozen CMTP trajectory encoder the run's network attends to, from the
        run's weights folder, on the run's device."""
        from predictor.learned import load_traj_encoder

        return load_traj_encoder(self.preset, self.wdir)[0].to(self.device)

    def load(self, stem: str) -> tuple[nn.Module, dict[str, Any]]:
        """Return ``(network, sidecar)`` of weights ``stem`` from the run's weights folder, the
        network on the run's device."""
        from predictor.learned import load_network

        net, rec = load_network(stem, self.preset, self.wdir, self.traj.token_dim)
        return net.to(self.device), rec


@dataclass
class Trained:
    """What ``fit`` returns: the network to save, its trainer, the architecture config it
    was built with (written into the sidecar), extra sidecar entries and held-out metrics."""

    net: nn.Module
    trainer: Trainer
    config: Any
    meta: dict[str, Any] = field(default_factory=dict)
    held_out: dict[str, Any] = field(default_factory=dict)


# calibrator(stem, preset, seed, weights folder, networks in memory, device) -> predictor
Calibrator = Callable[[str, Preset, int, Path, "Given", str], "Predictor"]


@dataclass(frozen=True)
class NetSpec:
    """How one network is trained, saved and calibrated (module docstring)."""

    net: str
    """The ``fourcnet train`` name."""
    help: str
    """One line for the help."""
    stem: Callable[[Flags], str]
    """The weights stem the run writes (the MPN's depends on --variant)."""
    needs: dict[str, tuple[str, ...]]
    """Weights stems each of its stems reads: training inputs and calibration predictors."""
    steps: int
    """Default optimiser steps (--steps)."""
    batch: int
    """Default samples per step (--batch)."""
    lr: float
    """Default Adam learning rate (--lr)."""
    fit: Callable[[Job], Trained]
    """Train the network; return it with its config."""
    dataset: Literal["D_MT", "D_PM"] = "D_MT"
    """What it learns from: --data (D_MT) or --pm-data (D_PM, the MPN's predicted maps)."""
    optional: tuple[str, ...] = ()
    """Stems it uses when the weights folder has them (copied, not required)."""
    flags: tuple[str, ...] = ()
    """The network-specific flags (TrainArgs fields) that apply to it."""
    calibration: Literal["threshold", "head", "map"] | None = None
    """How the new weights are calibrated on the validation maps before they are saved."""
    calibrator: Calibrator | None = None
    """For ``threshold``: the predictor around the new network whose threshold is fitted."""


# ------------------------------------------------------------------------------ fit functions
def _fit_cmtp(job: Job) -> Trained:
    from predictor.train import cmtp

    enc = job.preset.weights_config(TRAJ_ENCODER)
    net, metrics, tr = cmtp.train(
        job.data, job.val, job.preset, job.cfg, job.run_dir, job.args.resume, encoder=enc
    )
    metrics.pop("encoder", None)
    return Trained(net, tr, enc, held_out=metrics)


def _map_stem(args: Flags) -> str:
    """Return the map network a run writes: map_net, or map_net_ft with --finetune."""
    return "map_net_ft" if args.finetune else "map_net"


def _fit_reg(job: Job) -> Trained:
    from predictor.train.regression import train_reg

    net, tr = train_reg(
        job.data, job.preset, job.traj, job.cfg, job.run_dir, job.args.resume, val=job.val
    )
    return Trained(net, tr, job.preset.weights_config("unet_reg"))


def _fit_aem(trajectory: bool) -> Callable[[Job], Trained]:
    def fit(job: Job) -> Trained:
        from predictor.train.regression import train_aem

        a = job.args
        net, tr = train_aem(
            job.data, job.preset, job.traj, job.cfg, job.run_dir, trajectory, a.resume,
            val=job.val,
        )
        return Trained(net, tr, job.preset.weights_config("taem" if trajectory else "aem"))

    return fit


def _fit_obstacle(job: Job) -> Trained:
    from predictor.train.regression import train_obstacle_head

    init, _ = job.load("unet_reg")
    p, a = job.preset, job.args
    net, tr = train_obstacle_head(
        job.data, p, job.traj, job.cfg, job.run_dir, init, a.resume, val=job.val
    )
    meta = {"init": "unet_reg", "loss": "bce+dice"}
    return Trained(net, tr, p.weights_config("obstacle_head"), meta)


def _fit_map(job: Job) -> Trained:
    from predictor.train.regression import MAP_NET_OBSTACLE_WEIGHT, train_map_net

    p, a = job.preset, job.args
    stem = _map_stem(a)
    start = "unet_reg" if stem == "map_net" else a.finetune_from
    init, _ = job.load(start)
    net, tr = train_map_net(
        job.data, p, job.traj, job.cfg, job.run_dir, init, a.resume, stem=stem,
        edge_weight=a.edge_weight, near_weight=a.near_weight, val=job.val,
    )
    meta = {"init": start, "loss": f"mse + {MAP_NET_OBSTACLE_WEIGHT} (bce+dice)"}
    if a.edge_weight:
        meta["loss"] += f" + {a.edge_weight:g} sobel"
        meta["edge_weight"] = a.edge_weight
    if a.near_weight:
        from predictor.metrics import NEAR_RADIUS_M

        meta["loss"] += f" + {a.near_weight:g} (bce+dice within {NEAR_RADIUS_M:g} m)"
        meta["near_weight"] = a.near_weight
    return Trained(net, tr, p.weights_config(stem), meta)


def mpn_config(preset: Preset, args: Flags) -> Any:
    """Return the MPN architecture of ``args``: the variant's, with the ablation flags."""
    cfg = preset.weights_config(_mpn_stem(args))
    if args.channels:
        chans = tuple(args.channels)
        attn = tuple(i for i in cfg.attn_levels if i < len(chans) - 1) or (len(chans) - 1,)
        cfg = dataclasses.replace(cfg, channels=chans, attn_levels=attn)
    if args.cond:
        cfg = dataclasses.replace(cfg, cond=args.cond)
    return cfg


def _fit_mpn(job: Job) -> Trained:
    from predictor.train.mpn import train_mpn

    a = job.args
    mcfg = mpn_config(job.preset, a)
    reg = job.load("unet_reg")[0] if mcfg.prior else None
    loss = a.loss or ("mse" if a.variant == "4cnet" else "lpips-sobel")
    _, net, tr = train_mpn(
        job.data, job.preset, mcfg, job.traj, job.cfg, job.run_dir, loss, reg, a.resume,
        val=job.val,
    )
    # Sampling defaults the predictor reads from the sidecar: the shipped variant averages 4
    # one-step samples (the mean estimates the conditional mean, the spread is kept as a
    # sampled uncertainty); the paper variant samples in 4 steps (paper: 30; see
    # docs/training.md for quality against steps).
    sampling = (
        {"steps_default": 1, "samples_default": 4}
        if a.variant == "4cnet"
        else {"steps_default": 4, "samples_default": 1}
    )
    return Trained(net, tr, mcfg, {"loss": loss, **sampling})


def _fit_cn(job: Job) -> Trained:
    from predictor.train.cn import cn_metrics, train_cn
    from predictor.weights import read_sidecar

    a = job.args
    # The CN judges D_PM's cells with the threshold of the predictor that made D_PM (its
    # manifest records it); older D_PM folders without it: the MPN's calibrated threshold.
    thr = _pm_threshold(a.pm_data)
    if thr is None:
        thr = float(read_sidecar(job.wdir / f"mpn_{job.preset.name}").get("threshold", 0.8))
    ccfg = job.preset.weights_config("cn")
    if a.cn_depth:
        ccfg = dataclasses.replace(ccfg, depth=a.cn_depth)
    net, tr = train_cn(
        job.data, job.preset, job.cfg, job.run_dir, thr, resume=a.resume, cn=ccfg, val=job.val
    )
    held_out = cn_metrics(net, job.val, thr) if tr.dist.main else {}  # rank 0 saves
    return Trained(net, tr, ccfg, {"mpn_threshold": thr}, held_out)


def _pm_threshold(pm_data: Path) -> float | None:
    """Return the obstacle threshold D_PM's predictor used (its manifest), or None."""
    import json

    try:
        rec = json.loads((Path(pm_data) / "manifest.json").read_text())["predictor"]
        return float(rec["threshold"])
    except (OSError, ValueError, KeyError, TypeError):
        return None


def _mpn_stem(args: Flags) -> str:
    return "mpn" if args.variant == "4cnet" else "mpn_paper"


# ------------------------------------------------------------------------------ calibrators
def _reg_predictor(
    stem: str, preset: Preset, seed: int, root: Path, given: Given, device: str
) -> Predictor:
    from predictor.learned import RegressionPredictor

    return RegressionPredictor(preset.name, None, seed, root, given, device=device)


def _aem_predictor(trajectory: bool) -> Calibrator:
    def make(
        stem: str, preset: Preset, seed: int, root: Path, given: Given, device: str
    ) -> Predictor:
        from predictor.learned import AEMPredictor

        return AEMPredictor(trajectory, preset.name, None, seed, root, given, device=device)

    return make


def _map_predictor(
    stem: str, preset: Preset, seed: int, root: Path, given: Given, device: str
) -> Predictor:
    """4cnet's map network alone (its map, no obstacle decisions, no CN): what the map
    threshold and the obstacle threshold are fitted on."""
    from predictor.fourcnet import MapNetFourCNet

    return MapNetFourCNet(
        stem, preset.name, None, seed, use_cn=False, map_stem=stem, obstacle_decisions=False,
        root=root, given=given, device=device,
    )


def mpn_predictor(
    preset: Preset,
    seed: int,
    root: Path,
    given: Given | None = None,
    stem: str = "mpn",
    device: str = "cpu",
) -> Predictor:
    """Return the MPN ``stem``'s own map as a predictor (no CN, no obstacle head) on
    ``device``: what D_PM holds, and what the thresholds of the MPN and the head are fitted
    on."""
    from predictor.fourcnet import MPNFourCNet

    return MPNFourCNet(
        stem, preset.name, None, seed, use_cn=False, stem=stem, obstacle_head=False, root=root,
        given=given, device=device,
    )


def _mpn_calibrator(
    stem: str, preset: Preset, seed: int, root: Path, given: Given, device: str
) -> Predictor:
    return mpn_predictor(preset, seed, root, given, stem, device)


SPECS: dict[str, NetSpec] = {
    s.net: s
    for s in (
        NetSpec(
            "cmtp",
            "the CMTP trajectory encoder (first: every other network uses it)",
            lambda a: TRAJ_ENCODER,
            {TRAJ_ENCODER: ()},
            3000,
            64,
            3e-4,
            _fit_cmtp,
        ),
        NetSpec(
            "reg",
            "unet-reg, the direct regressor (the 4cnet MPN's prior)",
            lambda a: "unet_reg",
            {"unet_reg": ("traj_encoder",)},
            4000,
            32,
            5e-4,
            _fit_reg,
            calibration="threshold",
            calibrator=_reg_predictor,
        ),
        NetSpec(
            "mpn",
            "the map prediction network (--variant 4cnet refines unet-reg; paper: the paper's)",
            _mpn_stem,
            {"mpn": ("traj_encoder", "unet_reg"), "mpn_paper": ("traj_encoder",)},
            6000,
            32,
            2e-4,
            _fit_mpn,
            flags=("variant", "loss", "channels", "cond"),
            calibration="threshold",
            calibrator=_mpn_calibrator,
        ),
        NetSpec(
            "cn",
            "the confidence network, on D_PM (`fourcnet data predicted`)",
            lambda a: "cn",
            {"cn": ("traj_encoder", "mpn")},
            2500,
            32,
            5e-4,
            _fit_cn,
            dataset="D_PM",
            flags=("cn_depth",),
        ),
        NetSpec(
            "aem",
            "AEM, the fixed-window autoencoder baseline",
            lambda a: "aem",
            {"aem": ("traj_encoder",)},
            3000,
            32,
            5e-4,
            _fit_aem(False),
            calibration="threshold",
            calibrator=_aem_predictor(False),
        ),
        NetSpec(
            "taem",
            "T-AEM: AEM with the trajectory embedding",
            lambda a: "taem",
            {"taem": ("traj_encoder",)},
            3000,
            32,
            5e-4,
            _fit_aem(True),
            calibration="threshold",
            calibrator=_aem_predictor(True),
        ),
        NetSpec(
            "obstacle",
            "4cnet's obstacle head (fine-tunes unet-reg's weights with BCE + Dice)",
            lambda a: "obstacle_head",
            {"obstacle_head": ("traj_encoder", "unet_reg")},
            3000,
            32,
            3e-4,
            _fit_obstacle,
            optional=("mpn",),  # calibrates the head against the MPN's map when present
            calibration="head",
        ),
        NetSpec(
            "map",
            "4cnet's map network: map and obstacle logits in one pass (warm-started from "
            "unet-reg)",
            _map_stem,
            {
                "map_net": ("traj_encoder", "unet_reg"),
                # --finetune: map_net (or --finetune-from) fine-tuned, e.g. on other families.
                "map_net_ft": ("traj_encoder", "map_net"),
            },
            6000,
            32,
            3e-4,
            _fit_map,
            calibration="map",
            calibrator=_map_predictor,
        ),
    )
}
