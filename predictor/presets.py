"""The presets: one name fixes the map grid, the dataset and the architecture of every network.

``small`` (64 x 64 cells for 15 x 15 m, 10,000 samples; the networks trained on this CPU and
shipped in ``assets/weights``) and ``paper`` (224 x 224 cells, 75,000 samples; the paper's
networks, for GPU users). `get_preset` is the only lookup: the dataset generator, the
training command and the learned predictors all read the grid (``cells``, ``world_size``,
``resolution``) and the configs from here. Importing this module does not import torch.

Weights files are ``<stem>_<preset>.safetensors``; `Preset.weights_config` returns the
architecture a preset expects for each stem, which training writes into the sidecar and
loading checks (`expected_config`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, Literal

from predictor.data.presets import DataPreset
from predictor.models import (
    AEMConfig,
    CNConfig,
    EncoderConfig,
    MapNetConfig,
    MPNConfig,
    RegConfig,
    config_dict,
)
from testbed.core.config import ConfigError

PresetName = Literal["small", "paper"]
"""The names of the built-in presets: the choices of every ``--preset`` flag (the keys of
`PRESETS`; a test keeps the two equal)."""

# Weights stems -> the `fourcnet train` arguments that make them (the fix a load error names).
WEIGHTS: dict[str, str] = {
    "traj_encoder": "cmtp",
    "unet_reg": "reg",
    "obstacle_head": "obstacle",
    "map_net": "map",
    "map_net_ft": "map --finetune",
    "mpn": "mpn --variant 4cnet",
    "mpn_paper": "mpn --variant paper",
    "cn": "cn",
    "aem": "aem",
    "taem": "taem",
}

TRAJ_ENCODER = "traj_encoder"
"""Weights stem of the CMTP trajectory encoder every trajectory-conditioned network reads."""


# Config fields the ablation flags of `fourcnet train` vary (--channels, --cond, --cn-depth):
# weights may differ from the preset there (Table III / IV runs); everywhere else they must not.
ABLATION_FIELDS: dict[str, tuple[str, ...]] = {
    "mpn": ("channels", "attn_levels", "cond"),
    "mpn_paper": ("channels", "attn_levels", "cond"),
    "cn": ("depth",),
}


@dataclass(frozen=True)
class Preset:
    """One preset: its dataset (D_MT, which fixes the grid) and every network's architecture."""

    name: str
    """Preset name: the ``--preset`` choice, the suffix of its weights files."""
    data: DataPreset
    """What its map-trajectory dataset holds; its ``cells`` x ``cells`` grid covering
    ``world_size`` metres is the grid every network of the preset works on."""
    encoder: EncoderConfig
    """The CMTP encoders (the trajectory encoder is kept for inference)."""
    mpn: MPNConfig
    """The map prediction network (prior/residual set per variant by `weights_config`)."""
    reg: RegConfig
    """unet-reg, and the obstacle head (the same U-Net)."""
    cn: CNConfig
    """The confidence network."""
    aem: AEMConfig
    """AEM and T-AEM (trajectory set per stem by `weights_config`)."""

    def __post_init__(self) -> None:
        if self.data.name != self.name:
            raise ConfigError(
                f"Preset {self.name!r}: its data preset is named {self.data.name!r}; give both "
                "the same name (it is written into the dataset manifest)"
            )
        if self.aem.window > self.cells:
            raise ConfigError(
                f"Preset {self.name!r}: aem.window = {self.aem.window} exceeds the "
                f"{self.cells}-cell map; make it at most {self.cells}"
            )

    @property
    def cells(self) -> int:
        """Return the map edge in cells (a model window is cells x cells)."""
        return self.data.cells

    @property
    def world_size(self) -> float:
        """Return the map edge in metres one model window covers."""
        return self.data.world_size

    @property
    def resolution(self) -> float:
        """Return the cell edge in metres of the model grid."""
        return self.data.resolution

    def weights_config(self, stem: str) -> Any:
        """Return the architecture config that weights ``stem`` of this preset are built with.

        Raise ConfigError naming the known stems.
        """
        configs = {
            "traj_encoder": self.encoder,
            "unet_reg": self.reg,
            "obstacle_head": self.reg,  # unet-reg's U-Net, fine-tuned with BCE + Dice
            "map_net": MapNetConfig(**dataclasses.asdict(self.reg)),  # map + obstacle logits
            "map_net_ft": MapNetConfig(**dataclasses.asdict(self.reg)),  # 4cnet's (fine-tuned)
            "mpn": dataclasses.replace(self.mpn, prior=True, residual=True),
            "mpn_paper": dataclasses.replace(self.mpn, prior=False, residual=False),
            "cn": self.cn,
            "aem": dataclasses.replace(self.aem, trajectory=False),
            "taem": dataclasses.replace(self.aem, trajectory=True),
        }
        if stem not in configs:
            raise ConfigError(f"unknown weights {stem!r}; choose one of {', '.join(configs)}")
        return configs[stem]

    def expected_config(self, stem: str, trained: dict[str, Any] | None = None) -> Any:
        """Return the config weights ``stem`` must have been trained with, as a config object.

        ``trained`` (a sidecar's config table) supplies only the ablation fields of ``stem``
        (`ABLATION_FIELDS`); every other field is the preset's.
        """
        cfg = self.weights_config(stem)
        names = {f.name for f in dataclasses.fields(cfg)}
        keep = {
            k: tuple(v) if isinstance(v, list) else v
            for k, v in (trained or {}).items()
            if k in ABLATION_FIELDS.get(stem, ()) and k in names
        }
        return dataclasses.replace(cfg, **keep)

    def config_mismatch(self, stem: str, trained: dict[str, Any]) -> tuple[str, Any, Any] | None:
        """Return ``(key, trained value, expected value)`` of the first field where the
        sidecar config ``trained`` differs from what this preset expects, or None."""
        want = config_dict(self.expected_config(stem, trained))
        for key in sorted(set(want) | set(trained)):
            if key not in want:
                return key, trained[key], "(no such field)"
            if trained.get(key, "(missing)") != want[key]:
                return key, trained.get(key, "(missing)"), want[key]
        return None


PRESETS: dict[str, Preset] = {
    "small": Preset(
        name="small",
        data=DataPreset(
            name="small", cells=64, count=10_000, lidar_rays=90, shard_size=400, samples_per_map=8
        ),
        encoder=EncoderConfig(stem_stride=2),
        mpn=MPNConfig(),
        reg=RegConfig(),
        # CN depth 2, not the paper's 6: at equal CPU time it had the lower CN MSE and the
        # better error ranking (docs/training.md, CN depth study).
        cn=CNConfig(depth=2),
        aem=AEMConfig(),
    ),
    "paper": Preset(
        name="paper",
        data=DataPreset(
            name="paper",
            cells=224,
            count=75_000,
            lidar_rays=180,
            shard_size=1000,
            samples_per_map=4,
        ),
        encoder=EncoderConfig(depth=50, width=64, embed_dim=512, stem_stride=4),
        mpn=MPNConfig(channels=(128, 128, 256, 256, 512), norm="batch"),
        reg=RegConfig(channels=(128, 128, 256, 256, 512), norm="batch"),
        cn=CNConfig(depth=6, width=64, latent=64),
        aem=AEMConfig(window=80, width=64),
    ),
}
DEFAULT_PRESET: PresetName = "small"


def get_preset(name: str) -> Preset:
    """Return the preset called ``name``; raise ConfigError naming the choices."""
    if name not in PRESETS:
        raise ConfigError(f"unknown preset {name!r}; choose one of {', '.join(PRESETS)}")
    return PRESETS[name]
