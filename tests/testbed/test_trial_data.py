"""`fourcnet data from-trials`: datasets of what robots hold at planning cycles."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from predictor.data.store import MapDataset
from testbed.app.trial_data import FromTrialsArgs, from_trials, heights_groups, resample_truth
from testbed.core.config import ConfigError

STUDY = """
[study]
name = "in-loop"
[base]
robots = 2
max_time = {max_time}
plan_period = 1.0
size = "{size}"
record = false
[grid]
predictor = ["npe"]
seed = [0, 1, 2]
budget = ["low"]
"""


def _study(tmp_path: Path, size: str = "15x15", max_time: float = 8.0) -> Path:
    p = tmp_path / "study.toml"
    p.write_text(STUDY.format(size=size, max_time=max_time))
    return p


def test_samples_are_robots_maps_on_the_preset_grid_split_by_trial(tmp_path):
    out = tmp_path / "data"
    args = FromTrialsArgs(study=_study(tmp_path), out=out, every=2, test_every=3, progress=False)
    m = from_trials(args)
    # 8 s at one planning cycle per second, every 2nd cycle: cycles 1, 3, 5, 7 x 2 robots
    assert m["counts"]["maps"] == 3 and m["counts"]["test_maps"] == 1
    # held out by terrain: three seeds are three terrains; the third and its trial are held out
    assert m["split"]["terrains"] == 3 and m["split"]["held_out_terrains"] == [2]
    assert m["split"]["test_maps"] == [2]
    train, test = MapDataset(out, "train"), MapDataset(out, "heldout")
    assert len(train) + len(test) == m["counts"]["total"] > 0
    assert len(test) == m["counts"]["test"] > 0
    im = train.images(np.arange(len(train)), csp=1.0)
    assert im["truth_image"].shape[1:] == (64, 64)
    cov = im["mask"].reshape(len(train), -1).mean(1)
    # a robot's own map early in a trial: a few percent of the world, never all of it
    assert 0.0 < cov.min() and cov.max() < 0.5
    # samples go cycle by cycle, robot by robot: robot 0's map grows along the trial
    assert cov[0] < cov[2] < cov[4]
    # obstacles in the truth are exactly 1.0, terrain stays in the 0.6 range
    t = im["truth_image"]
    assert set(np.unique(t[t > 0.6 + 1e-6])) <= {1.0}
    with pytest.raises(ValueError, match="no trajectory image at CSP 0.5"):
        train.images([0], csp=0.5)


def test_a_rerun_keeps_every_intact_shard_and_remakes_a_damaged_one(tmp_path):
    out = tmp_path / "data"
    args = FromTrialsArgs(
        study=_study(tmp_path, max_time=4.0), out=out, every=2, test_every=3, progress=False
    )
    first = from_trials(args)
    stamp = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("shard-*/truth.npy")}
    (out / "shard-00001" / "truth.npy").write_bytes(b"damaged")
    second = from_trials(args)
    assert second["shards"] == first["shards"]  # the same samples, the same hashes
    after = {p.parent.name: p.stat().st_mtime_ns for p in out.glob("shard-*/truth.npy")}
    assert after["shard-00000"] == stamp["shard-00000"]
    assert after["shard-00002"] == stamp["shard-00002"]
    assert after["shard-00001"] != stamp["shard-00001"]
    MapDataset(out, "all")  # every shard's hash checks against the new manifest


def test_worlds_smaller_than_the_window_are_refused_by_name(tmp_path):
    with pytest.raises(ConfigError, match=r"6 x 6 m, smaller than the 15 m window"):
        from_trials(FromTrialsArgs(study=_study(tmp_path, size="6x6"), out=tmp_path / "d",
                                   progress=False))


def test_held_out_groups_share_heights_not_worlds():
    from testbed.app.worlds import trial_config
    from testbed.core.config import to_dict

    cfgs = [
        to_dict(trial_config({"world": w, "seed": s}))
        for w, s in [("garden", 0), ("dense-garden", 0), ("garden", 1), ("sparse", 0)]
    ]
    # garden and dense-garden differ only in their obstacles: one seed, one heights group.
    assert heights_groups(cfgs) == [0, 0, 1, 2]


def test_resample_truth_keeps_obstacles_solid_and_terrain_in_range():
    img = np.full((150, 150), 0.3, np.float32)
    img[40:80, 40:80] = 1.0
    out = resample_truth(img, 64)
    assert out.shape == (64, 64)
    ground = out[out < 1.0]
    np.testing.assert_allclose(ground, 0.3, atol=1e-5)  # no obstacle height bleeds in
    assert abs((out == 1.0).mean() - (img == 1.0).mean()) < 0.01
