"""Learned predictors behind the interface: unet-reg, AEM and T-AEM, and what every learned
predictor shares (loading weights, tiling, seeding); the 4CNet pipelines are in
`predictor.fourcnet`.

Each loads its weights (``<stem>_<preset>.safetensors`` + sidecar from the weights folder,
`testbed.core.resources.weights_dir`; the sidecar's architecture config is checked against
what the preset expects) and predicts
batches over robots, on the preset's grid via ``predictor.tiling``. Every call is seeded:
the sampler's noise comes from a generator per call and model window, derived from
``seed``, the call count and the window index (`window_seed`), so a trial is reproducible
and no two windows of a large map share their noise.
"""

from __future__ import annotations

import functools
import hashlib
from abc import ABC, abstractmethod
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
import torch

from predictor.base import Prediction, check_batch
from predictor.device import resolve_device
from predictor.forward import reg_forward
from predictor.models import config_dict
from predictor.presets import DEFAULT_PRESET, TRAJ_ENCODER, WEIGHTS, Preset, get_preset
from predictor.tiling import predict_tiled, window_starts
from predictor.weights import WeightsError, load_weights, read_sidecar
from testbed.core.resources import weights_dir

HEAD_MARGIN = 0.02  # with an obstacle head, free cells stay this far below the threshold
_WINDOW_STRIDE = 0x9E3779B97F4A7C15  # odd 64-bit constant (2^64 / golden ratio): window seeds

# Networks already in memory, by weights stem: ``(network, its sidecar record)``.
Given = Mapping[str, tuple[torch.nn.Module, dict[str, Any]]]


def weights_path(name: str, preset: str = DEFAULT_PRESET, root: Path | None = None) -> Path:
    """Return the weights file of network ``name`` in ``preset`` in folder ``root`` (None:
    `weights_dir`)."""
    return weights_dir(root) / f"{name}_{preset}.safetensors"


def build_network(stem: str, cfg: Any, preset: Preset, token_dim: int = 0) -> torch.nn.Module:
    """Return a fresh network for weights ``stem`` from its architecture config ``cfg``;
    ``token_dim`` is the trajectory encoder's token size (the U-Nets attend to it)."""
    if stem == TRAJ_ENCODER:
        return cfg.build(1)
    if stem in ("mpn", "mpn_paper"):
        return cfg.denoiser(token_dim)
    if stem in ("unet_reg", "obstacle_head", "map_net", "map_net_ft"):
        return cfg.build(token_dim)
    if stem == "cn":
        return cfg.build()
    return cfg.build(preset.encoder.embed_dim)  # aem, taem: the embedding only with trajectory


def load_network(
    stem: str,
    preset: str | Preset = DEFAULT_PRESET,
    root: Path | None = None,
    token_dim: int = 0,
    given: Given | None = None,
) -> tuple[torch.nn.Module, dict[str, Any]]:
    """Return ``(network, sidecar record)`` of weights ``stem`` of ``preset`` from folder
    ``root`` (None: `weights_dir`).

    The sidecar's architecture config must be the one the preset expects for ``stem``
    (`Preset.expected_config`: only the ablation fields may differ); otherwise WeightsError
    names the file, the first mismatching key and the fix. ``token_dim``: see
    `build_network`. A stem in ``given`` is returned as it is (training calibrates a network
    before it saves it).
    """
    if given and stem in given:
        return given[stem]
    p = get_preset(preset) if isinstance(preset, str) else preset
    root = weights_dir(root)
    path = weights_path(stem, p.name, root)
    rec = read_sidecar(path)
    bad = p.config_mismatch(stem, rec.get("config", {}))
    if bad is not None:
        key, got, want = bad
        raise WeightsError(
            f"{path.with_suffix('.json')}: config key {key!r} is {got!r}, but preset "
            f"{p.name!r} expects {want!r} for {stem}; retrain it with `fourcnet train "
            f"{WEIGHTS.get(stem, stem)} --preset {p.name}` or restore the file from the "
            "repository"
        )
    check_trained_with(stem, rec, p, root, given)
    cfg = p.expected_config(stem, rec.get("config"))
    net = build_network(stem, cfg, p, token_dim)
    load_weights(net, path, config_dict(cfg))
    net.eval()
    return net, rec


