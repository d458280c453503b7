"""World generator families of D_MT (`fourcnet data generate --family`): the terrain a
dataset's maps are drawn from, matching the exploration study's world presets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from predictor.data import MapDataset, families
from predictor.data.cli import main
from predictor.data.families import FAMILIES, family_terrain, terrain_config, with_family
from predictor.presets import get_preset
from testbed.app.worlds import trial_config
from testbed.core.config import ConfigError, to_dict


def test_sparse_is_the_preset_and_the_others_are_the_world_presets() -> None:
    small = get_preset("small").data
    assert with_family(small, "sparse") == small  # D_MT of every shipped network
    for name in ("garden", "rocky"):
        fam = with_family(small, name).terrain_config()
        world = trial_config({"world": name}).terrain
        keys = ("roughness", "hills", "hill_radius", "ridges", "z_max")
        assert {k: getattr(fam, k) for k in keys} == {k: getattr(world, k) for k in keys}
        assert to_dict(fam.obstacles) == to_dict(world.obstacles), name
    # The held-out family shares no obstacle kind with the families networks train on.
    trained = {k for f in ("sparse", "garden") for k in FAMILIES[f]["obstacles"].kinds}
    assert not trained & set(FAMILIES["rocky"]["obstacles"].kinds)
    with pytest.raises(ConfigError, match="unknown data family 'jungle'; choose one of sparse"):
        with_family(small, "jungle")


def test_cli_generates_a_family_and_names_a_bad_one(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "rocky8"
    args = ["generate", "--family", "rocky", "--count", "8", "--out", str(out), "--seed", "3"]
    assert main([*args, "--workers", "1", "--no-progress"], "fourcnet data") == 0
    preset = json.loads((out / "manifest.json").read_text())["preset"]
    assert preset["family"] == "rocky" and preset["ridges"] == 0.6
    assert preset["obstacles"]["kinds"] == ["outcrop", "rock"]
    assert main(["info", str(out)], "fourcnet data") == 0
    assert "family rocky" in capsys.readouterr().out
    ds = MapDataset(out, "all")
    truth = np.stack([ds[i]["truth"] for i in range(len(ds))])
    # Obstacles are 255 in the truth image; the family's 15 % of the area, on the 64-cell grid.
    assert 0.10 < (truth == 255).mean() < 0.22
    with pytest.raises(ConfigError, match="--family: unknown data family 'jungle'"):
        main(["generate", "--family", "jungle", "--count", "8", "--out", str(tmp_path / "j")],
             "fourcnet data")
    assert not (tmp_path / "j").exists()


def test_mixed_draws_parameters_per_map_from_its_seed(monkeypatch: pytest.MonkeyPatch) -> None:
    mixed = with_family(get_preset("small").data, "mixed")
    configs = [terrain_config(mixed, seed) for seed in range(12)]
    assert terrain_config(mixed, 5) == configs[5]  # map k is the same world in any dataset
    assert len({c.roughness for c in configs}) == 12  # every map its own parameters
    assert len({c.obstacles.kinds for c in configs}) > 3
    for c in configs:
        lo, hi = families.MIXED["fraction"]
        assert lo <= c.obstacles.fraction <= hi and c.obstacles.kinds[-1] == "bush"
        assert not {"rock", "outcrop"} & set(c.obstacles.kinds)  # rocky stays held out
    assert 0 < sum(c.obstacles.patches > 0 for c in configs) < 12
    # The generated map honours its own draw (placement reaches the drawn fraction).
    grid = family_terrain(mixed, 5).grid
    assert abs(grid.obstacles.mean() - configs[5].obstacles.fraction) < 0.02
    # The manifest says what the maps were drawn from (a fixed family's preset says it all).
    assert families.family_spec("mixed")["kinds"][-1] == "bush"
    assert families.family_spec("garden") is None
    # A fixed family ignores the seed.
    small = get_preset("small").data
    assert terrain_config(small, 1) == terrain_config(small, 2) == small.terrain_config()
    # A density no draw can place is an error naming the family and the seed.
    monkeypatch.setattr(families, "MIXED", {**families.MIXED, "fraction": (0.6, 0.6),
                                            "join": (0.0, 0.0)})
    monkeypatch.setattr(families, "MIXED_TRIES", 2)
    with pytest.raises(ConfigError, match="family 'mixed', terrain seed 3: no parameter draw of 2"):
        family_terrain(mixed, 3)
