"""The training loop shared by every network: device, precision, several processes (DDP),
batches, checkpoints, NaN stop, curves.

A run folder holds ``checkpoint.pt`` (models, optimiser, EMA, RNG states, loss history),
``loss.csv`` and ``loss.png`` (the paper's Fig. 5 style curves, drawn with matplotlib).
``--resume`` continues from the checkpoint bit-for-bit: the batch generator's state is saved
with it.

Device and precision (`predictor.device.resolve_device`, `resolve_precision`): ``auto``
trains on CUDA when torch sees a GPU, else on the CPU; bf16 autocast where the device
computes it natively (CUDA with bf16, CPUs with AVX512-BF16 or AMX), fp32 elsewhere (bf16
emulated on a plain AVX2 CPU made a CMTP step 10x slower). Checkpoints are saved with CPU
tensors: they resume on any device.

Several processes (``torchrun --nproc-per-node N ...``, `distributed`): one process per rank,
``nccl`` on CUDA and ``gloo`` on the CPU; the trained modules are wrapped in
DistributedDataParallel (gradients averaged), each rank draws its batches from its own shard
of the training samples (``indices[rank::world]``) with its own seed, and one all-gather per
step agrees the logged loss (mean over ranks), a NaN stop and the wall clock of ``--minutes``
so that every rank stops at the same step. Rank 0 alone writes checkpoints (with every rank's
RNG states), curves, weights and sidecars; the others wait at a barrier.
"""

from __future__ import annotations

import csv
import datetime
import math
import os
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, TypeVar

import numpy as np
import torch
from torch import nn

from predictor.device import resolve_device
from testbed.core.config import ConfigError, RunFailed, UserError, check_range

DeviceName = Literal["auto", "cpu", "cuda"]
"""Where training (and evaluation) runs: auto = CUDA when torch sees a GPU, else the CPU."""
Precision = Literal["auto", "fp32", "bf16"]
"""Autocast precision: auto = bf16 where the device computes it natively, else fp32."""

_RANK_STRIDE = 0x9E3779B97F4A7C15  # odd 64-bit constant: rank r's seed is seed + r * stride
_T = TypeVar("_T")


class TrainingDiverged(RunFailed, RuntimeError):
    """A loss became NaN or infinite; training stops rather than writing broken weights."""


class CheckpointError(UserError, RuntimeError):
    """A run folder's checkpoint cannot be resumed (unreadable, or another network's)."""


# ------------------------------------------------------------------------------ device
def cpu_has_bf16() -> bool:
    """Return True when this CPU computes bfloat16 natively (AVX512-BF16 or AMX tiles)."""
    cpu = getattr(torch, "cpu", None)
    checks = ("_is_avx512_bf16_supported", "_is_amx_tile_supported")
    return any(bool(getattr(cpu, name, lambda: False)()) for name in checks)


def resolve_precision(name: str, device: torch.device, flag: str = "--precision") -> str:
    """Return ``fp32`` or ``bf16`` for ``--precision`` ``name`` on ``device``: auto = bf16 on a
    CUDA GPU with bf16 support or a CPU with AVX512-BF16/AMX, fp32 otherwise."""
    if name not in ("auto", "fp32", "bf16"):
        raise ConfigError(f"{flag} {name!r}: choose auto, fp32 or bf16")
    cuda = device.type == "cuda"
    native = torch.cuda.is_bf16_supported() if cuda else cpu_has_bf16()
    if name == "auto":
        return "bf16" if native else "fp32"
    if name == "bf16" and cuda and not native:
        raise ConfigError(f"{flag} bf16: this GPU has no bfloat16; use {flag} fp32 or auto")
    return name


def to_device(batch: dict[str, torch.Tensor], device: torch.device) -> dict[str, torch.Tensor]:
    """Return ``batch`` on ``device``: unchanged on the CPU; on CUDA copied from pinned host
    memory without blocking (the copy overlaps the work already queued on the GPU)."""
    if device.type == "cpu":
        return batch
    return {k: v.pin_memory().to(device, non_blocking=True) for k, v in batch.items()}


def _cpu(obj: Any) -> Any:
    """Return ``obj`` (nested dicts, lists, tuples of tensors) with every tensor on the CPU."""
    if isinstance(obj, torch.Tensor):
        return obj.detach().cpu()
    if isinstance(obj, dict):
        return {k: _cpu(v) for k, v in obj.items()}
    if isinstance(obj, (list, tuple)):
        return type(obj)(_cpu(v) for v in obj)
    return obj


