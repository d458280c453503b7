"""4cnet-traj's conditioning (issue 10, item 1): a spatial CMTP embedding and position-aware
cross-attention.

The pooled CMTP embedding (the paper's: ResNet, global mean, two FC layers) has to squeeze
where a robot drove into one vector, and the U-Net's cross-attention had no way to know which
token lies where. `SpatialEncoderConfig` keeps the layout in the embedding and
`MapNetTrajConfig` gives queries and keys position encodings. These tests check what a user
of 4cnet-traj relies on: the embedding's size and norm, that it moves with the trajectory,
that the position-aware attention is local (a trajectory in one corner changes that corner
more than the far one), the warm start from map_net, and the training CLI's flags.
"""

from __future__ import annotations

import numpy as np
import pytest
import torch

from predictor.models import MapNetConfig, MapNetTrajConfig, SpatialEncoderConfig
from predictor.nn.unet import CrossAttention, position_encoding
from predictor.presets import get_preset, traj_encoder_of
from predictor.train.regression import map_net_traj_init
from tests.predictor.test_conditioning import _he, _off_trajectories


def test_position_encoding_gives_one_code_per_place_at_any_resolution():
    # Asserts: shape [h*w, 4F]; the centre of the 2 x 2 grid's top-left cell (0.25, 0.25)
    # has the code of the 4 x 4 grid at the same place (no cell centre coincides, so compare
    # against the formula); distinct cells get distinct codes.
    pe = position_encoding(4, 4, 3)
    assert pe.shape == (16, 12)
    f = np.pi * 2.0 ** np.arange(3)
    want = np.concatenate([np.sin(0.25 * f), np.cos(0.25 * f)] * 2)
    np.testing.assert_allclose(position_encoding(2, 2, 3)[0].numpy(), want, atol=1e-6)
    assert torch.cdist(pe, pe).add(torch.eye(16) * 10).min() > 1e-3


def test_spatial_encoder_embedding_keeps_the_layout_and_follows_the_trajectory():
    # Asserts: the embedding has spatial_dim x (h*w) entries and unit norm; two trajectories
    # (a row, a column) get embeddings with cosine similarity well below 1; the same image
    # twice gives the same embedding; the tokens are the trunk's feature map.
    cfg = SpatialEncoderConfig(depth=10, width=8, stem_stride=2, spatial_dim=4)
    enc = _he(cfg.build(1), 0)
    row = torch.zeros(1, 1, 64, 64)
    row[0, 0, 40, 4:60] = 1
    col = torch.zeros(1, 1, 64, 64)
    col[0, 0, 4:60, 44] = 1
    with torch.no_grad():
        za, ta = enc(row)
        zb, _ = enc(col)
        za2, _ = enc(row)
    # 64 cells, stem stride 2, three stride-2 stages: a 4 x 4 feature map.
    assert za.shape == (1, 4 * 16) and ta.shape == (1, 16, enc.token_dim)
    assert float(za.norm()) == pytest.approx(1.0, abs=1e-5)
    assert float((za * zb).sum()) < 0.99
    assert torch.equal(za, za2)


def test_position_aware_attention_is_local():
    # Asserts: with position encodings (and the query/key position projections made strong)
    # a token grid that differs only in its top-left token changes the attention output in
    # the top-left quarter of the map more than in the bottom-right quarter; without them,
    # attention cannot tell where a token lies and the change is the same everywhere
    # (queries all see the same keys), up to the map features' own variation.
    torch.manual_seed(0)
    c, side = 16, 4
    att = CrossAttention(c, 8, heads=1, pos_frequencies=2)
    with torch.no_grad():
        torch.nn.init.normal_(att.out.weight, std=0.3)
        att.q.weight.zero_()
        att.q.bias.zero_()
        # Position dominates the scores: queries and keys are their position codes, scaled.
        w = torch.randn(c, 8) * 6.0
        att.q_pos.weight.copy_(w)
        att.k_pos.weight.copy_(w)
        att.q_pos.bias.zero_()
        att.k_pos.bias.zero_()
    x = torch.zeros(1, c, 16, 16)
    t1 = torch.zeros(1, side * side, 8)
    t2 = t1.clone()
    t2[0, 0] = 5.0  # the top-left token only
    with torch.no_grad():
        d = (att(x, t1) - att(x, t2)).abs().sum(1)[0]
    assert float(d[:8, :8].mean()) > 3 * float(d[8:, 8:].mean())
    with pytest.raises(ValueError, match="square token grid"):
        att(x, torch.zeros(1, 12, 8))


def test_map_net_traj_starts_as_map_net_without_its_attention():
    # Asserts: after the warm start every map_net weight outside the cross-attention is
    # copied; the attention modules keep their fresh init, with their output convs at zero,
    # so the new network's output equals map_net's with map_net's attention outputs zeroed.
    torch.manual_seed(0)
    base = MapNetConfig(channels=(8, 8, 16), attn_levels=(1,)).build(12)
    for m in base.modules():
        if isinstance(m, CrossAttention):
            torch.nn.init.normal_(m.out.weight, std=0.1)
    new = MapNetTrajConfig(channels=(8, 8, 16), attn_levels=(1,)).build(12)
    map_net_traj_init(new, base)
    for k, v in base.state_dict().items():
        if not k.startswith(("attn_down.", "attn_up.")):
            assert torch.equal(new.state_dict()[k], v), k
    for m in base.modules():
        if isinstance(m, CrossAttention):
            torch.nn.init.zeros_(m.out.weight)
            torch.nn.init.zeros_(m.out.bias)
    x = torch.rand(2, 2, 16, 16)
    tokens = torch.rand(2, 4, 12)
    with torch.no_grad():
        torch.testing.assert_close(new(x, None, tokens), base(x, None, tokens))


