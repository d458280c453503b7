"""Learned predictors behind the interface: 4CNet, 4CNet without CN, unet-reg, AEM, T-AEM.

Each loads its weights (``assets/weights/<name>_<preset>.safetensors`` + sidecar) and
predicts batches over robots, on the model's own grid via ``predictor.tiling``. Every call
is seeded (the sampler's noise comes from a generator seeded per call from ``seed``), so a
trial is reproducible.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from pathlib import Path

import numpy as np
import torch

from predictor.base import Prediction, check_batch
from predictor.consistency import sample, sample_steps
from predictor.forward import from_signed, mpn_cond, obstacle_logits, reg_forward
from predictor.models import (
    AEMConfig,
    CNConfig,
    EncoderConfig,
    MPNConfig,
    RegConfig,
    get_preset,
)
from predictor.tiling import predict_tiled, window_starts
from predictor.weights import WEIGHTS_DIR, WeightsError, load_weights, read_sidecar

WORLD_EXTENT = 15.0  # m covered by one model window (the datasets' map size)
HEAD_MARGIN = 0.02  # with an obstacle head, free cells stay this far below the threshold


def weights_path(name: str, preset: str = "small", root: Path = WEIGHTS_DIR) -> Path:
    """Return the weights file of network ``name`` in ``preset``."""
    return Path(root) / f"{name}_{preset}.safetensors"


def _load(name: str, preset: str, build, cfg_cls, root: Path = WEIGHTS_DIR):
    path = weights_path(name, preset, root)
    rec = read_sidecar(path)
    try:
        cfg = cfg_cls(
            **{k: tuple(v) if isinstance(v, list) else v for k, v in rec["config"].items()}
        )
    except TypeError as exc:
        raise WeightsError(
            f"{path.with_suffix('.json')}: config does not fit {cfg_cls.__name__} ({exc}); retrain"
        ) from None
    net = build(cfg)
    load_weights(net, path, rec["config"])
    net.eval()
    return net, rec


def load_traj_encoder(preset: str = "small", root: Path = WEIGHTS_DIR):
    """Return the CMTP trajectory encoder and its sidecar."""
    return _load("traj_encoder", preset, lambda c: c.build(1), EncoderConfig, root)


def head_combine(
    img: torch.Tensor, prob: torch.Tensor, traj: torch.Tensor, head_t: float, threshold: float
) -> torch.Tensor:
    """Return the MPN map ``img`` with the obstacle head's decisions ``[B, 1, S, S]``.

    A cell is an obstacle where the head's probability reaches ``head_t``, except on or next
    to a received trajectory point (a robot of 0.3 m radius drove there: the 3 x 3 cells
    around it are traversable). Obstacle cells keep the MPN's value but at least
    ``threshold + HEAD_MARGIN``; all other cells keep it but at most ``threshold -
    HEAD_MARGIN``: the planner, OIOU and VTS see exactly the head's obstacles, while the
    heights (and MSE, FSIM) stay the MPN's.
    """
    driven = torch.nn.functional.max_pool2d((traj > 0.5).float(), 3, 1, 1) > 0.5
    obstacle = (prob >= head_t) & ~driven
    return torch.where(
        obstacle, img.clamp(min=threshold + HEAD_MARGIN), img.clamp(max=threshold - HEAD_MARGIN)
    )


class _Learned(ABC):
    """Shared plumbing: input checks, tiling and the model grid."""

    name = "learned"
    threshold = 0.8

    def __init__(self, preset: str, resolution: float, seed: int) -> None:
        self.preset = get_preset(preset)
        self.resolution = resolution
        self.seed = seed
        self.calls = 0

    @abstractmethod
    def _model(
        self, obs: np.ndarray, mask: np.ndarray, traj: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return ``(image, confidence | None)`` for ``[B, cells, cells]`` model-grid inputs."""

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return the batch's predictions (observed cells unchanged)."""
        observed, mask, trajectories = check_batch(observed, mask, trajectories)
        self.calls += 1
        with torch.no_grad():
            img, conf = predict_tiled(
                self._model,
                observed,
                mask,
                trajectories,
                self.resolution,
                self.preset.cells,
                WORLD_EXTENT,
            )
        return Prediction(image=img, confidence=conf, threshold=self.threshold)


def _tensors(obs, mask, traj) -> dict[str, torch.Tensor]:
    t = {
        "observed": torch.from_numpy(np.asarray(obs, np.float32))[:, None],
        "mask": torch.from_numpy(np.asarray(mask, np.float32))[:, None],
        "traj": torch.from_numpy(np.asarray(traj, np.float32))[:, None],
    }
    t["observed"] = t["observed"] * t["mask"]
    return t


class RegressionPredictor(_Learned):
    """``unet-reg``: the MPN's U-Net trained as a direct regressor (the strongest baseline)."""

    name = "unet-reg"

    def __init__(
        self,
        preset: str = "small",
        resolution: float = 15 / 64,
        seed: int = 0,
        root: Path = WEIGHTS_DIR,
    ) -> None:
        super().__init__(preset, resolution, seed)
        self.traj, _ = load_traj_encoder(preset, root)
        self.net, rec = _load(
            "unet_reg", preset, lambda c: c.build(self.traj.token_dim), RegConfig, root
        )
        self.threshold = float(rec.get("threshold", 0.8))

    def _model(self, obs, mask, traj):
        out = reg_forward(self.net, self.traj, _tensors(obs, mask, traj))
        return out[:, 0].numpy(), None