def rank_seed(seed: int, rank: int) -> int:
    """Return the seed of rank ``rank``'s batches and noise: ``seed`` itself on rank 0 (a
    single process trains as ever), a distinct 64-bit seed on every other rank."""
    return (seed + rank * _RANK_STRIDE) % 2**64


# ------------------------------------------------------------------------------ processes
@dataclass(frozen=True)
class Dist:
    """This process's place among the training processes (one process: rank 0 of 1)."""

    rank: int = 0
    """Global rank (torchrun's RANK)."""
    world: int = 1
    """Number of processes (WORLD_SIZE)."""
    local_rank: int = 0
    """Rank on this node (LOCAL_RANK): which GPU it uses."""

    @property
    def active(self) -> bool:
        """Return True when several processes train together."""
        return self.world > 1

    @property
    def main(self) -> bool:
        """Return True on rank 0, the process that writes files."""
        return self.rank == 0


def dist_env() -> Dist:
    """Return the rank layout torchrun put into the environment (WORLD_SIZE, RANK,
    LOCAL_RANK); one process when WORLD_SIZE is unset."""
    vals = {}
    rank = os.environ.get("RANK", "0")
    for key, default in (("WORLD_SIZE", "1"), ("RANK", "0"), ("LOCAL_RANK", rank)):
        raw = os.environ.get(key, default)
        try:
            vals[key] = int(raw)
        except ValueError:
            raise ConfigError(f"environment {key}={raw!r}: it must be an integer") from None
    world, rank, local = vals["WORLD_SIZE"], vals["RANK"], vals["LOCAL_RANK"]
    if world < 1 or not 0 <= rank < world or local < 0:
        raise ConfigError(
            f"environment WORLD_SIZE={world} RANK={rank} LOCAL_RANK={local}: ranks run from 0 "
            "to WORLD_SIZE - 1 (start the processes with torchrun)"
        )
    return Dist(rank, world, local)


def current_dist() -> Dist:
    """Return this process's rank layout: the initialised process group's, else one process."""
    import torch.distributed as td

    if not (td.is_available() and td.is_initialized()):
        return Dist()
    return Dist(td.get_rank(), td.get_world_size(), dist_env().local_rank)


@contextmanager
def distributed(device: str = "auto", timeout_minutes: float = 60.0) -> Iterator[Dist]:
    """Join the other training processes for the duration of the block (nothing to do for
    one process); yield this process's `Dist`.

    Under torchrun (WORLD_SIZE > 1) the process group is initialised from the environment
    (MASTER_ADDR, MASTER_PORT, RANK, WORLD_SIZE): ``nccl`` with one GPU per local rank where
    ``device`` resolves to CUDA, ``gloo`` on the CPU. ``timeout_minutes`` bounds a collective,
    and so how long ranks wait while rank 0 calibrates and saves.
    """
    env = dist_env()
    if not env.active:
        yield env
        return
    import torch.distributed as td

    if td.is_initialized():  # an enclosing block joined (and will leave)
        yield current_dist()
        td.barrier()
        return
    dev = resolve_device(device, env.local_rank)
    if dev.type == "cuda":
        torch.cuda.set_device(dev)
    td.init_process_group(
        "nccl" if dev.type == "cuda" else "gloo",
        timeout=datetime.timedelta(minutes=timeout_minutes),
    )
    yield current_dist()
    # Only on success: after an error on one rank, torchrun ends the others.
    td.barrier()
    td.destroy_process_group()


def on_main(fn: Callable[[], _T]) -> _T:
    """Return ``fn()`` computed on rank 0 and handed to every rank (a user error raised there
    is raised on every rank, so none waits forever); with one process, just ``fn()``."""
    d = current_dist()
    if not d.active:
        return fn()
    import torch.distributed as td

    box: list[Any] = [None]
    if d.main:
        try:
            box[0] = ("ok", fn())
        except Exception as exc:  # handed over, then raised on every rank
            box[0] = ("error", exc)
    td.broadcast_object_list(box, src=0)
    kind, value = box[0]
    if kind == "error":
        raise value
    return value