# The weights a network reads while it predicts (not those it only started from): the
# trajectory encoder whose tokens or embedding it takes, and the 4cnet MPN's unet-reg prior.
_TOKEN_READERS = frozenset(("unet_reg", "mpn", "mpn_paper", "obstacle_head", "map_net",
                            "map_net_ft"))


def runtime_inputs(stem: str) -> tuple[str, ...]:
    """Return the weights stems network ``stem`` reads at prediction time: the trajectory
    encoder whose tokens it attends to, and for the 4cnet MPN also unet-reg, its prior. AEM
    and the CN read none (T-AEM reads the encoder's embedding)."""
    if stem == "taem":
        return (TRAJ_ENCODER,)
    if stem not in _TOKEN_READERS:
        return ()
    return (TRAJ_ENCODER, "unet_reg") if stem == "mpn" else (TRAJ_ENCODER,)


def check_trained_with(
    stem: str, rec: dict[str, Any], preset: Preset, root: Path, given: Given | None = None
) -> None:
    """Raise WeightsError when weights ``stem`` were trained with another version of a network
    they read at prediction time than the one in ``root`` (its sidecar's ``trained_with``
    holds the sha256 of each input; sidecars without it are not checked).

    A retrained, promoted trajectory encoder changes the tokens every network downstream
    reads; without this check they would predict from inputs they never saw."""
    trained_with = rec.get("trained_with") or {}
    for need in runtime_inputs(stem):
        want = trained_with.get(need)
        if want is None:
            continue
        if given and need in given:
            have = given[need][1].get("sha256")
        else:
            side = weights_path(need, preset.name, root).with_suffix(".json")
            if not side.is_file():
                continue  # loading that network fails with its own message
            have = read_sidecar(side).get("sha256")
        if have is not None and have != want:
            path = weights_path(stem, preset.name, root)
            raise WeightsError(
                f"{path} was trained with {need}_{preset.name} sha256 {want[:12]}..., but "
                f"{root / (need + '_' + preset.name)}.safetensors is {have[:12]}... (it was "
                f"retrained or replaced since); retrain {stem} on it with `fourcnet train "
                f"{WEIGHTS.get(stem, stem)} --weights-dir {root}` or restore both files from "
                "the repository"
            )


def load_traj_encoder(
    preset: str | Preset = DEFAULT_PRESET,
    root: Path | None = None,
    given: Given | None = None,
):
    """Return the CMTP trajectory encoder and its sidecar."""
    return load_network(TRAJ_ENCODER, preset, root, 0, given)


def window_seed(seed: int, call: int, window: int) -> int:
    """Return the noise seed of model window ``window`` in call ``call`` of a predictor
    seeded ``seed``: window 0 keeps the per-call seed ``seed * 1_000_003 + call``, each
    further window steps by an odd 64-bit constant, so windows never share a stream."""
    return (seed * 1_000_003 + call + window * _WINDOW_STRIDE) % 2**64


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


def cascade_levels(
    wins: list[tuple[int, int]], order: np.ndarray, w: int
) -> list[list[tuple[int, int]]]:
    """Return the windows of a cascade visited in ``order``, grouped into levels that can
    run as one batch with exactly the sequential result.

    A window depends on every earlier window (in ``order``) that overlaps it; its level is
    one more than the deepest of those. Windows of one level never overlap, so each sees
    precisely the predictions it would see when visited one at a time.
    """
    depth: list[int] = []
    placed: list[tuple[int, int]] = []
    for k in order:
        r, c = wins[int(k)]
        d = 0
        for (pr, pc), pd in zip(placed, depth, strict=True):
            if abs(pr - r) < w and abs(pc - c) < w:
                d = max(d, pd + 1)
        placed.append((r, c))
        depth.append(d)
    levels: list[list[tuple[int, int]]] = [[] for _ in range(max(depth) + 1)] if depth else []
    for rc, d in zip(placed, depth, strict=True):
        levels[d].append(rc)
    return levels


