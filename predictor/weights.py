"""Weights on disk: ``<name>.safetensors`` plus a ``<name>.json`` sidecar (DESIGN.md).

The sidecar holds the architecture config, preset, dataset version, training steps, wall
time, held-out metrics and the sha256 of the tensor file. Loading checks the hash and the
config and fails with a message that names the file and the fix; a loaded state must hold
only finite numbers.
"""

from __future__ import annotations

import json
import os
import tempfile
from pathlib import Path
from typing import Any

import torch
from safetensors.torch import load_file, save_file

from testbed.core.config import UserError
from testbed.core.resources import WEIGHTS_ENV as WEIGHTS_ENV
from testbed.core.resources import shipped_weights_dir
from testbed.core.resources import weights_dir as weights_dir
from testbed.core.runio import give_default_mode, write_json_atomic, writing
from testbed.core.runio import sha256_file as sha256

WEIGHTS_DIR = shipped_weights_dir()
"""The shipped weights (package data); `weights_dir` gives the folder in use (a flag or
``$FOURCNET_WEIGHTS`` override it)."""


class WeightsError(UserError, RuntimeError):
    """A weights file is missing, corrupt or does not match the network asked for."""


def save_weights(
    model: torch.nn.Module, path: Path, config: dict[str, Any], meta: dict[str, Any]
) -> Path:
    """Write ``path`` (.safetensors) and its .json sidecar atomically; return the sidecar path."""
    path = Path(path).with_suffix(".safetensors")
    with writing(path.parent):
        path.parent.mkdir(parents=True, exist_ok=True)
    state = {k: v.detach().contiguous().cpu() for k, v in model.state_dict().items()}
    for k, v in state.items():
        if v.is_floating_point() and not torch.isfinite(v).all():
            raise WeightsError(f"refusing to save {path}: tensor {k} holds NaN/inf")
    with writing(path):  # a full or read-only disk: one line naming the file
        fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".safetensors.tmp")
        os.close(fd)
        try:
            save_file(state, tmp)
            give_default_mode(Path(tmp))  # mkstemp's 0600 would hide the weights from the group
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise
    side = path.with_suffix(".json")
    write_json_atomic(side, {"config": config, **meta, "sha256": sha256(path), "file": path.name})
    return side


def update_sidecar(path: Path, record: dict[str, Any]) -> Path:
    """Rewrite the sidecar of an existing weights file (e.g. a new calibration) atomically.

    The tensor file is untouched; its sha256 must still match the record's, so a sidecar
    is never re-pointed at different weights.
    """
    path = Path(path).with_suffix(".safetensors")
    got = sha256(path)
    if record.get("sha256") != got:
        raise WeightsError(f"{path} no longer matches its sidecar's sha256; retrain it")
    side = path.with_suffix(".json")
    write_json_atomic(side, record)
    return side


def read_sidecar(path: Path) -> dict[str, Any]:
    """Return the sidecar record of a weights file; raise WeightsError naming the file."""
    path = Path(path).with_suffix(".safetensors")
    side = path.with_suffix(".json")
    if not path.is_file() or not side.is_file():
        raise WeightsError(
            f"weights {path} (with {side.name}) not found; train them with "
            "`fourcnet train ...` or restore the file from the repository"
        )
    try:
        record = json.loads(side.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise WeightsError(
            f"{side} is not valid JSON ({exc}); restore it from the repository or retrain"
        ) from None
    if not isinstance(record, dict) or not isinstance(record.get("config", {}), dict):
        raise WeightsError(
            f"{side} is not a weights sidecar (expected a JSON object with a 'config' table); "
            "restore it from the repository or retrain"
        )
    return record


def load_weights(
    model: torch.nn.Module, path: Path, config: dict[str, Any] | None = None
) -> dict[str, Any]:
    """Load ``path`` into ``model`` after checking hash and config; return the sidecar."""
    path = Path(path).with_suffix(".safetensors")
    record = read_sidecar(path)
    digest = sha256(path)
    if digest != record.get("sha256"):
        raise WeightsError(
            f"{path} is corrupt: sha256 {digest[:12]}... does not match its "
            f"sidecar ({str(record.get('sha256'))[:12]}...); restore the file "
            "from the repository or retrain"
        )
    if config is not None and record.get("config") != config:
        got = record.get("config", {})
        key = min(k for k in set(config) | set(got) if config.get(k) != got.get(k))
        raise WeightsError(
            f"{path.with_suffix('.json')}: config key {key!r} is {got.get(key, '(missing)')!r}, "
            f"not {config.get(key, '(no such field)')!r} as the network asked for; build the "
            "network from the sidecar's config or retrain"
        )
    try:
        state = load_file(str(path))
    except Exception as exc:  # safetensors raises its own error types
        raise WeightsError(f"{path} cannot be read ({exc}); restore it or retrain") from None
    for k, v in state.items():
        if v.is_floating_point() and not torch.isfinite(v).all():
            raise WeightsError(f"{path}: tensor {k} holds NaN/inf; retrain")
    try:
        missing, unexpected = model.load_state_dict(state, strict=False)
    except RuntimeError as exc:  # shape mismatches: torch lists every tensor, not the file
        first = next((ln.strip() for ln in str(exc).splitlines() if "size mismatch" in ln), "")
        raise WeightsError(
            f"{path} does not fit the network ({first or 'tensor shapes differ'}); it was "
            "trained with another architecture: check the sidecar's config or retrain"
        ) from None
    if missing or unexpected:
        raise WeightsError(
            f"{path} does not fit the network (missing {missing[:3]}, "
            f"unexpected {unexpected[:3]}); check the sidecar's config"
        )
    return record
