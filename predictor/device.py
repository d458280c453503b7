"""Where the networks run: one ``--device`` rule for training, evaluation and trials."""

from __future__ import annotations

import torch

from testbed.core.config import ConfigError


def resolve_device(name: str, local_rank: int = 0, flag: str = "--device") -> torch.device:
    """Return the torch device of ``name`` (auto, cpu, cuda or cuda:N) for the process of
    local rank ``local_rank`` (its own GPU under torchrun; ``cuda:N`` names one); raise
    ConfigError naming ``flag`` and the fix where CUDA is asked for and absent."""
    index = local_rank
    if name.startswith("cuda:"):
        try:
            index = int(name[5:])
        except ValueError:
            raise ConfigError(f"{flag} {name!r}: choose auto, cpu, cuda or cuda:N") from None
        name = "cuda"
    if name not in ("auto", "cpu", "cuda"):
        raise ConfigError(f"{flag} {name!r}: choose auto, cpu or cuda")
    if name == "cpu":
        return torch.device("cpu")
    if not torch.cuda.is_available():
        if name == "auto":
            return torch.device("cpu")
        build = torch.version.cuda and f"CUDA {torch.version.cuda}" or "a CPU-only build"
        raise ConfigError(
            f"{flag} cuda: torch {torch.__version__} ({build}) sees no CUDA GPU here; "
            "install a CUDA build of torch on a GPU machine (README, GPU installs) or use "
            f"{flag} cpu"
        )
    count = torch.cuda.device_count()
    if index >= count:
        raise ConfigError(
            f"{flag} {name}: local rank {index} has no GPU of its own (this machine has "
            f"{count}); start at most {count} processes per node (torchrun --nproc-per-node)"
        )
    return torch.device("cuda", index)