def _through_cache(cache: dict, keys: list[bytes], limit: int, compute) -> tuple[list, int]:
    """Return ``(one result per key, how many were computed)``: results of keys in ``cache``
    are reused, ``compute(indices)`` returns those of the other keys (in that order), which
    join the cache; the oldest entries go once it holds more than ``limit``."""
    rows = [cache.get(k) for k in keys]
    todo = [i for i, r in enumerate(rows) if r is None]
    if todo:
        for i, row in zip(todo, compute(todo), strict=True):
            rows[i] = cache[keys[i]] = row
        while len(cache) > limit:
            cache.pop(next(iter(cache)))
    return rows, len(todo)


class LearnedPredictor(ABC):
    """Shared plumbing: input checks, tiling, the model grid, the device and a row cache.

    A deterministic model (``deterministic = True``: the same inputs always give the same
    output) keeps the outputs of its last ``CACHE_ROWS`` model-grid rows, keyed by the
    bytes of (observed, mask, trajectory): a window whose inputs did not change since an
    earlier call (most windows of a large world between two planning cycles, and every
    never-seen window) is not predicted again. Results are identical with or without it.
    """

    name = "learned"
    threshold = 0.8
    deterministic = False
    whole_map = False
    """Give the model the whole map on its grid as one window (`predict_tiled`'s ``whole``)."""
    CACHE_ROWS = 512
    CHANNELS_LAST = False
    """Keep the networks' 4-D weights channels-last on the CPU (`_to_device`): faster for
    the U-Nets on x86 CPUs; off where it is slower (AEM's small windows, which have their
    own inference copy)."""

    def __init__(self, preset: str, resolution: float | None, seed: int, device: str) -> None:
        self.preset = get_preset(preset)
        self.resolution = self.preset.resolution if resolution is None else resolution
        self.seed = seed
        self.calls = 0
        self.device = resolve_device(device)
        self._cache: dict[bytes, tuple[np.ndarray, np.ndarray | None]] = {}
        self._enc_cache: dict[bytes, tuple[torch.Tensor, torch.Tensor]] = {}
        self.cache_hits = 0
        self.rows_predicted = 0

    def _to_device(self, *nets: torch.nn.Module | None) -> None:
        """Move ``nets`` to the device; on the CPU, in `CHANNELS_LAST` classes, with their
        convolution weights in channels-last layout (oneDNN's native one: no reorder per
        convolution; outputs agree with the default layout to about 1e-5)."""
        last = self.CHANNELS_LAST and self.device.type == "cpu"
        for net in nets:
            if net is not None:
                net.to(self.device)
                if last:
                    net.to(memory_format=torch.channels_last)

    def _encode(self, traj: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Return the trajectory encoder's ``(embedding, tokens)`` of ``traj [B, 1, S, S]``.

        Per row, cached by the trajectory image's bytes: a robot's received trajectories
        change only when an exchange brings new points, so most planning cycles reuse them.
        The encoder is deterministic (eval mode), so results equal an uncached pass.
        """
        shape = str(tuple(traj.shape[-2:])).encode()
        keys = [
            hashlib.blake2b(np.packbits(t > 0.5).tobytes(), digest_size=20).digest() + shape
            for t in traj.cpu().numpy()
        ]

        def encode(todo: list[int]) -> list[tuple[torch.Tensor, torch.Tensor]]:
            emb, tok = self.traj(traj[todo])
            return list(zip(emb, tok, strict=True))

        rows, _ = _through_cache(self._enc_cache, keys, self.CACHE_ROWS, encode)
        return torch.stack([r[0] for r in rows]), torch.stack([r[1] for r in rows])

    @abstractmethod
    def _model(
        self, obs: np.ndarray, mask: np.ndarray, traj: np.ndarray, window: int
    ) -> tuple[np.ndarray, np.ndarray | None]:
        """Return ``(image, confidence | None)`` for ``[B, cells, cells]`` model-grid inputs
        of model window number ``window`` of this call."""

    def _cached_model(self, obs, mask, traj, window):
        """`_model` over the rows not in the cache (deterministic models only)."""
        if not self.deterministic:
            self.rows_predicted += len(obs)
            return self._model(obs, mask, traj, window)
        keys = [
            hashlib.blake2b(
                np.ascontiguousarray(o, np.float32).tobytes()
                + np.packbits(m).tobytes()
                + np.packbits(t > 0.5).tobytes(),
                digest_size=20,
            ).digest()
            for o, m, t in zip(obs, mask, traj, strict=True)
        ]
        def predict(todo: list[int]) -> list[tuple[np.ndarray, np.ndarray | None]]:
            img, conf = self._model(obs[todo], mask[todo], traj[todo], window)
            return [(img[j], None if conf is None else conf[j]) for j in range(len(todo))]

        rows, computed = _through_cache(self._cache, keys, self.CACHE_ROWS, predict)
        self.cache_hits += len(keys) - computed
        self.rows_predicted += computed
        img = np.stack([r[0] for r in rows])
        conf = None if rows[0][1] is None else np.stack([r[1] for r in rows])
        return img, conf

    def predict(
        self, observed: np.ndarray, mask: np.ndarray, trajectories: np.ndarray
    ) -> Prediction:
        """Return the batch's predictions (observed cells unchanged)."""
        observed, mask, trajectories = check_batch(observed, mask, trajectories)
        self.calls += 1
        with torch.no_grad():
            img, conf = predict_tiled(
                self._cached_model,
                observed,
                mask,
                trajectories,
                self.resolution,
                self.preset.cells,
                self.preset.world_size,
                whole=self.whole_map,
            )
        return Prediction(image=img, confidence=conf, threshold=self.threshold)


def batch_tensors(obs, mask, traj, device: torch.device | None = None) -> dict[str, torch.Tensor]:
    t = {
        "observed": torch.from_numpy(np.asarray(obs, np.float32))[:, None],
        "mask": torch.from_numpy(np.asarray(mask, np.float32))[:, None],
        "traj": torch.from_numpy(np.asarray(traj, np.float32))[:, None],
    }
    if device is not None and device.type != "cpu":
        t = {k: v.to(device, non_blocking=True) for k, v in t.items()}
    t["observed"] = t["observed"] * t["mask"]
    return t


class RegressionPredictor(LearnedPredictor):
    """``unet-reg``: the MPN's U-Net trained as a direct regressor (the strongest baseline)."""

    name = "unet-reg"
    deterministic = True
    CHANNELS_LAST = True

    def __init__(
        self,
        preset: str = DEFAULT_PRESET,
        resolution: float | None = None,
        seed: int = 0,
        root: Path | None = None,
        given: Given | None = None,
        device: str = "cpu",
    ) -> None:
        super().__init__(preset, resolution, seed, device)
        root = weights_dir(root)
        self.traj, _ = load_traj_encoder(self.preset, root, given)
        self.net, rec = load_network("unet_reg", self.preset, root, self.traj.token_dim, given)
        self.threshold = float(rec.get("threshold", 0.8))
        self._to_device(self.traj, self.net)

    def _model(self, obs, mask, traj, window):
        b = batch_tensors(obs, mask, traj, self.device)
        out = reg_forward(self.net, self.traj, b, self._encode(b["traj"])[1])
        return out[:, 0].cpu().numpy(), None



class AEMPredictor(LearnedPredictor):
    """AEM / T-AEM: a fixed target window slid over the unknown region in a cascade.

    Windows (20 % overlap) are visited from the most observed to the least; each predicts
    its unobserved cells, which then count as known for the windows after it. The cascade
    slides over the whole map at the preset's cell size (a sliding-window method needs no
    outer tiling). Windows that do not overlap any earlier one run together
    (`cascade_levels`: the same result as one at a time), and the robots of a batch go
    through their cascades in lock step: one batched call per level. A window whose input
    was seen before (in this call or an earlier one) reuses its output, so a planning cycle
    predicts only the windows that changed. Deterministic, so the row cache of `LearnedPredictor`
    applies.
    """

    deterministic = True
    whole_map = True
    WINDOW_CACHE = 8192  # window outputs kept (24 x 24 float32: about 19 MB)

    def __init__(
        self,
        trajectory: bool = False,
        preset: str = DEFAULT_PRESET,
        resolution: float | None = None,
        seed: int = 0,
        root: Path | None = None,
        given: Given | None = None,
        device: str = "cpu",
    ) -> None:
        super().__init__(preset, resolution, seed, device)
        self.name = "taem" if trajectory else "aem"
        root = weights_dir(root)
        self.traj, _ = load_traj_encoder(self.preset, root, given)
        self.net, rec = load_network(self.name, self.preset, root, 0, given)
        self.window = self.preset.aem.window
        self.trajectory = trajectory
        self.threshold = float(rec.get("threshold", 0.8))
        self._to_device(self.traj, self.net)
        self.fast = self.net.for_inference()  # batch norms folded, channels-last
        # Window outputs by a digest of the window's input (crop, target, T-AEM's embedding).
        self._window_cache: dict[bytes, torch.Tensor] = {}
        self.windows_predicted = 0
        self.windows_reused = 0

    def _model(self, obs, mask, traj, window):
        b = batch_tensors(obs, mask, traj, self.device)
        n = len(obs)
        # The trajectory embedding sees the preset's window (what T-AEM was trained on): the
        # map resampled to it when the map is larger.
        emb = None
        if self.trajectory:
            t = b["traj"]
            if t.shape[-2:] != (self.preset.cells, self.preset.cells):
                t = torch.nn.functional.adaptive_max_pool2d(t, self.preset.cells)
            emb = self._encode(t)[0]
        known = b["mask"].clone()
        img = b["observed"].clone()
        rows, cols = obs.shape[-2:]
        w = self.window
        rs, cs = window_starts(rows, w), window_starts(cols, w)
        wins = [(r, c) for r in rs for c in cs]
        parity = np.array([2 * (i % 2) + j % 2 for i in range(len(rs)) for j in range(len(cs))])
        share = torch.stack(
            [known[:, 0, r : r + w, c : c + w].mean((1, 2)) for r, c in wins], 1
        ).cpu().numpy()  # [n, windows]: observed share per window, per robot
        index = np.arange(len(wins))
        order = [np.lexsort((index, parity, -share[i])) for i in range(n)]
        levels = [cascade_levels(wins, order[i], w) for i in range(n)]
        # Per robot for T-AEM: its embedding is part of every window's input.
        tag = [b""] * n if emb is None else [emb[i].cpu().numpy().tobytes() for i in range(n)]
        for lv in range(max(len(x) for x in levels)):
            todo, crops, targets, robots, keys, rows_of = [], [], [], [], [], {}
            for i in range(n):
                if lv >= len(levels[i]):
                    continue
                for r, c in levels[i][lv]:
                    target = 1 - known[i : i + 1, :, r : r + w, c : c + w]
                    if target.sum() == 0:
                        continue
                    crop = img[i : i + 1, :, r : r + w, c : c + w]
                    # A window's output depends on its input only: windows with the same
                    # input (in this call, e.g. every window with nothing known yet, or in an
                    # earlier one: most of the map is unchanged between planning cycles) are
                    # predicted once (`_window_cache`).
                    key = hashlib.blake2b(
                        crop.cpu().numpy().tobytes() + target.cpu().numpy().tobytes() + tag[i],
                        digest_size=20,
                    ).digest()
                    row = rows_of.setdefault(key, len(crops))
                    todo.append((i, r, c, row))
                    if row == len(crops):
                        crops.append(crop)
                        targets.append(target)
                        robots.append(i)
                        keys.append(key)
            if not todo:
                continue
            tgt = torch.cat(targets)
            predict = functools.partial(self._windows, crops, tgt, robots, emb)
            outs, computed = _through_cache(self._window_cache, keys, self.WINDOW_CACHE, predict)
            self.windows_predicted += computed
            self.windows_reused += len(todo) - computed
            pred = torch.cat(outs)
            for i, r, c, row in todo:
                sl = (slice(i, i + 1), slice(None), slice(r, r + w), slice(c, c + w))
                img[sl] = torch.where(tgt[row : row + 1] > 0.5, pred[row : row + 1], img[sl])
                known[sl] = 1.0
        return img[:, 0].cpu().numpy(), None

    def _windows(self, crops, tgt, robots, emb, idx: list[int]) -> list[torch.Tensor]:
        """Return the network's ``[1, 1, w, w]`` output for windows `idx` of one level (one
        batched call): crops ``[1, 1, w, w]`` each, targets `tgt` ``[K, 1, w, w]``, the robot
        of each window and T-AEM's embeddings (None for AEM)."""
        e = None if emb is None else emb[[robots[j] for j in idx]]
        x = torch.cat([torch.cat([crops[j] for j in idx]), tgt[idx]], 1)
        return [o[None].clone() for o in self.fast(x, e)]
