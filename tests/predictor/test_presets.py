"""One preset system: the grid, the dataset and every network's config, and the load-time
check of a weights sidecar's config against what the preset expects."""

from __future__ import annotations

import json
from typing import get_args

import pytest
import torch

from predictor.learned import load_network, weights_path
from predictor.losses import LOSSES
from predictor.models import CNConfig, config_dict
from predictor.presets import PRESETS, PresetName, get_preset
from predictor.train.specs import SPECS, LossName, NetName
from predictor.weights import WEIGHTS_DIR, WeightsError, save_weights
from testbed.core.config import ConfigError

SHIPPED = (
    "traj_encoder",
    "unet_reg",
    "obstacle_head",
    "map_net_ft",
    "mpn",
    "mpn_paper",
    "cn",
    "aem",
    "taem",
)


def test_presets_fix_grid_dataset_and_networks() -> None:
    small, paper = get_preset("small"), get_preset("paper")
    assert (small.cells, small.world_size, small.resolution) == (64, 15.0, 15.0 / 64)
    assert (small.data.count, paper.data.count) == (10_000, 75_000)
    assert paper.cells == 224 and paper.resolution == pytest.approx(15.0 / 224)
    assert small.cn.depth == 2 and small.encoder.stem_stride == 2 and small.aem.window == 24
    assert paper.mpn.channels == (128, 128, 256, 256, 512) and paper.aem.window == 80
    with pytest.raises(ConfigError, match=r"unknown preset 'huge'; choose one of small, paper"):
        get_preset("huge")
    # The flags' choices are the presets, the spec names and the losses.
    assert set(get_args(PresetName)) == set(PRESETS)
    assert set(get_args(NetName)) == set(SPECS)
    assert set(get_args(LossName)) == set(LOSSES)


@pytest.mark.parametrize("stem", SHIPPED)
def test_shipped_sidecars_hold_the_small_presets_configs(stem: str) -> None:
    # The small preset's values are the ones the shipped weights were trained with.
    side = json.loads(weights_path(stem, "small", WEIGHTS_DIR).with_suffix(".json").read_text())
    assert side["preset"] == "small"
    assert side["config"] == config_dict(get_preset("small").weights_config(stem))
    assert get_preset("small").config_mismatch(stem, side["config"]) is None
    # ... and not what the paper preset expects (a file of one preset never loads as another).
    assert get_preset("paper").config_mismatch(stem, side["config"]) is not None


def _write_cn(root, cfg: CNConfig, config: dict | None = None) -> None:
    torch.manual_seed(0)
    save_weights(cfg.build(), root / "cn_small", config or config_dict(cfg), {"preset": "small"})


def test_load_time_config_check_fires_on_a_mismatched_config(tmp_path) -> None:
    _write_cn(tmp_path, CNConfig(depth=2, width=8, latent=16))  # the preset's width is 16
    with pytest.raises(WeightsError) as err:
        load_network("cn", "small", tmp_path)
    msg = str(err.value)
    assert str(tmp_path / "cn_small.json") in msg  # the file
    assert "'width' is 8" in msg and "expects 16" in msg  # the key, both values
    assert "fourcnet train cn --preset small" in msg  # the fix
    # A sidecar with a field the config does not have is refused too, naming it.
    _write_cn(tmp_path, CNConfig(depth=2), {**config_dict(CNConfig(depth=2)), "heads": 4})
    with pytest.raises(WeightsError, match=r"'heads' is 4"):
        load_network("cn", "small", tmp_path)


def test_ablation_fields_may_differ_and_the_network_is_built_from_them(tmp_path) -> None:
    _write_cn(tmp_path, CNConfig(depth=4, width=16, latent=16))  # --cn-depth 4 (Table IV)
    net, rec = load_network("cn", "small", tmp_path)
    assert rec["config"]["depth"] == 4
    assert net(torch.zeros(1, 3, 64, 64)).shape == (1, 1, 64, 64)
    assert sum(p.numel() for p in net.parameters()) > sum(
        p.numel() for p in CNConfig(depth=2).build().parameters()
    )
