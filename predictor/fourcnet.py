"""The 4CNet pipelines (paper Sec. V): CMTP tokens, a map, obstacle decisions and the CN.

One class per pipeline, all on `FourCNet`: `MapNetFourCNet` (the shipped ``4cnet``),
`MPNFourCNet` (the consistency MPN: ``4cnet-cm``, ``4cnet-paper``) and
`SeparateHeadFourCNet` (unet-reg's map with the separate obstacle head).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np
import torch

from predictor.consistency import sample, sample_steps
from predictor.forward import from_signed, map_forward, mpn_cond, obstacle_logits, reg_forward
from predictor.learned import (
    Given,
    LearnedPredictor,
    batch_tensors,
    head_combine,
    load_network,
    load_traj_encoder,
    window_seed,
)
from predictor.presets import DEFAULT_PRESET
from testbed.core.resources import weights_dir


class FourCNet(LearnedPredictor):
    """4CNet: the CMTP trajectory encoder, whose tokens every network of a pipeline attends
    to, a map, obstacle decisions on it (`head_combine`) and the confidence network (CN).

    Each pipeline is a subclass: `MapNetFourCNet` (the map network: map and obstacle logits
    in one pass), `MPNFourCNet` (the consistency MPN sampling the map), `SeparateHeadFourCNet`
    (unet-reg's map and a separate obstacle head). ``use_cn=False`` is the paper's 4CNet-C-E:
    no confidence (the planner then uses uniform uncertainty). ``root`` is the weights folder
    (None: `weights_dir`); ``given`` (stem -> network and record) replaces weights files by
    networks in memory.
    """

    CHANNELS_LAST = True

    def __init__(
        self,
        name: str,
        preset: str,
        resolution: float | None,
        seed: int,
        device: str,
        root: Path | None,
        given: Given | None,
    ) -> None:
        super().__init__(preset, resolution, seed, device)
        self.name = name
        self.root = weights_dir(root)
        self.given = given
        self.traj, _ = load_traj_encoder(self.preset, self.root, given)
        self.cn: torch.nn.Module | None = None
        self.head: torch.nn.Module | None = None
        self.head_threshold = 0.5

    def _load(self, stem: str) -> tuple[torch.nn.Module, dict[str, Any]]:
        """Return weights ``stem`` (attending to the trajectory encoder's tokens) and its
        sidecar."""
        return load_network(stem, self.preset, self.root, self.traj.token_dim, self.given)

    def _load_cn(self, use_cn: bool) -> None:
        """Load the confidence network (``use_cn``) into ``cn``."""
        if use_cn:
            self.cn, _ = load_network("cn", self.preset, self.root, 0, self.given)

    def _load_head(self) -> None:
        """Load the separate obstacle head into ``head`` and its probability threshold."""
        self.head, rec = self._load("obstacle_head")
        self.head_threshold = float(rec.get("threshold", 0.5))

    def _with_head(self, img, b, tokens) -> torch.Tensor:
        """Return ``img`` with the separate obstacle head's decisions, observed cells as
        given."""
        p = torch.sigmoid(obstacle_logits(self.head, self.traj, b, tokens))
        img = head_combine(img, p, b["traj"], self.head_threshold, self.threshold)
        return torch.where(b["mask"] > 0.5, b["observed"], img)

    def _with_confidence(self, img, judged, b) -> tuple[np.ndarray, np.ndarray | None]:
        """Return ``img`` and the CN's confidence in ``judged`` (the map before obstacle
        decisions, as D_PM holds it; 1 on observed cells), or None without a CN."""
        if self.cn is None:
            return img[:, 0].cpu().numpy(), None
        conf = self.cn(torch.cat([judged, b["traj"], b["mask"]], 1))
        conf = torch.where(b["mask"] > 0.5, torch.ones_like(conf), conf)
        return img[:, 0].cpu().numpy(), conf[:, 0].cpu().numpy()


class MapNetFourCNet(FourCNet):
    """The shipped 4CNet (``4cnet``, ``4cnet-nocn``): one pass of the map network
    ``map_stem`` gives the map and the obstacle logits; its own probability threshold (the
    sidecar's ``head_threshold``) turns them into obstacle decisions (`head_combine`), and
    the CN judges its map. Deterministic, so it shares the row cache of `LearnedPredictor`.

    ``obstacle_decisions=False`` returns the network's own map (what the CN is trained to
    judge: ``fourcnet data predicted --map-stem``, and what its thresholds are fitted on).
    """

    deterministic = True

    def __init__(
        self,
        name: str = "4cnet",
        preset: str = DEFAULT_PRESET,
        resolution: float | None = None,
        seed: int = 0,
        use_cn: bool = True,
        map_stem: str = "map_net_ft",
        obstacle_decisions: bool = True,
        root: Path | None = None,
        given: Given | None = None,
        device: str = "cpu",
    ) -> None:
        super().__init__(name, preset, resolution, seed, device, root, given)
        self.map_stem = map_stem
        self.map_net, rec = self._load(map_stem)
        self.threshold = float(rec.get("threshold", 0.8))
        self.head_threshold = float(rec.get("head_threshold", 0.5))
        self.obstacle_decisions = obstacle_decisions
        self._load_cn(use_cn)
        self._to_device(self.traj, self.map_net, self.cn)

    def _model(self, obs, mask, traj, window):
        b = batch_tensors(obs, mask, traj, self.device)
        _, tokens = self._encode(b["traj"])
        own, logits = map_forward(self.map_net, self.traj, b, tokens)
        img = own
        if self.obstacle_decisions:
            img = head_combine(own, torch.sigmoid(logits), b["traj"], self.head_threshold,
                               self.threshold)
            img = torch.where(b["mask"] > 0.5, b["observed"], img)
        return self._with_confidence(img, own, b)


class MPNFourCNet(FourCNet):
    """4CNet with the consistency MPN (``4cnet-cm``: ``stem`` mpn, which refines the
    unet-reg prior; ``4cnet-paper``: mpn_paper, the paper's recipe without a prior).

    ``samples`` samples of ``steps`` steps each (None: the sidecar's ``samples_default`` and
    ``steps_default``) are drawn batched and the map is their mean; the noise of each call
    and model window comes from `window_seed`. ``obstacle_head`` adds the separate obstacle
    head's decisions; the CN judges the MPN's map (D_PM has no head). Without a head and a
    CN it is the MPN's own map: what D_PM holds.
    """

    def __init__(
        self,
        name: str = "4cnet-cm",
        preset: str = DEFAULT_PRESET,
        resolution: float | None = None,
        seed: int = 0,
        use_cn: bool = True,
        stem: str = "mpn",
        obstacle_head: bool = True,
        steps: int | None = None,
        samples: int | None = None,
        root: Path | None = None,
        given: Given | None = None,
        device: str = "cpu",
    ) -> None:
        super().__init__(name, preset, resolution, seed, device, root, given)
        self.stem = stem
        self.mpn, rec = self._load(stem)
        self.prior_net = self._load("unet_reg")[0] if rec["config"].get("prior") else None
        self.steps = int(steps or rec.get("steps_default", 1))
        self.samples = int(samples or rec.get("samples_default", 1))
        self.threshold = float(rec.get("threshold", 0.8))
        self._load_cn(use_cn)
        if obstacle_head:
            self._load_head()
        self._to_device(self.traj, self.mpn, self.prior_net, self.cn, self.head)

    def _model(self, obs, mask, traj, window):
        b = batch_tensors(obs, mask, traj, self.device)
        n = len(obs)
        _, tokens = self._encode(b["traj"])  # the prior, the MPN and the head share it
        prior = None
        if self.prior_net is not None:
            prior = reg_forward(self.prior_net, self.traj, b, tokens)
        cond = mpn_cond(b, prior)
        k = self.samples
        rep = {key: v.repeat(k, 1, 1, 1) for key, v in b.items()}
        gen = torch.Generator().manual_seed(window_seed(self.seed, self.calls, window))
        out = sample(
            self.mpn,
            cond.repeat(k, 1, 1, 1),
            tokens.repeat(k, 1, 1),
            2 * rep["observed"] - 1,
            rep["mask"],
            sample_steps(self.steps),
            gen,
        )
        img = from_signed(out).reshape(k, n, *out.shape[1:]).mean(0)
        judged = torch.where(b["mask"] > 0.5, b["observed"], img)  # what D_PM holds
        img = judged if self.head is None else self._with_head(img, b, tokens)
        return self._with_confidence(img, judged, b)


class SeparateHeadFourCNet(FourCNet):
    """4CNet on unet-reg's map with the separate obstacle head's decisions and the CN
    (``4cnet-sep``: the prior that `MPNFourCNet`'s mpn refines, without the MPN).
    Deterministic, so it shares the row cache of `LearnedPredictor`."""

    deterministic = True

    def __init__(
        self,
        name: str = "4cnet-sep",
        preset: str = DEFAULT_PRESET,
        resolution: float | None = None,
        seed: int = 0,
        use_cn: bool = True,
        root: Path | None = None,
        given: Given | None = None,
        device: str = "cpu",
    ) -> None:
        super().__init__(name, preset, resolution, seed, device, root, given)
        self.prior_net, rec = self._load("unet_reg")
        self.threshold = float(rec.get("threshold", 0.8))
        self._load_cn(use_cn)
        self._load_head()
        self._to_device(self.traj, self.prior_net, self.cn, self.head)

    def _model(self, obs, mask, traj, window):
        b = batch_tensors(obs, mask, traj, self.device)
        _, tokens = self._encode(b["traj"])
        prior = reg_forward(self.prior_net, self.traj, b, tokens)  # observed cells as given
        return self._with_confidence(self._with_head(prior, b, tokens), prior, b)