class FourCNet(_Learned):
    """4CNet: consistency-model MPN (+ optional unet-reg prior) with the confidence network.

    ``samples`` one-step (or ``steps``-step) samples are drawn batched; the map is their mean.
    ``use_cn=False`` is the paper's 4CNet-C-E predictor: no confidence (the planner then uses
    uniform uncertainty). After a call, ``last_spread`` holds the samples' per-cell standard
    deviation on the model grid (a sampled uncertainty beside the CN), or None for one sample.
    """

    def __init__(
        self,
        name: str = "4cnet",
        preset: str = "small",
        resolution: float = 15 / 64,
        seed: int = 0,
        use_cn: bool = True,
        steps: int | None = None,
        samples: int | None = None,
        root: Path = WEIGHTS_DIR,
        obstacle_head: bool | str = "auto",
    ) -> None:
        super().__init__(preset, resolution, seed)
        self.name = name if use_cn else f"{name}-nocn"
        stem = "mpn_paper" if name == "4cnet-paper" else "mpn"
        self.traj, _ = load_traj_encoder(preset, root)
        self.mpn, rec = _load(
            stem, preset, lambda c: c.denoiser(self.traj.token_dim), MPNConfig, root
        )
        self.prior_net = None
        if rec["config"].get("prior"):
            self.prior_net, _ = _load(
                "unet_reg", preset, lambda c: c.build(self.traj.token_dim), RegConfig, root
            )
        self.steps = int(steps or rec.get("steps_default", 1))
        self.samples = int(samples or rec.get("samples_default", 1))
        self.threshold = float(rec.get("threshold", 0.8))
        self.cn = None
        if use_cn:
            self.cn, _ = _load("cn", preset, lambda c: c.build(), CNConfig, root)
        # The obstacle head decides obstacle cells (4cnet only; "auto" = when the weights
        # folder has one, as the shipped one does).
        self.head = None
        self.head_threshold = 0.5
        head_file = weights_path("obstacle_head", preset, root)
        if name != "4cnet-paper" and (
            obstacle_head is True or (obstacle_head == "auto" and head_file.is_file())
        ):
            self.head, hrec = _load(
                "obstacle_head", preset, lambda c: c.build(self.traj.token_dim), RegConfig, root
            )
            self.head_threshold = float(hrec.get("threshold", 0.5))
        elif obstacle_head is False:
            self.name += "-nohead"

    def _model(self, obs, mask, traj):
        b = _tensors(obs, mask, traj)
        n = len(obs)
        _, tokens = self.traj(b["traj"])
        prior = reg_forward(self.prior_net, self.traj, b) if self.prior_net is not None else None
        cond = mpn_cond(b, prior)
        k = self.samples
        rep = {key: v.repeat(k, 1, 1, 1) for key, v in b.items()}
        gen = torch.Generator().manual_seed(self.seed * 1_000_003 + self.calls)
        out = sample(
            self.mpn,
            cond.repeat(k, 1, 1, 1),
            tokens.repeat(k, 1, 1),
            2 * rep["observed"] - 1,
            rep["mask"],
            sample_steps(self.steps),
            gen,
        )
        maps = from_signed(out).reshape(k, n, *out.shape[1:])
        img = maps.mean(0)
        mpn_img = torch.where(b["mask"] > 0.5, b["observed"], img)  # what D_PM holds
        if self.head is not None:
            p = torch.sigmoid(obstacle_logits(self.head, self.traj, b))
            img = head_combine(img, p, b["traj"], self.head_threshold, self.threshold)
        img = torch.where(b["mask"] > 0.5, b["observed"], img)
        self.last_spread = maps.std(0)[:, 0].numpy() if k > 1 else None
        if self.cn is None:
            return img[:, 0].numpy(), None
        # The CN judges the MPN's own map, as it was trained to (D_PM has no head).
        conf = self.cn(torch.cat([mpn_img, b["traj"], b["mask"]], 1))
        conf = torch.where(b["mask"] > 0.5, torch.ones_like(conf), conf)
        return img[:, 0].numpy(), conf[:, 0].numpy()


class AEMPredictor(_Learned):
    """AEM / T-AEM: a fixed target window slid over the unknown region in a cascade.

    Windows (20 % overlap) are visited from the most observed to the least; each predicts
    its unobserved cells, which then count as known for the windows after it.
    """

    def __init__(
        self,
        trajectory: bool = False,
        preset: str = "small",
        resolution: float = 15 / 64,
        seed: int = 0,
        root: Path = WEIGHTS_DIR,
    ) -> None:
        super().__init__(preset, resolution, seed)
        self.name = "taem" if trajectory else "aem"
        self.traj, _ = load_traj_encoder(preset, root)
        embed = self.preset.encoder.embed_dim if trajectory else 0
        self.net, rec = _load(self.name, preset, lambda c: c.build(embed), AEMConfig, root)
        self.window = int(rec["config"]["window"])
        self.trajectory = trajectory
        self.threshold = float(rec.get("threshold", 0.8))

    def _model(self, obs, mask, traj):
        b = _tensors(obs, mask, traj)
        emb = self.traj(b["traj"])[0] if self.trajectory else None
        known = b["mask"].clone()
        img = b["observed"].clone()
        s, w = obs.shape[-1], self.window
        wins = [(r, c) for r in window_starts(s, w) for c in window_starts(s, w)]
        for i in range(len(obs)):
            order = sorted(
                wins,
                key=lambda rc: -float(known[i, 0, rc[0] : rc[0] + w, rc[1] : rc[1] + w].mean()),
            )
            for r, c in order:
                sl = (slice(i, i + 1), slice(None), slice(r, r + w), slice(c, c + w))
                target = 1 - known[sl]
                if target.sum() == 0:
                    continue
                e = None if emb is None else emb[i : i + 1]
                pred = self.net(torch.cat([img[sl], target], 1), e)
                img[sl] = torch.where(target > 0.5, pred, img[sl])
                known[sl] = torch.ones_like(target)
        return img[:, 0].numpy(), None