def barrier() -> None:
    """Wait until every training process gets here (nothing with one process)."""
    if current_dist().active:
        import torch.distributed as td

        td.barrier()


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of one training run."""

    steps: int = 4000
    """Optimiser steps (per rank: every rank takes each step)."""
    batch: int = 32
    """Samples per step (per rank: N ranks see N x batch samples per step)."""
    lr: float = 2e-4
    """Adam learning rate."""
    seed: int = 0
    """Seed of initialisation, batches and noise (rank r > 0: `rank_seed`)."""
    precision: Precision = "auto"
    """Autocast precision: auto (bf16 where native: CUDA with bf16, AVX512-BF16/AMX CPUs;
    else fp32), fp32 or bf16."""
    device: DeviceName = "auto"
    """auto (CUDA if torch sees a GPU), cpu or cuda (this process's GPU under torchrun)."""
    log_every: int = 25
    """Steps between loss-log rows."""
    ckpt_every: int = 250
    """Steps between checkpoints."""
    val_every: int = 500
    """Steps between validation evaluations (0 = never)."""
    max_minutes: float = 0.0
    """Stop (with a checkpoint) after this many wall minutes; 0 = no limit."""

    def __post_init__(self) -> None:
        n = type(self).__name__
        check_range(n, "steps", self.steps, 1, 10**8)
        check_range(n, "batch", self.batch, 1, 4096)
        check_range(n, "lr", self.lr, 0.0, 1.0, lo_open=True)
        check_range(n, "log_every", self.log_every, 1, 10**6)
        check_range(n, "ckpt_every", self.ckpt_every, 1, 10**8)
        check_range(n, "val_every", self.val_every, 0, 10**8)
        check_range(n, "max_minutes", self.max_minutes, 0.0, 1e5)
        if self.precision not in ("auto", "fp32", "bf16"):
            raise ConfigError(f"{n}.precision = {self.precision!r}; choose auto, fp32 or bf16")
        if self.device not in ("auto", "cpu", "cuda"):
            raise ConfigError(f"{n}.device = {self.device!r}; choose auto, cpu or cuda")


VAL_SAMPLES = 128
"""Held-out samples behind the validation curve (``val_*`` in loss.csv) of the networks that
have no validation of their own: the first of the run's validation maps, the same at every
validation."""


def held_out_batches(
    val: Any, batch: int, seed: int, device: torch.device, main: bool = True
) -> list[dict[str, torch.Tensor]]:
    """Return the fixed validation batches of ``val`` (an ``ArrayData`` or None): its first
    `VAL_SAMPLES` samples in chunks of ``batch``, each sample's CSP drawn once from ``seed``
    (a generator of its own: training's draws are untouched), on ``device``. None on a rank
    other than the ``main`` one (rank 0 alone validates)."""
    if val is None or len(val) == 0 or not main:
        return []
    n = min(VAL_SAMPLES, len(val))
    rng = np.random.default_rng(seed)
    csp = rng.integers(0, val.trajectories.shape[1], n)  # given, so `sample` draws nothing
    return [
        to_device(val.sample(np.arange(i, min(i + batch, n)), rng, csp[i : i + batch]), device)
        for i in range(0, n, batch)
    ]


@torch.no_grad()
def held_out_mean(
    modules: list[torch.nn.Module],
    batches: list[dict[str, torch.Tensor]],
    fn: Callable[[dict[str, torch.Tensor]], dict[str, Any]],
) -> dict[str, float]:
    """Return the sample-weighted mean over ``batches`` of ``fn(batch)`` (named scalars),
    with ``modules`` in eval mode and no gradients; each module goes back to its own mode,
    so validating changes neither the weights nor the BatchNorm statistics."""
    was = [m.training for m in modules]
    for m in modules:
        m.eval()
    total: dict[str, float] = {}
    n = 0
    try:
        for b in batches:
            k = len(b["truth"])
            for key, v in fn(b).items():
                total[key] = total.get(key, 0.0) + float(v) * k
            n += k
    finally:
        for m, w in zip(modules, was, strict=True):
            m.train(w)
    return {key: v / max(n, 1) for key, v in total.items()}


class Trainer:
    """Owns the modules, the optimiser and the run folder of one training run.

    The modules (and ``extra_state``, e.g. an EMA target) are moved to the run's device;
    forward passes that train go through `wrapped` (DistributedDataParallel under several
    processes, the modules themselves otherwise), while ``modules`` keep the plain networks
    whose state dicts are saved. Step functions draw batches with `draw` from their `shard`
    and move them with `to_device`.
    """

    def __init__(
        self,
        name: str,
        modules: dict[str, nn.Module],
        cfg: TrainConfig,
        run_dir: Path,
        params: list[nn.Parameter] | None = None,
        extra_state: dict[str, nn.Module] | None = None,
    ) -> None:
        self.name = name
        self.dist = current_dist()
        self.device = resolve_device(cfg.device, self.dist.local_rank)
        self.precision = resolve_precision(cfg.precision, self.device)
        self.modules = {k: m.to(self.device) for k, m in modules.items()}
        self.extra = {k: m.to(self.device) for k, m in (extra_state or {}).items()}
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        if self.dist.main:
            self.run_dir.mkdir(parents=True, exist_ok=True)
        self.wrapped: dict[str, nn.Module] = dict(self.modules)
        if self.dist.active:
            from torch.nn.parallel import DistributedDataParallel

            ids = [self.device.index] if self.device.type == "cuda" else None
            for k, m in self.modules.items():
                if any(p.requires_grad for p in m.parameters()):
                    self.wrapped[k] = DistributedDataParallel(m, device_ids=ids)
        ps = (
            params
            if params is not None
            else [p for m in self.modules.values() for p in m.parameters() if p.requires_grad]
        )
        self.opt = torch.optim.Adam(ps, lr=cfg.lr)
        self.params = ps
        seed = rank_seed(cfg.seed, self.dist.rank)
        self.rng = np.random.default_rng(seed)
        self.gen = torch.Generator().manual_seed(seed)
        if self.dist.rank > 0:  # dropout and other global draws differ per rank too
            torch.manual_seed(seed)
        self.step = 0
        self.history: list[dict[str, float]] = []
        self.wall = 0.0
        self._t0 = time.perf_counter()
        self._agreed_wall = 0.0  # the largest elapsed() over ranks at the last step

    # ---------------------------------------------------------------- batches
    def shard(self, indices: np.ndarray) -> np.ndarray:
        """Return this rank's share of the sample ``indices`` (``indices[rank::world]``; all
        of them for one process); raise ConfigError when a rank would get none."""
        d = self.dist
        part = np.asarray(indices)[d.rank :: d.world]
        if len(part) == 0:
            raise ConfigError(
                f"{self.name}: {len(indices)} training samples cannot be shared by {d.world} "
                "processes; train on more samples or with fewer processes (--nproc-per-node)"
            )
        return part

    def draw(self, pool: np.ndarray, n: int) -> np.ndarray:
        """Return ``n`` sample indices drawn with replacement from ``pool`` (a `shard`)."""
        return np.asarray(pool)[self.rng.integers(0, len(pool), n)]

    def to_device(self, batch: dict[str, torch.Tensor]) -> dict[str, torch.Tensor]:
        """Return ``batch`` on the run's device (see the module function `to_device`)."""
        return to_device(batch, self.device)

    # ---------------------------------------------------------------- checkpoints
    @property
    def ckpt_path(self) -> Path:
        """Return the checkpoint file of this run."""
        return self.run_dir / "checkpoint.pt"

    def _rng_state(self) -> dict[str, Any]:
        st = {
            "rng": self.rng.bit_generator.state,
            "gen": self.gen.get_state(),
            "torch_rng": torch.get_rng_state(),
        }
        if self.device.type == "cuda":
            st["cuda_rng"] = torch.cuda.get_rng_state(self.device)
        return st

    def save(self) -> None:
        """Write the checkpoint atomically (rank 0; every rank takes part: their RNG states
        are gathered into it). Tensors are saved on the CPU, so it resumes on any device."""
        mine = self._rng_state()
        ranks = [mine]
        if self.dist.active:
            import torch.distributed as td

            ranks = [None] * self.dist.world
            td.all_gather_object(ranks, _cpu(mine))
        if not self.dist.main:
            return
        state = {
            "name": self.name,
            "step": self.step,
            "wall": self.elapsed(),
            "modules": {k: _cpu(m.state_dict()) for k, m in self.modules.items()},
            "extra": {k: _cpu(m.state_dict()) for k, m in self.extra.items()},
            "opt": _cpu(self.opt.state_dict()),
            "history": self.history,
            **_cpu(mine),
            "ranks": ranks,
        }
        tmp = self.ckpt_path.with_suffix(".pt.tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.ckpt_path)

    def resume(self) -> bool:
        """Load the checkpoint if there is one (every rank reads rank 0's file); return True
        when resumed. Each rank takes back its own RNG states when the checkpoint has as many
        ranks; otherwise ranks above 0 restart their streams from the seed and the step."""
        if not self.ckpt_path.is_file():
            return False
        try:
            st = torch.load(self.ckpt_path, map_location="cpu", weights_only=False)
        except Exception as exc:
            raise CheckpointError(
                f"{self.ckpt_path} cannot be read ({exc}); delete it to start over"
            ) from None
        owner = st.get("name") if isinstance(st, dict) else None
        if owner != self.name:
            raise CheckpointError(
                f"{self.ckpt_path} belongs to {owner!r}, not {self.name!r}; use another --run-dir"
            )
        for k, m in self.modules.items():
            m.load_state_dict(st["modules"][k])
        for k, m in self.extra.items():
            m.load_state_dict(st["extra"][k])
        self.opt.load_state_dict(st["opt"])  # moves the moments to the parameters' device
        self.history = st["history"]
        self.step = st["step"]
        self.wall = self._agreed_wall = st["wall"]
        ranks = st.get("ranks") or [st]
        if self.dist.rank == 0 or len(ranks) == self.dist.world:
            mine = ranks[self.dist.rank] if len(ranks) > self.dist.rank else st
            self.rng.bit_generator.state = mine["rng"]
            self.gen.set_state(mine["gen"])
            torch.set_rng_state(mine["torch_rng"])
            if "cuda_rng" in mine and self.device.type == "cuda":
                torch.cuda.set_rng_state(mine["cuda_rng"], self.device)
        else:  # resumed with another number of processes
            seed = rank_seed(self.cfg.seed + self.step, self.dist.rank)
            self.rng = np.random.default_rng(seed)
            self.gen.manual_seed(seed)
            torch.manual_seed(seed)
        self._t0 = time.perf_counter()
        return True

    def elapsed(self) -> float:
        """Return wall seconds of training so far, across resumes."""
        return self.wall + time.perf_counter() - self._t0

    def budget_elapsed(self) -> float:
        """Return the wall seconds ``--minutes`` counts: this process's `elapsed`, or under
        several processes the largest over ranks at the last step (the same on every rank)."""
        return self._agreed_wall if self.dist.active else self.elapsed()

    def progress(self) -> float:
        """Return the share of the budget used, in [0, 1]: steps, or wall minutes when a time
        limit is set, whichever is further (the same on every rank)."""
        frac = self.step / self.cfg.steps
        if self.cfg.max_minutes > 0:
            frac = max(frac, self.budget_elapsed() / (60 * self.cfg.max_minutes))
        return min(frac, 1.0)

    # ---------------------------------------------------------------- stepping
    def autocast(self):
        """Return the autocast context of the run's device and precision (a no-op in fp32)."""
        return torch.autocast(
            self.device.type, dtype=torch.bfloat16, enabled=self.precision == "bf16"
        )

    def _agree(self, value: float) -> float:
        """Return the mean loss over ranks after one all-gather of (loss, finite, wall);
        raise TrainingDiverged on every rank when any rank's loss is not finite."""
        finite = math.isfinite(value)
        if not self.dist.active:
            bad = 0 if finite else 1
            mean = value
        else:
            import torch.distributed as td

            mine = torch.tensor(
                [value if finite else 0.0, 0.0 if finite else 1.0, self.elapsed()],
                dtype=torch.float64,
                device=self.device,
            )
            parts = [torch.empty_like(mine) for _ in range(self.dist.world)]
            td.all_gather(parts, mine)
            rows = torch.stack(parts).cpu()
            bad = int(rows[:, 1].sum())
            mean = float(rows[:, 0].sum()) / self.dist.world
            self._agreed_wall = float(rows[:, 2].max())
        if bad:
            what = (
                f"not finite on {bad} of {self.dist.world} processes"
                if self.dist.active
                else str(value)
            )
            raise TrainingDiverged(
                f"{self.name}: loss is {what} at step {self.step}; the last good checkpoint "
                f"is {self.ckpt_path} (lower --lr, or check the data), nothing was saved"
            )
        return mean

    def optimise(self, loss: torch.Tensor, parts: dict[str, float] | None = None) -> float:
        """Back-propagate ``loss``, step, log; raise TrainingDiverged on NaN/inf.

        Under several processes the gradients are averaged by DDP in the backward pass and the
        returned (and logged) loss is the mean over ranks."""
        value = self._agree(float(loss.detach()))
        self.opt.zero_grad(set_to_none=True)
        loss.backward()
        torch.nn.utils.clip_grad_norm_(self.params, 1.0)
        self.opt.step()
        self.step += 1
        if self.step % self.cfg.log_every == 0 or self.step == 1:
            row = {"step": self.step, "loss": value, "wall_s": self.elapsed(), **(parts or {})}
            self.history.append(row)
        return value

    def log_row(self, row: dict[str, float]) -> None:
        """Append a row (e.g. validation metrics) to the history."""
        self.history.append({"step": self.step, "wall_s": self.elapsed(), **row})

    def done(self) -> bool:
        """Return True when the step budget or the wall-clock limit is reached (under several
        processes on the same step everywhere: the clock is agreed at each step)."""
        if self.step >= self.cfg.steps:
            return True
        return self.cfg.max_minutes > 0 and self.budget_elapsed() > 60 * self.cfg.max_minutes

    def run(
        self,
        step_fn: Callable[[], float],
        validate: Callable[[], dict] | None = None,
        progress: bool = True,
    ) -> None:
        """Call ``step_fn`` until done, checkpointing, validating (rank 0) and writing the
        curves (rank 0)."""
        bar = None
        if progress and self.dist.main:
            from tqdm import tqdm

            bar = tqdm(total=self.cfg.steps, initial=self.step, desc=self.name, unit="step")
        try:
            while not self.done():
                value = step_fn()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(loss=f"{value:.4g}")
                if (
                    validate is not None
                    and self.dist.main
                    and self.cfg.val_every
                    and self.step % self.cfg.val_every == 0
                ):
                    self.log_row({f"val_{k}": v for k, v in validate().items()})
                if self.step % self.cfg.ckpt_every == 0:
                    self.save()
                    self.write_curves()
        finally:
            if bar is not None:
                bar.close()
        self._sync_buffers()
        self.save()
        self.write_curves()

    def _sync_buffers(self) -> None:
        """Give every rank rank 0's buffers (BatchNorm statistics): DDP hands them over at
        the start of each forward pass, so the last pass leaves each rank its own."""
        if not self.dist.active:
            return
        import torch.distributed as td

        for m in self.modules.values():
            for buf in m.buffers():
                td.broadcast(buf, src=0)

    # ---------------------------------------------------------------- curves
    def write_curves(self) -> None:
        """Write loss.csv and loss.png from the history (rank 0)."""
        if not self.history or not self.dist.main:
            return
        keys = sorted({k for r in self.history for k in r})
        with open(self.run_dir / "loss.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(self.history)
        plot_curves(self.history, self.run_dir / "loss.png", self.name)


def plot_curves(history: list[dict[str, Any]], path: Path, title: str) -> None:
    """Draw every numeric series of ``history`` against ``step`` into a PNG (matplotlib, Agg).

    One panel per series (its own linear y axis), sharing the step axis; series with fewer
    than two finite points are left out.
    """
    import matplotlib

    matplotlib.use("Agg")  # files only: never a display
    from matplotlib import pyplot as plt

    series = []
    for key in sorted({k for r in history for k in r} - {"step", "wall_s"}):
        pts = [
            (r["step"], float(r[key]))
            for r in history
            if isinstance(r.get(key), (int, float)) and math.isfinite(r[key])
        ]
        if len(pts) >= 2:
            series.append((key, np.array(pts)))
    fig, axes = plt.subplots(
        max(1, len(series)), 1, sharex=True, figsize=(7.2, 1.2 + 1.6 * max(1, len(series))),
        squeeze=False,
    )  # fmt: skip
    for ax, (key, pts) in zip(axes[:, 0], series, strict=False):
        ax.plot(pts[:, 0], pts[:, 1], lw=1)
        ax.set_ylabel(key, fontsize=8)
        ax.grid(alpha=0.3)
        ax.tick_params(labelsize=7)
    axes[-1, 0].set_xlabel("step")
    axes[0, 0].set_title(title, fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)
