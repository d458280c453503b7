"""End to end on a tiny dataset: fourcnet eval / build-db / train, checkpoints and NaN stop."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from predictor.data import DataPreset, generate
from predictor.learned import RegressionPredictor
from predictor.train.cli import main as train_main
from predictor.train.loop import TrainConfig, Trainer, TrainingDiverged
from predictor.weights import WEIGHTS_DIR
from testbed.app.cli import main

TINY = DataPreset(name="tiny", cells=32, world_size=7.5, count=24, shard_size=8, samples_per_map=2)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("evaldata") / "tiny"
    generate(out, TINY, seed=5, workers=1, progress=False)
    return out


def test_eval_writes_table_csv_stats_and_figure(data, tmp_path, capsys):
    db = tmp_path / "db.npz"
    assert main(["build-db", "--data", str(data), "--out", str(db)]) == 0
    out = tmp_path / "eval"
    code = main(
        [
            "eval",
            "--methods",
            "npe,inpaint,unet-reg",
            "--data",
            str(data),
            "--split",
            "all",
            "--reference",
            "inpaint",
            "--out",
            str(out),
            "--no-progress",
            "--figure-samples",
            "3",
        ]
    )
    assert code == 0
    table = (out / "table.md").read_text()
    for m in ("npe", "inpaint", "unet-reg"):
        assert f"| {m} |" in table
    assert "CSP 25%" in table and "CSP 100%" in table and "Wilcoxon" in table
    # Three blocks: unobserved cells, those within 2 m of observed ones (near), the map.
    assert "over the unobserved region" in table and "over the near region" in table
    assert table.index("near region") < table.index("over the map region")
    rows = list(csv.DictReader(open(out / "samples.csv")))
    n_single = sum(1 for r in rows if r["condition"] == "1 robot") // 3
    n_multi = sum(1 for r in rows if r["condition"].endswith("CSP 25%")) // 3
    assert n_single + n_multi == 24
    assert len(rows) == 3 * (n_single + 3 * n_multi)
    vals = {
        r["method"]: float(r["mse_unobserved"])
        for r in rows
        if r["sample"] == rows[0]["sample"] and r["condition"] == rows[0]["condition"]
    }
    assert all(v >= 0 for v in vals.values())
    assert {"oiou_near", "mse_near", "fsim_near"} <= set(rows[0])
    stats = json.loads((out / "stats.json").read_text())
    assert stats["friedman"] and stats["reference"] == "inpaint"
    assert (out / "figure.png").stat().st_size > 1000


def test_train_cmtp_then_reg_writes_loadable_weights_and_resumes(data, tmp_path, monkeypatch):
    from predictor import weights

    w = tmp_path / "weights"
    common = ["--data", str(data), "--weights-dir", str(w), "--batch", "4", "--no-bf16"]
    common.append("--promote")  # the results go into w (without it they stay in the run folder)
    assert main(["train", "cmtp", "--steps", "2", "--run-dir", str(tmp_path / "c"), *common]) == 0
    side = json.loads((w / "traj_encoder_small.json").read_text())
    assert side["steps"] == 2 and "traj_to_map_top1" in side["held_out"]
    saves, save = [], weights.save_weights

    def counted(model, path, *rest):
        saves.append(path)
        return save(model, path, *rest)

    monkeypatch.setattr(weights, "save_weights", counted)
    assert main(["train", "reg", "--steps", "2", "--run-dir", str(tmp_path / "r"), *common]) == 0
    assert saves == [tmp_path / "r" / "weights" / "unet_reg_small"]  # calibrated, saved once
    png = (w / "unet_reg_small_loss.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n" and len(png) > 5000  # matplotlib's curves
    assert png == (tmp_path / "r" / "loss.png").read_bytes()
    side = json.loads((w / "unet_reg_small.json").read_text())
    shipped = json.loads((WEIGHTS_DIR / "unet_reg_small.json").read_text())
    assert set(side) == set(shipped) - {"calibration"}  # the same sidecar keys as ever
    assert 0.4 <= side["threshold"] <= 0.9 and "mse_unobserved" in side["held_out"]
    # Resume: a second run continues from the checkpoint to the larger budget.
    assert (
        main(
            ["train", "reg", "--steps", "3", "--resume", "--run-dir", str(tmp_path / "r"), *common]
        )
        == 0
    )
    assert json.loads((w / "unet_reg_small.json").read_text())["steps"] == 3
    p = RegressionPredictor(resolution=7.5 / 32, root=w)
    obs = np.zeros((2, 32, 32), np.float32)
    mask = np.zeros((2, 32, 32), bool)
    mask[:, :10] = True
    obs[mask] = 0.3
    out = p.predict(obs, mask, np.zeros_like(obs))
    assert out.image.shape == (2, 32, 32) and np.all(out.image[mask] == 0.3)
    assert np.isfinite(out.image).all()
    # The sidecar names the encoder it was trained with; a retrained, promoted encoder
    # makes loading unet-reg beside it fail with the file and the fix, not predict silently.
    enc_sha = json.loads((w / "traj_encoder_small.json").read_text())["sha256"]
    assert side["trained_with"] == {"traj_encoder": enc_sha}
    run = ["train", "cmtp", "--steps", "1", "--seed", "3", "--run-dir", str(tmp_path / "c2")]
    assert main([*run, *common]) == 0
    with pytest.raises(weights.WeightsError, match=r"unet_reg_small.* was trained with "
                       r"traj_encoder_small .*fourcnet train reg"):
        RegressionPredictor(resolution=7.5 / 32, root=w)


def test_nan_loss_stops_training(tmp_path):
    net = torch.nn.Linear(2, 1)
    tr = Trainer("t", {"net": net}, TrainConfig(steps=5), tmp_path)
    with pytest.raises(TrainingDiverged, match="loss is nan at step 0"):
        tr.optimise(net(torch.zeros(1, 2)).sum() * float("nan"))


def test_mpn_ablation_flags_and_recalibration_on_the_validation_maps(data, tmp_path):
    w = tmp_path / "weights"
    common = ["--data", str(data), "--weights-dir", str(w), "--batch", "4", "--no-bf16"]
    common.append("--promote")  # the results go into w (without it they stay in the run folder)
    for net in ("cmtp", "reg"):
        assert main(["train", net, "--steps", "1", "--run-dir", str(tmp_path / net), *common]) == 0
    args = ["train", "mpn", "--steps", "1", "--channels", "16,16,32", "--cond", "concat"]
    assert main([*args, "--run-dir", str(tmp_path / "m"), *common]) == 0
    side = json.loads((w / "mpn_small.json").read_text())
    assert side["config"]["channels"] == [16, 16, 32] and side["config"]["cond"] == "concat"
    assert side["config"]["attn_levels"] == [1]  # the middle level of three
    cal = ["--calibrate-only", "--run-dir", str(tmp_path / "cal")]
    assert main(["train", "mpn", *cal, *common]) == 0
    again = json.loads((w / "mpn_small.json").read_text())
    assert again["calibration"]["split"] == "val" and again["sha256"] == side["sha256"]
    assert 0.4 <= again["threshold"] <= 0.9 and "mse_unobserved" in again["held_out"]
    # The MPN pipeline reads its sampling defaults from the sidecar: 4 one-step samples.
    from predictor.fourcnet import MapNetFourCNet, MPNFourCNet, SeparateHeadFourCNet

    cm = MPNFourCNet(resolution=7.5 / 32, root=w, use_cn=False, obstacle_head=False)
    assert (cm.samples, cm.steps, cm.threshold) == (4, 1, again["threshold"])
    assert cm.prior_net is not None and cm.head is None and not cm.deterministic
    # The obstacle head: trained from unet-reg's weights, calibrated on val, used by 4cnet-cm
    # and 4cnet-sep.
    assert (
        main(["train", "obstacle", "--steps", "2", "--run-dir", str(tmp_path / "o"), *common]) == 0
    )
    head = json.loads((w / "obstacle_head_small.json").read_text())
    assert head["init"] == "unet_reg" and 0.1 <= head["threshold"] <= 0.9
    from predictor.learned import HEAD_MARGIN

    # A map on the model's own grid (64 cells of 0.234 m): no resampling, which would average
    # the decisions of neighbouring cells across the margin.
    obs = np.zeros((2, 64, 64), np.float32)
    mask = np.zeros((2, 64, 64), bool)
    mask[:, :24] = True
    obs[mask] = 0.3
    with_head = MPNFourCNet(resolution=7.5 / 32, root=w, use_cn=False, obstacle_head=True)
    assert with_head.head is not None and with_head.head_threshold == head["threshold"]
    img = with_head.predict(obs, mask, np.zeros_like(obs)).image
    u = img[~mask]
    t = with_head.threshold
    assert np.all((u >= t + HEAD_MARGIN - 1e-6) | (u <= t - HEAD_MARGIN + 1e-6))
    assert np.all(img[mask] == 0.3)
    # The separate-head pipeline: unet-reg's map with the head's decisions.
    sep = SeparateHeadFourCNet(resolution=7.5 / 32, root=w, use_cn=False)
    assert sep.head is not None and sep.deterministic
    img = sep.predict(obs, mask, np.zeros_like(obs)).image
    u, t = img[~mask], sep.threshold
    assert np.all((u >= t + HEAD_MARGIN - 1e-6) | (u <= t - HEAD_MARGIN + 1e-6))
    # The map network: warm-started from unet-reg, two thresholds fitted on val, and then
    # 4cnet's pipeline (one pass gives the map and the obstacle decisions).
    assert main(["train", "map", "--steps", "2", "--run-dir", str(tmp_path / "mn"), *common]) == 0
    side = json.loads((w / "map_net_small.json").read_text())
    assert side["init"] == "unet_reg" and 0.4 <= side["threshold"] <= 0.9
    assert 0.1 <= side["head_threshold"] <= 0.9 and "oiou_unobserved" in side["held_out"]
    one = MapNetFourCNet(resolution=7.5 / 32, root=w, use_cn=False, map_stem="map_net")
    assert one.map_net is not None and one.head is None
    assert one.threshold == side["threshold"] and one.head_threshold == side["head_threshold"]
    img = one.predict(obs, mask, np.zeros_like(obs)).image
    u, t = img[~mask], one.threshold
    assert np.all((u >= t + HEAD_MARGIN - 1e-6) | (u <= t - HEAD_MARGIN + 1e-6))
    assert np.all(img[mask] == 0.3)
    own = MapNetFourCNet(resolution=7.5 / 32, root=w, use_cn=False, map_stem="map_net",
                         obstacle_decisions=False)
    assert not np.array_equal(own.predict(obs, mask, np.zeros_like(obs)).image, img)
    # D_PM of the map network's own map: --map-stem, with the network's threshold.
    pm = tmp_path / "pm-map"
    assert main(["data", "predicted", "--map-stem", "map_net", "--weights-dir", str(w),
                 "--data", str(data), "--out", str(pm), "--no-progress"]) == 0
    made_by = json.loads((pm / "manifest.json").read_text())["predictor"]
    assert made_by["name"] == "map_net" and made_by["threshold"] == side["threshold"]
    # --finetune: map_net_ft starts as a copy of map_net (at a learning rate of 1e-9 it stays
    # one) and trains on --data plus each --mix (here the same set twice, repeated 1 and 2
    # times); 4cnet's pipeline loads it.
    ft = ["train", "map", "--finetune", "--steps", "2", "--lr", "1e-9"]
    ft += ["--mix", str(data), str(data), "--mix-repeat", "1", "2"]
    assert main([*ft, "--run-dir", str(tmp_path / "ft"), *common]) == 0
    side_ft = json.loads((w / "map_net_ft_small.json").read_text())
    assert side_ft["init"] == "map_net" and side_ft["mix"] == [str(data), str(data)]
    assert side_ft["mix_repeat"] == [1, 2] and side_ft["samples"] == 4 * side["samples"]
    from predictor.learned import load_network, load_traj_encoder

    dim = load_traj_encoder("small", w)[0].token_dim
    a = load_network("map_net", "small", w, dim)[0].state_dict()
    b = load_network("map_net_ft", "small", w, dim)[0].state_dict()
    assert a.keys() == b.keys()
    assert max(float((a[k].float() - b[k].float()).abs().max()) for k in a) < 1e-6
    ft_pred = MapNetFourCNet(resolution=7.5 / 32, root=w, use_cn=False)
    assert ft_pred.map_stem == "map_net_ft" and ft_pred.threshold == side_ft["threshold"]
    # --finetune-from map_net_ft continues the fine-tune; --edge-weight adds the Sobel term,
    # logged as its own loss part and named in the sidecar.
    ft2 = ["train", "map", "--finetune", "--finetune-from", "map_net_ft", "--edge-weight", "0.1",
           "--near-weight", "0.5"]
    assert main([*ft2, "--steps", "2", "--run-dir", str(tmp_path / "ft2"), *common]) == 0
    side_ft2 = json.loads((w / "map_net_ft_small.json").read_text())
    assert side_ft2["init"] == "map_net_ft" and side_ft2["edge_weight"] == 0.1
    assert side_ft2["near_weight"] == 0.5
    assert side_ft2["loss"] == "mse + 0.05 (bce+dice) + 0.1 sobel + 0.5 (bce+dice within 2 m)"
    header = (tmp_path / "ft2" / "loss.csv").read_text().splitlines()[0].split(",")
    assert "edge" in header and "near" in header


def test_map_net_starts_as_unet_reg_and_learns_both_outputs():
    from predictor.forward import map_forward, reg_forward
    from predictor.presets import get_preset
    from predictor.train.regression import map_net_init

    p = get_preset("small")
    torch.manual_seed(0)
    reg = p.reg.build(16)
    net = p.weights_config("map_net").build(16)
    map_net_init(net, reg)
    b = {
        "observed": torch.rand(2, 1, 64, 64) * 0.4,
        "mask": (torch.rand(2, 1, 64, 64) > 0.7).float(),
        "traj": torch.zeros(2, 1, 64, 64),
    }
    b["observed"] = b["observed"] * b["mask"]
    tokens = torch.randn(2, 16, 16)
    with torch.no_grad():
        img, logits = map_forward(net, None, b, tokens)
        want = reg_forward(reg, None, b, tokens)
    assert img.shape == logits.shape == (2, 1, 64, 64)
    torch.testing.assert_close(img, want)  # the map output is unet-reg's
    # The obstacle output says "obstacle" exactly where unet-reg's map exceeds 0.6.
    raw = torch.sigmoid(reg(torch.cat([b["observed"], b["mask"]], 1), None, tokens))
    assert torch.equal(logits > 0, raw > 0.6)


def test_head_combine_keeps_heights_decides_obstacles_and_frees_driven_cells():
    from predictor.learned import HEAD_MARGIN, head_combine

    img = torch.full((1, 1, 8, 8), 0.5)
    img[0, 0, 0, 0] = 0.9  # the MPN's obstacle, the head disagrees
    prob = torch.zeros(1, 1, 8, 8)
    prob[0, 0, 4:, 4:] = 0.95  # the head's obstacle block
    traj = torch.zeros(1, 1, 8, 8)
    traj[0, 0, 7, 7] = 1.0  # a robot drove through the block's corner
    out = head_combine(img, prob, traj, 0.7, 0.6)[0, 0]
    assert out[0, 0] == pytest.approx(0.6 - HEAD_MARGIN)
    assert out[4, 4] == pytest.approx(0.6 + HEAD_MARGIN)  # raised just past the threshold
    assert out[6, 6] < 0.6 and out[7, 7] < 0.6 and out[6, 7] < 0.6  # 3 x 3 around the point
    assert out[5, 5] > 0.6 and out[1, 1] == pytest.approx(0.5)  # others keep the MPN's value


def test_train_help_is_typed_and_shows_each_networks_defaults(capsys):
    with pytest.raises(SystemExit) as exit_:
        train_main(["--help"], "fourcnet train")
    assert exit_.value.code == 0
    text = capsys.readouterr().out
    assert "{cmtp,reg,mpn,cn,aem,taem,obstacle,map}" in text and "--preset {small,paper}" in text
    assert "--precision {auto,fp32,bf16}" in text and "--device {auto,cpu,cuda}" in text
    assert "--cond {None,cross,concat,none}" in text
    assert "mpn: the map prediction network" in text and "6000 steps of 32" in text
    for net, steps in (("cmtp", 3000), ("mpn", 6000), ("cn", 2500)):
        with pytest.raises(SystemExit):
            train_main([net, "--help"], "fourcnet train")
        assert f"(default: {steps})" in capsys.readouterr().out, net


def test_train_flags_of_another_network_are_refused(data, capsys):
    cases = [
        (["train", "reg", "--channels", "16,32", "--data", str(data)], "--channels applies to mpn"),
        (["train", "mpn", "--cn-depth", "4", "--data", str(data)], "--cn-depth applies to cn"),
        (["train", "mlp", "--data", str(data)], "choose one of cmtp, reg"),
        (["train", "reg", "--data", str(data), "--mix", str(data), str(data), "--mix-repeat",
          "1", "2", "3"], "--mix-repeat has 3 values for 2 --mix datasets"),
        (["train", "reg", "--data", str(data), "--mix", str(data), "--mix-repeat", "0"],
         "--mix-repeat = 0: give 1 or more"),
    ]
    for argv, needle in cases:
        assert main(argv) == 2, argv
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and needle in err[0], (argv, err)


def test_array_data_concat_mixes_in_loop_samples_with_d_mt():
    from predictor.train.data import ArrayData

    rng = np.random.default_rng(0)

    def arrays(n, channels, first_map):
        return ArrayData(
            truth=rng.integers(0, 255, (n, 8, 8), dtype=np.uint8),
            observed=rng.random((n, 8, 8)) > 0.5,
            trajectories=rng.random((n, channels, 8, 8)) > 0.9,
            n_robots=np.full(n, 3),
            map_id=np.arange(first_map, first_map + n),
        )

    dmt, loop = arrays(5, 3, 0), arrays(2, 1, 0)
    mix = ArrayData.concat(dmt, loop, repeat=2)
    assert len(mix) == 9 and mix.trajectories.shape == (9, 3, 8, 8)
    # the in-loop image stands in every CSP channel; its maps never collide with D_MT's
    np.testing.assert_array_equal(mix.trajectories[5, 2], loop.trajectories[0, 0])
    assert set(mix.map_id[5:]) == {5, 6} and not set(mix.map_id[5:]) & set(mix.map_id[:5])
    np.testing.assert_array_equal(mix.truth[7], loop.truth[0])  # the repeat
    with pytest.raises(ValueError, match="same preset"):
        ArrayData.concat(dmt, ArrayData(
            truth=np.zeros((1, 4, 4), np.uint8), observed=np.zeros((1, 4, 4), bool),
            trajectories=np.zeros((1, 1, 4, 4), bool), n_robots=np.ones(1)))


def test_held_out_curves_are_logged_and_leave_training_unchanged(data, tmp_path, capsys):
    w = tmp_path / "weights"
    common = ["--data", str(data), "--weights-dir", str(w), "--batch", "4", "--no-bf16"]
    common.append("--promote")
    assert main(["train", "cmtp", "--steps", "1", "--run-dir", str(tmp_path / "c"), *common]) == 0

    def rows(run: str) -> list[dict[str, str]]:
        return list(csv.DictReader(open(tmp_path / run / "loss.csv")))

    # unet-reg with a validation every 2 steps, and without: the same training losses, and
    # the held-out loss at steps 2 and 4 (what `--val-every` draws into loss.png).
    for run, every in (("v", "2"), ("nv", "0")):
        args = ["train", "reg", "--steps", "4", "--val-every", every, "--run-dir"]
        assert main([*args, str(tmp_path / run), *common]) == 0
    with_val, without = rows("v"), rows("nv")
    train = [(r["step"], r["loss"]) for r in with_val if r.get("loss")]
    assert train == [(r["step"], r["loss"]) for r in without if r.get("loss")]
    val = {int(r["step"]): float(r["val_loss"]) for r in with_val if r.get("val_loss")}
    assert sorted(val) == [2, 4] and all(0 < v < 1 for v in val.values())
    assert not any(r.get("val_loss") for r in without)
    # The MPN logs its one-step map's held-out MSE beside its prior's (the same cells, the
    # same prior at every validation).
    args = ["train", "mpn", "--steps", "2", "--val-every", "1", "--run-dir", str(tmp_path / "m")]
    assert main([*args, *common]) == 0
    val = [r for r in rows("m") if r.get("val_mse")]
    assert [int(r["step"]) for r in val] == [1, 2]
    assert all(0 < float(r["val_mse"]) < 1 for r in val)
    assert val[0]["val_prior_mse"] == val[1]["val_prior_mse"] and float(val[0]["val_prior_mse"]) > 0
    # AEM: fixed held-out windows.
    args = ["train", "aem", "--steps", "2", "--val-every", "2", "--run-dir", str(tmp_path / "a")]
    assert main([*args, *common]) == 0
    assert [int(r["step"]) for r in rows("a") if r.get("val_loss")] == [2]
    # The CN: Eq. 14's loss on held-out D_PM samples.
    pm = tmp_path / "pm"
    assert main(["data", "predicted", "--predictor", "unet-reg", "--data", str(data), "--out",
                 str(pm), "--no-progress"]) == 0
    args = ["train", "cn", "--pm-data", str(pm), "--steps", "2", "--val-every", "2"]
    assert main([*args, "--run-dir", str(tmp_path / "cn"), *common]) == 0
    val = [float(r["val_loss"]) for r in rows("cn") if r.get("val_loss")]
    assert len(val) == 1 and 0 < val[0] < 1
    capsys.readouterr()
    assert main(["train", "reg", "--val-every", "-1", *common]) != 0  # refused, named
    assert "val_every = -1 is out of range" in capsys.readouterr().err