def test_presets_pair_map_net_traj_with_the_spatial_encoder():
    # Asserts: the stems, their configs and the encoder each stem attends to.
    p = get_preset("small")
    assert traj_encoder_of("map_net_traj") == "traj_encoder_spatial"
    assert traj_encoder_of("map_net") == "traj_encoder"
    assert isinstance(p.weights_config("traj_encoder_spatial"), SpatialEncoderConfig)
    cfg = p.weights_config("map_net_traj")
    assert isinstance(cfg, MapNetTrajConfig) and cfg.pos_frequencies == 4
    assert p.weights_config("traj_encoder_spatial").depth == p.encoder.depth


def test_train_encoder_flag_applies_to_cmtp_and_map_only(tmp_path):
    # Asserts: --encoder on another network is refused with a message naming the flag and
    # the networks it applies to; the stems of cmtp and map follow it.
    from predictor.train.cli import TrainArgs, check_flags
    from predictor.train.specs import SPECS
    from testbed.core.config import ConfigError

    args = TrainArgs("reg", encoder="spatial")
    with pytest.raises(ConfigError, match="--encoder applies to cmtp and map, not reg"):
        check_flags(args, SPECS["reg"])
    assert SPECS["cmtp"].stem(TrainArgs("cmtp", encoder="spatial")) == "traj_encoder_spatial"
    assert SPECS["cmtp"].stem(TrainArgs("cmtp")) == "traj_encoder"
    assert SPECS["map"].stem(TrainArgs("map", encoder="spatial")) == "map_net_traj"
    assert SPECS["map"].stem(TrainArgs("map")) == "map_net"
    # --finetune: map only, and map_net_ft has map_net's architecture (4cnet-ft loads it).
    assert SPECS["map"].stem(TrainArgs("map", finetune=True)) == "map_net_ft"
    with pytest.raises(ConfigError, match="--finetune applies to map, not reg"):
        check_flags(TrainArgs("reg", finetune=True), SPECS["reg"])
    with pytest.raises(ConfigError, match="drop --encoder spatial"):
        check_flags(TrainArgs("map", finetune=True, encoder="spatial"), SPECS["map"])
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
    from predictor.presets import get_preset

    p = get_preset("small")
    assert p.weights_config("map_net_ft") == p.weights_config("map_net")


def _traj_predictor(blind: bool) -> object:
    from predictor import learned

    torch.manual_seed(0)
    enc = _he(SpatialEncoderConfig(depth=10, width=8, stem_stride=2, spatial_dim=4).build(1), 0)
    net = MapNetTrajConfig(channels=(8, 8, 16, 16), attn_levels=(1, 2)).build(enc.token_dim)
    gen = torch.Generator().manual_seed(5)
    for m in net.modules():  # wake the zero-initialised output convs
        if isinstance(m, CrossAttention) or m is net:
            torch.nn.init.normal_(m.out.weight, std=0.3, generator=gen)
    net.eval()
    nets = {"traj_encoder_spatial": (enc, {}), "map_net_traj": (net, {"threshold": 0.6})}
    return learned.FourCNet(
        "4cnet-traj", seed=0, use_cn=False, use_mpn=False, map_net=True,
        map_stem="map_net_traj", given=nets, blind_encoder=blind,
    )


def test_4cnet_traj_map_follows_the_trajectory_and_the_blind_ablation_does_not():
    # Asserts, through the FourCNet predictor: 4cnet-traj's map differs between a row and a
    # column trajectory by >= 0.01 on unobserved cells neither trajectory drove; with the
    # encoder blinded (the 4cnet-traj-noenc ablation) those cells are identical (cells next
    # to a driven one stay free in both: they are left out); observed
    # cells come back unchanged.
    rng = np.random.default_rng(0)
    obs = rng.uniform(0, 0.6, (1, 64, 64)).astype(np.float32)
    mask = np.zeros((1, 64, 64), bool)
    mask[:, :, :24] = True
    obs[~mask] = 0
    row = np.zeros((1, 64, 64), np.float32)
    row[0, 40, 4:60] = 1
    col = np.zeros((1, 64, 64), np.float32)
    col[0, 4:60, 44] = 1
    # Cells off both trajectories and their 3 x 3 neighbourhoods (driven cells stay free).
    off = _off_trajectories({"a": row, "b": col, "mask": mask})
    for blind in (False, True):
        p = _traj_predictor(blind)
        a = p.predict(obs, mask, row).image[0]
        b = p.predict(obs, mask, col).image[0]
        np.testing.assert_array_equal(a[mask[0]], obs[0][mask[0]])
        change = float(np.abs(a - b)[off].max())
        if blind:
            assert change == 0.0
        else:
            assert change >= 0.01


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
