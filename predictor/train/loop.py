"""The training loop shared by every network: batches, bf16, checkpoints, NaN stop, curves.

A run folder holds ``checkpoint.pt`` (models, optimiser, EMA, RNG states, loss history),
``loss.csv`` and ``loss.png`` (the paper's Fig. 5 style curve). ``--resume`` continues from
the checkpoint bit-for-bit: the batch generator's state is saved with it.
"""

from __future__ import annotations

import csv
import math
import os
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import torch
from torch import nn

from testbed.core.config import RunFailed, UserError, check_range


class TrainingDiverged(RunFailed, RuntimeError):
    """A loss became NaN or infinite; training stops rather than writing broken weights."""


class CheckpointError(UserError, RuntimeError):
    """A run folder's checkpoint cannot be resumed (unreadable, or another network's)."""


@dataclass(frozen=True)
class TrainConfig:
    """Optimisation settings of one training run."""

    steps: int = 4000
    """Optimiser steps."""
    batch: int = 32
    """Samples per step."""
    lr: float = 2e-4
    """Adam learning rate."""
    seed: int = 0
    """Seed of initialisation, batches and noise."""
    bf16: bool = True
    """bfloat16 autocast on CPU (1.5-4x faster where AMX-BF16 exists; fp32 if False)."""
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
        check_range(n, "max_minutes", self.max_minutes, 0.0, 1e5)


class Trainer:
    """Owns the modules, the optimiser and the run folder of one training run."""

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
        self.modules = modules
        self.extra = extra_state or {}
        self.cfg = cfg
        self.run_dir = Path(run_dir)
        self.run_dir.mkdir(parents=True, exist_ok=True)
        ps = (
            params
            if params is not None
            else [p for m in modules.values() for p in m.parameters() if p.requires_grad]
        )
        self.opt = torch.optim.Adam(ps, lr=cfg.lr)
        self.params = ps
        self.rng = np.random.default_rng(cfg.seed)
        self.gen = torch.Generator().manual_seed(cfg.seed)
        self.step = 0
        self.history: list[dict[str, float]] = []
        self.wall = 0.0
        self._t0 = time.perf_counter()

    # ---------------------------------------------------------------- checkpoints
    @property
    def ckpt_path(self) -> Path:
        """Return the checkpoint file of this run."""
        return self.run_dir / "checkpoint.pt"

    def save(self) -> None:
        """Write the checkpoint atomically."""
        state = {
            "name": self.name,
            "step": self.step,
            "wall": self.elapsed(),
            "modules": {k: m.state_dict() for k, m in self.modules.items()},
            "extra": {k: m.state_dict() for k, m in self.extra.items()},
            "opt": self.opt.state_dict(),
            "history": self.history,
            "rng": self.rng.bit_generator.state,
            "gen": self.gen.get_state(),
            "torch_rng": torch.get_rng_state(),
        }
        tmp = self.ckpt_path.with_suffix(".pt.tmp")
        torch.save(state, tmp)
        os.replace(tmp, self.ckpt_path)

    def resume(self) -> bool:
        """Load the checkpoint if there is one; return True when resumed."""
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
        self.opt.load_state_dict(st["opt"])
        self.history = st["history"]
        self.rng.bit_generator.state = st["rng"]
        self.gen.set_state(st["gen"])
        torch.set_rng_state(st["torch_rng"])
        self.step = st["step"]
        self.wall = st["wall"]
        self._t0 = time.perf_counter()
        return True

    def elapsed(self) -> float:
        """Return wall seconds of training so far, across resumes."""
        return self.wall + time.perf_counter() - self._t0

    # ---------------------------------------------------------------- stepping
    def autocast(self):
        """Return the bf16 autocast context (or a no-op one)."""
        return torch.autocast("cpu", dtype=torch.bfloat16, enabled=self.cfg.bf16)

    def optimise(self, loss: torch.Tensor, parts: dict[str, float] | None = None) -> float:
        """Back-propagate ``loss``, step, log; raise TrainingDiverged on NaN/inf."""
        value = float(loss.detach())
        if not math.isfinite(value):
            raise TrainingDiverged(
                f"{self.name}: loss is {value} at step {self.step}; the last good checkpoint "
                f"is {self.ckpt_path} (lower --lr, or check the data), nothing was saved"
            )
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
        """Return True when the step budget or the wall-clock limit is reached."""
        if self.step >= self.cfg.steps:
            return True
        return self.cfg.max_minutes > 0 and self.elapsed() > 60 * self.cfg.max_minutes

    def run(
        self,
        step_fn: Callable[[], float],
        validate: Callable[[], dict] | None = None,
        progress: bool = True,
    ) -> None:
        """Call ``step_fn`` until done, checkpointing, validating and writing the curves."""
        bar = None
        if progress:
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
        self.save()
        self.write_curves()

    # ---------------------------------------------------------------- curves
    def write_curves(self) -> None:
        """Write loss.csv and loss.png from the history."""
        if not self.history:
            return
        keys = sorted({k for r in self.history for k in r})
        with open(self.run_dir / "loss.csv", "w", newline="") as f:
            w = csv.DictWriter(f, fieldnames=keys)
            w.writeheader()
            w.writerows(self.history)
        plot_curves(self.history, self.run_dir / "loss.png", self.name)


def plot_curves(history: list[dict[str, Any]], path: Path, title: str) -> None:
    """Draw every numeric series against ``step`` into a PNG (OpenCV, log-free linear axes)."""
    series = sorted({k for r in history for k in r} - {"step", "wall_s"})
    w, h, m = 720, 420, 50
    img = np.full((h, w, 3), 255, np.uint8)
    colors = [
        (180, 80, 20),
        (30, 120, 230),
        (40, 160, 40),
        (20, 20, 200),
        (150, 60, 150),
        (60, 60, 60),
    ]
    steps = [r["step"] for r in history]
    x0, x1 = min(steps), max(max(steps), min(steps) + 1)
    cv2.rectangle(img, (m, m // 2), (w - m // 2, h - m), (0, 0, 0), 1)
    for i, key in enumerate(series):
        pts = [(r["step"], r[key]) for r in history if key in r and math.isfinite(r[key])]
        if len(pts) < 2:
            continue
        vals = np.array([p[1] for p in pts])
        lo, hi = float(vals.min()), float(vals.max())
        hi = hi if hi > lo else lo + 1e-9
        xy = np.array(
            [
                [
                    m + (s - x0) / (x1 - x0) * (w - 1.5 * m),
                    h - m - (v - lo) / (hi - lo) * (h - 1.5 * m),
                ]
                for s, v in pts
            ],
            np.int32,
        )
        c = colors[i % len(colors)]
        cv2.polylines(img, [xy], False, c, 1, cv2.LINE_AA)
        cv2.putText(
            img,
            f"{key}: {lo:.4g}..{hi:.4g}",
            (m + 5, m // 2 + 16 + 16 * i),
            cv2.FONT_HERSHEY_SIMPLEX,
            0.4,
            c,
            1,
            cv2.LINE_AA,
        )
    cv2.putText(
        img,
        f"{title} (each series scaled to its own range)",
        (m, 18),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.45,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    cv2.putText(
        img,
        f"step {x0}..{x1}",
        (m, h - m // 2),
        cv2.FONT_HERSHEY_SIMPLEX,
        0.4,
        (0, 0, 0),
        1,
        cv2.LINE_AA,
    )
    cv2.imwrite(str(path), img)
