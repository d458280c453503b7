"""Training with several processes (DDP over gloo on the CPU), devices and precision.

Two ranks are started as torchrun would start them (MASTER_ADDR, MASTER_PORT, WORLD_SIZE,
RANK, LOCAL_RANK) and run ``fourcnet train reg`` on a tiny dataset, then resume it; a small
launcher around the commands reports what each rank did in each: its final parameters, the
training samples it drew and the weights it saved.
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest
import torch

from predictor.data import DataPreset, generate
from predictor.train import loop
from predictor.train.cli import legacy_precision
from predictor.weights import WEIGHTS_DIR
from testbed.app.cli import main
from testbed.core.config import ConfigError

# 6 maps: 8 training samples (4 per rank), one validation and one test map.
TINY = DataPreset(
    name="tiny", cells=32, world_size=7.5, count=12, shard_size=8, samples_per_map=2,
    test_fraction=0.34, csp=(0.5, 1.0),
)  # fmt: skip

# One rank: joins the group once, runs each `fourcnet` command of the JSON list argv[2] and
# records what it did into OUT/rank<r>-<command>.{json,pt}.
LAUNCHER = textwrap.dedent(
    """
    import json, os, sys
    import torch
    from predictor import weights
    from predictor.train import loop
    from predictor.train.data import ArrayData
    from testbed.app.cli import main

    out, commands = sys.argv[1], json.loads(sys.argv[2])
    rank = int(os.environ["RANK"])
    seen, saved = [], []
    sample, run, save = ArrayData.sample, loop.Trainer.run, weights.save_weights

    def spy_sample(self, idx, rng, csp=None):
        if csp is None:  # training batches only
            seen.extend(int(i) for i in idx)
        return sample(self, idx, rng, csp)

    def spy_run(self, *a, **k):
        run(self, *a, **k)
        torch.save({k: m.state_dict() for k, m in self.modules.items()}, f"{out}/rank{rank}.pt")

    def spy_save(model, path, *rest):
        saved.append(str(path))
        return save(model, path, *rest)

    ArrayData.sample, loop.Trainer.run, weights.save_weights = spy_sample, spy_run, spy_save
    with loop.distributed("cpu"):
        for i, argv in enumerate(commands):
            seen.clear(), saved.clear()
            code = main(argv)
            os.replace(f"{out}/rank{rank}.pt", f"{out}/rank{rank}-{i}.pt")
            with open(f"{out}/rank{rank}-{i}.json", "w") as f:
                json.dump({"code": code, "seen": seen, "saved": saved}, f)
            if code:
                sys.exit(code)
    """
)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _launch(tmp: Path, commands: list[list[str]], world: int = 2) -> list[list[dict]]:
    """Run the ``fourcnet`` ``commands`` in turn on ``world`` gloo ranks; return the reports,
    ``[command][rank]``."""
    out = tmp / "ranks"
    out.mkdir()
    script = out / "launch.py"
    script.write_text(LAUNCHER)
    port = str(_free_port())
    procs = []
    for rank in range(world):
        env = {
            **os.environ,
            "MASTER_ADDR": "127.0.0.1",
            "MASTER_PORT": port,
            "WORLD_SIZE": str(world),
            "RANK": str(rank),
            "LOCAL_RANK": str(rank),
            "OMP_NUM_THREADS": "1",
            "CUDA_VISIBLE_DEVICES": "",  # gloo on the CPU even on a GPU machine
        }
        cmd = [sys.executable, str(script), str(out), json.dumps(commands)]
        procs.append(
            subprocess.Popen(
                cmd, env=env, cwd=tmp, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True
            )
        )
    logs = []
    try:
        for p in procs:
            logs.append(p.communicate(timeout=180)[0])
    finally:
        for p in procs:
            if p.poll() is None:
                p.kill()
    for rank, (p, log) in enumerate(zip(procs, logs, strict=True)):
        assert p.returncode == 0, f"rank {rank} exited {p.returncode}:\n{log[-3000:]}"
    reports = []
    for i in range(len(commands)):
        row = []
        for rank in range(world):
            rep = json.loads((out / f"rank{rank}-{i}.json").read_text())
            rep["params"] = torch.load(out / f"rank{rank}-{i}.pt", weights_only=True)
            rep["log"] = logs[rank]
            row.append(rep)
        reports.append(row)
    return reports


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("ddpdata") / "tiny"
    generate(out, TINY, seed=5, workers=1, progress=False)
    return out


def _assert_same_params(reports: list[dict]) -> None:
    a, b = (r["params"]["net"] for r in reports)
    assert a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


def test_two_gloo_ranks_end_with_identical_weights_and_only_rank_0_writes(data, tmp_path):
    w = tmp_path / "weights"
    w.mkdir()
    for suffix in (".safetensors", ".json"):  # unet-reg needs the trajectory encoder
        shutil.copy(WEIGHTS_DIR / f"traj_encoder_small{suffix}", w)
    run = tmp_path / "run"
    common = ["train", "reg", "--data", str(data), "--weights-dir", str(w), "--batch", "3"]
    common += ["--run-dir", str(run), "--device", "cpu", "--seed", "4"]
    first, resumed = _launch(
        tmp_path, [[*common, "--steps", "2"], [*common, "--steps", "4", "--resume"]]
    )
    _assert_same_params(first)
    # Rank 0 alone calibrated and saved, once; the other rank printed nothing.
    assert first[0]["saved"] == [str(run / "weights" / "unet_reg_small")]
    assert first[1]["saved"] == [] and "wrote" not in first[1]["log"]
    # Each rank drew its batches from its own shard: training indices 0, 2, 4 ... and 1, 3 ...
    s0, s1 = (set(r["seen"]) for r in first)
    assert len(first[0]["seen"]) == len(first[1]["seen"]) == 2 * 3
    assert s0 <= {0, 2, 4, 6} and s1 <= {1, 3, 5, 7}
    # Resumed on both ranks from rank 0's checkpoint: two more steps to the budget of 4.
    _assert_same_params(resumed)
    assert len(resumed[1]["seen"]) == 2 * 3 and resumed[1]["saved"] == []
    assert not all(
        torch.equal(first[0]["params"]["net"][k], v) for k, v in resumed[0]["params"]["net"].items()
    )
    side = json.loads((run / "weights" / "unet_reg_small.json").read_text())
    assert side["steps"] == 4 and side["train"]["ranks"] == 2
    assert side["train"]["device"] == "cpu"
    assert side["train"]["precision"] == loop.resolve_precision("auto", torch.device("cpu"))
    assert 0.4 <= side["threshold"] <= 0.9
    # The saved tensors are the unwrapped network's (no DDP "module." prefix), rank 0's.
    from safetensors.torch import load_file

    saved = load_file(run / "weights" / "unet_reg_small.safetensors")
    params = resumed[0]["params"]["net"]
    assert saved.keys() == params.keys() and all(torch.equal(saved[k], params[k]) for k in saved)
    ckpt = torch.load(run / "checkpoint.pt", weights_only=False)
    assert ckpt["step"] == 4 and len(ckpt["ranks"]) == 2
    assert ckpt["ranks"][0]["rng"] != ckpt["ranks"][1]["rng"]  # per-rank streams
    assert all(v.device.type == "cpu" for v in ckpt["modules"]["net"].values())


def test_precision_auto_follows_the_devices_native_bf16(monkeypatch):
    cpu = torch.device("cpu")
    monkeypatch.setattr(loop, "cpu_has_bf16", lambda: False)
    assert loop.resolve_precision("auto", cpu) == "fp32"
    assert loop.resolve_precision("bf16", cpu) == "bf16"  # asked for: emulated, but allowed
    monkeypatch.setattr(loop, "cpu_has_bf16", lambda: True)
    assert loop.resolve_precision("auto", cpu) == "bf16"
    assert loop.resolve_precision("fp32", cpu) == "fp32"
    assert legacy_precision(["reg", "--no-bf16", "--steps", "2"]) == [
        "reg", "--precision", "fp32", "--steps", "2",
    ]  # fmt: skip


def test_rank_seeds_keep_rank_0_and_differ_elsewhere():
    assert loop.rank_seed(7, 0) == 7
    assert len({loop.rank_seed(7, r) for r in range(8)}) == 8


@pytest.mark.skipif(torch.cuda.is_available(), reason="this machine has CUDA")
def test_cuda_request_without_cuda_is_a_one_line_config_error(capsys):
    with pytest.raises(ConfigError, match="--device cuda: .* use --device cpu"):
        loop.resolve_device("cuda")
    assert loop.resolve_device("auto") == torch.device("cpu")
    for argv in (["train", "reg", "--device", "cuda"], ["eval", "--device", "cuda"]):
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "--device cuda" in err[0] and "--device cpu" in err[0], err
