import numpy as np
import pytest
from scipy import ndimage

from testbed.app.trial import Trial
from testbed.app.worlds import load_world, trial_config, world_names
from testbed.core.config import ConfigError
from testbed.world.starts import LAYOUTS, start_poses
from testbed.world.terrain import generate_terrain

GARDENS = ("garden", "dense-garden", "hilly-garden", "garden-rooms")


def test_presets_are_listed_and_documented():
    assert set(GARDENS) | {"sparse"} <= set(world_names())
    for name in GARDENS:
        data = load_world(name)
        fraction = data["terrain"]["obstacles"]["fraction"]
        assert 0.2 <= fraction <= 0.3
    with pytest.raises(ConfigError, match="no preset"):
        trial_config({"world": "jungle"})


@pytest.mark.parametrize("world", world_names())
def test_each_preset_builds_and_a_short_trial_runs(tmp_path, world):
    cfg = trial_config(
        {
            "world": world,
            "terrain": {"size": [8.0, 8.0]},
            "predictor": "npe",
            "robots": 2,
            "max_time": 2.0,
            "record": False,
        }
    )
    trial = Trial(cfg, out_root=tmp_path)
    share = trial.terrain.grid.obstacles.mean()
    assert share == pytest.approx(cfg.terrain.obstacles.fraction, abs=0.03)
    s = trial.run()  # raises PhysicsDivergence on any MuJoCo warning
    assert 2.0 <= s["sim_time"] <= 2.5  # max_time plus the settle time
    assert s["team_coverage"] > 0
    assert f"__{world}-8x8__" in cfg.trial_id


@pytest.mark.parametrize(
    ("world", "size"), [("garden", 15.0), ("dense-garden", 30.0), ("garden-rooms", 15.0)]
)
def test_start_layouts_work_and_share_one_free_component(world, size):
    cfg = trial_config({"world": world, "terrain": {"size": [size, size]}})
    g = generate_terrain(cfg.terrain, 1).grid
    r = 3  # planner robot_radius 0.3 m in 0.1 m cells
    d = np.arange(-r, r + 1)
    free = ~ndimage.binary_dilation(g.obstacles, structure=d[:, None] ** 2 + d**2 <= r * r)
    labels, _ = ndimage.label(free, structure=np.ones((3, 3)))
    for layout in LAYOUTS:
        poses = start_poses(g, 3, layout, np.random.default_rng(0))
        cells = g.world_to_cell(np.array([p[:2] for p in poses]))
        comps = {int(labels[rr, cc]) for rr, cc in cells}
        assert len(poses) == 3 and len(comps) == 1 and 0 not in comps
