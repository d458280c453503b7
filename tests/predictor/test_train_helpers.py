"""Training helpers: the map network's flags and stems, CMTP's augmentation, early stopping
and overlap retrieval, and the near band of ``--near-weight``."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.presets import get_preset


def test_map_training_flags_and_stems():
    # Asserts: cmtp writes traj_encoder, map writes map_net or, with --finetune, map_net_ft
    # (map_net's architecture: 4cnet loads it); the map network's flags are refused on other
    # networks with a message naming the flag, and out-of-range values naming the rule.
    from predictor.train.cli import TrainArgs, check_flags
    from predictor.train.specs import SPECS
    from testbed.core.config import ConfigError

    assert SPECS["cmtp"].stem(TrainArgs("cmtp")) == "traj_encoder"
    assert SPECS["map"].stem(TrainArgs("map")) == "map_net"
    assert SPECS["map"].stem(TrainArgs("map", finetune=True)) == "map_net_ft"
    with pytest.raises(ConfigError, match="--finetune applies to map, not reg"):
        check_flags(TrainArgs("reg", finetune=True), SPECS["reg"])
    # --finetune-from needs --finetune; --edge-weight is the map network's, finite, >= 0.
    with pytest.raises(ConfigError, match="--finetune-from applies with --finetune"):
        check_flags(TrainArgs("map", finetune_from="map_net_ft"), SPECS["map"])
    with pytest.raises(ConfigError, match="--edge-weight applies to map, not reg"):
        check_flags(TrainArgs("reg", edge_weight=0.1), SPECS["reg"])
    for bad in (-0.1, float("nan")):
        with pytest.raises(ConfigError, match="--edge-weight = .*finite value >= 0"):
            check_flags(TrainArgs("map", edge_weight=bad), SPECS["map"])
    check_flags(TrainArgs("map", finetune=True, finetune_from="map_net_ft", edge_weight=0.1),
                SPECS["map"])
    with pytest.raises(ConfigError, match="--near-weight applies to map, not cn"):
        check_flags(TrainArgs("cn", near_weight=1.0), SPECS["cn"])
    for bad in (-1.0, float("inf")):
        with pytest.raises(ConfigError, match="--near-weight = .*finite value >= 0"):
            check_flags(TrainArgs("map", near_weight=bad), SPECS["map"])
    p = get_preset("small")
    assert p.weights_config("map_net_ft") == p.weights_config("map_net")


def test_cmtp_dihedral_augmentation_moves_map_and_trajectory_together():
    # Asserts: each of the eight symmetries turns a map and its trajectory alike (a driven
    # cell lands on the same map value), k = 0 is the identity, rotations by 90 degrees and
    # mirrors give the expected arrays, and the inputs are not modified.
    from predictor.train.cmtp import dihedral

    g = torch.Generator().manual_seed(0)
    maps = torch.rand(8, 1, 6, 6, generator=g)
    traj = (torch.rand(8, 1, 6, 6, generator=g) > 0.7).float()
    before = maps.clone()
    a, b = dihedral(maps, traj, np.arange(8))
    assert torch.equal(maps, before)
    torch.testing.assert_close(a[0], maps[0])
    torch.testing.assert_close(a[1], torch.rot90(maps[1], 1, dims=(-2, -1)))
    torch.testing.assert_close(a[5], torch.rot90(maps[5].flip(-1), 1, dims=(-2, -1)))
    for i in range(8):
        torch.testing.assert_close((a[i] * b[i]).sum(), (maps[i] * traj[i]).sum())


def test_cmtp_early_stopping_picks_the_best_validation():
    # Asserts: the best score is the largest summed top-5 retrieval of the logged rows (loss
    # rows are ignored); the selected step is that row's unless the final encoders score at
    # least as well.
    from predictor.train.cmtp import best_score, selected_step

    hist = [
        {"step": 100, "loss": 3.0},
        {"step": 500, "val_traj_to_map_top5": 0.2, "val_map_to_traj_top5": 0.3},
        {"step": 1000, "val_traj_to_map_top5": 0.4, "val_map_to_traj_top5": 0.35},
        {"step": 1500, "val_traj_to_map_top5": 0.3, "val_map_to_traj_top5": 0.3},
    ]
    assert best_score(hist) == pytest.approx(0.75)
    assert best_score([]) == -1.0
    worse = {"traj_to_map_top5": 0.3, "map_to_traj_top5": 0.3}
    better = {"traj_to_map_top5": 0.5, "map_to_traj_top5": 0.4}
    assert selected_step(hist, worse, 1700) == 1000
    assert selected_step(hist, better, 1700) == 1700


def test_overlap_matcher_retrieves_the_map_a_trajectory_avoids():
    # Asserts: three maps, each with a wall in a different column, and trajectories that run
    # down a column clear on their own map but walled on the others: every trajectory
    # retrieves its own map top-1; a trajectory clear on every map ties and, ties counting
    # against it, is not top-1 (top-5 of three maps is certain).
    from predictor.train.data import ArrayData
    from predictor.train.retrieval_report import overlap_retrieval

    s = 8
    truth = np.zeros((4, s, s), np.uint8)
    traj = np.zeros((4, 1, s, s), bool)
    for i, col in enumerate((1, 3, 5)):
        truth[i, :, col] = 255
        for j in range(3):
            if j != i:
                traj[j, 0, :, col] = True  # trajectory j drives through i's wall column
    truth[3] = truth[0]
    data = ArrayData(truth, np.zeros((4, s, s), bool), traj, np.array([2, 2, 2, 2]),
                     map_id=np.array([0, 1, 2, 0]))
    r = overlap_retrieval(data)
    assert r["maps"] == 3 and r["traj_to_map_top1"] == 1.0 and r["chance_top1"] == 1 / 3
    traj[:] = False
    traj[:, 0, :, 7] = True
    r = overlap_retrieval(ArrayData(truth, np.zeros((4, s, s), bool), traj,
                                    np.array([2, 2, 2, 2]), map_id=np.array([0, 1, 2, 0])))
    assert r["traj_to_map_top1"] == 0.0 and r["traj_to_map_top5"] == 1.0


def test_near_band_is_the_unobserved_disc_around_observed_cells():
    import torch

    from predictor.train.regression import near_band

    mask = torch.zeros(1, 1, 9, 9)
    mask[0, 0, 4, 4] = 1.0
    band = near_band(mask, 2.0)[0, 0]
    assert band[4, 4] == 0  # observed cells are not in it
    assert band[4, 6] == 1 and band[2, 4] == 1  # 2 cells away, on the axes
    assert band[6, 6] == 0  # 2.83 cells away: outside the disc
    assert band[5, 5] == 1
    assert int(band.sum()) == 12  # the 13 cells of a radius-2 disc, less the centre
    assert not near_band(mask, 0.5).any()


def test_near_band_trains_the_region_eval_scores():
    """`--near-weight`'s band (torch, on the training device) and `fourcnet eval`'s near
    region (numpy) are two implementations of one definition: they must agree."""
    import torch

    from predictor import metrics
    from predictor.train.regression import near_band

    rng = np.random.default_rng(0)
    observed = rng.random((3, 24, 24)) < 0.05
    for radius in (1.0, 2.5, 8.53):
        band = near_band(torch.from_numpy(observed[:, None].astype(np.float32)), radius)
        np.testing.assert_array_equal(
            band[:, 0].numpy().astype(bool), metrics.near_region(observed, radius)
        )
