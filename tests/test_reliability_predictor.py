"""Issue 13 for datasets, weights, the DB, training and evaluation: no tracebacks, no loss.

`fourcnet data`, `train`, `eval` and `build-db` answer each user mistake with exit code 2 and
one line naming the file or flag; `data generate` never replaces a dataset made with other
settings, `data info` re-hashes the shards, and `train` leaves --weights-dir (the shipped
assets/weights by default) byte-identical unless --promote. See docs/reliability.md.
"""

from __future__ import annotations

import hashlib
import shutil
from pathlib import Path

import pytest
import torch

from predictor.data import DataPreset
from predictor.weights import WEIGHTS_DIR, WeightsError, load_weights, save_weights
from testbed.app.cli import main
from testbed.world.obstacles import ObstacleConfig

TINY = DataPreset(
    name="tiny",
    cells=32,
    world_size=7.5,
    count=24,
    shard_size=8,
    samples_per_map=2,
    obstacles=ObstacleConfig(fraction=0.03),
)


def _err_line(capsys) -> str:
    """Return stderr of the last command after checking it is one line without a traceback."""
    err = capsys.readouterr().err.strip()
    assert "Traceback" not in err
    assert len(err.splitlines()) == 1, err
    return err


def _digests(folder: Path) -> dict[str, str]:
    return {
        str(p.relative_to(folder)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(folder.rglob("*"))
        if p.is_file()
    }


@pytest.fixture()
def one_thread():
    """Train on one thread: on a shared 2-core machine, more threads make a step 5x slower."""
    n = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(n)


@pytest.fixture(scope="module")
def data(tmp_path_factory) -> Path:
    from predictor.data import generate

    out = tmp_path_factory.mktemp("reliability") / "tiny"
    generate(out, TINY, seed=5, workers=1, progress=False)
    return out


def _gen(out: Path, seed: int, *extra: str) -> list[str]:
    # --count 8: one map of the small preset (--preset takes the built-in presets only)
    return ["data", "generate", "--preset", "small", "--out", str(out), "--seed", str(seed),
            "--workers", "1", "--no-progress", *extra]  # fmt: skip


def test_generate_never_replaces_a_dataset_made_with_other_settings(tmp_path, capsys):
    out = tmp_path / "ds"
    assert main(_gen(out, 0, "--count", "8")) == 0
    before = _digests(out)
    capsys.readouterr()
    assert main(_gen(out, 1, "--count", "8")) == 2  # another seed
    err = _err_line(capsys)
    assert str(out) in err and "--overwrite" in err and "seed 0" in err
    assert main(_gen(out, 0, "--count", "16")) == 2  # another count
    assert "holds 8 samples" in _err_line(capsys)
    assert main(_gen(out, 0, "--count", "0")) == 2
    assert "--count" in _err_line(capsys)
    assert _digests(out) == before
    assert main(_gen(out, 0, "--count", "8")) == 0  # the same generation resumes
    assert _digests(out) == before
    assert main(_gen(out, 1, "--count", "8", "--overwrite")) == 0
    assert _digests(out) != before


def test_predicted_maps_of_another_predictor_are_not_replaced(data, tmp_path, capsys):
    pm = tmp_path / "pm"
    args = ["data", "predicted", "--data", str(data), "--out", str(pm), "--no-progress"]
    assert main([*args, "--predictor", "npe"]) == 0
    before = _digests(pm)
    capsys.readouterr()
    assert main([*args, "--predictor", "inpaint"]) == 2
    err = _err_line(capsys)
    assert str(pm) in err and "--overwrite" in err
    assert main([*args, "--predictor", "oracle"]) == 2  # needs a world: not for datasets
    assert "--predictor" in _err_line(capsys)
    assert _digests(pm) == before


def test_info_verifies_every_shard_hash(data, tmp_path, capsys):
    copy = tmp_path / "copy"
    shutil.copytree(data, copy)
    assert main(["data", "info", str(copy)]) == 0
    assert "every sha256 matches" in capsys.readouterr().out
    victim = copy / "shard-00001" / "truth.npy"
    raw = bytearray(victim.read_bytes())
    raw[-1] ^= 0xFF  # one flipped bit in the last sample: the shape still loads
    victim.write_bytes(bytes(raw))
    assert main(["data", "info", str(copy)]) == 2
    err = _err_line(capsys)
    assert "1 of" in err and str(victim) in err and "corrupt" in err
    assert main(["data", "info", str(tmp_path / "nothing")]) == 2
    assert "fourcnet data generate" in _err_line(capsys)


def test_eval_and_build_db_mistakes_exit_2_naming_the_fix(data, tmp_path, capsys, monkeypatch):
    monkeypatch.setenv("FOURCNET_WEIGHTS", str(tmp_path))  # db reads db_small.npz there
    common = ["--data", str(data), "--split", "all", "--no-progress", "--out", str(tmp_path / "e")]
    cases = [
        (["eval", "--methods", "db", *common], "fourcnet build-db"),
        (["eval", "--methods", "npe,magic", *common], "magic"),
        (["eval", "--methods", "npe", "--csp", "0.3", *common], "--csp 0.3"),
        (["eval", "--methods", "npe", "--csp", "nan", *common], "--csp"),
        (["eval", "--methods", "npe", "--reference", "db", *common], "--reference"),
        (["eval", "--methods", "npe", "--data", str(tmp_path / "none")], "fourcnet data generate"),
        (["build-db", "--data", str(tmp_path / "none"), "--out", str(tmp_path / "d.npz")],
         "fourcnet data generate"),
        (["build-db", "--data", str(data), "--count", "0", "--out", str(tmp_path / "d.npz")],
         "--count"),
        (["build-db", "--data", str(data), "--out", str(tmp_path)], "is a folder"),
    ]  # fmt: skip
    for argv, needle in cases:
        assert main(argv) == 2, argv
        assert needle in _err_line(capsys), argv
    (tmp_path / "db_small.npz").write_bytes(b"PK\x03\x04 truncated")  # a broken database
    assert main(["eval", "--methods", "db", *common]) == 2
    err = _err_line(capsys)
    assert str(tmp_path / "db_small.npz") in err and "fourcnet build-db" in err
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    argv = ["eval", "--methods", "npe", "--data", str(data), "--out", str(blocker / "x")]
    assert main(argv) == 2
    assert str(blocker / "x") in _err_line(capsys)


def test_missing_corrupt_and_mismatched_weights_name_the_file(data, tmp_path, capsys):
    w = tmp_path / "w"
    w.mkdir()
    common = ["--data", str(data), "--split", "all", "--no-progress", "--out", str(tmp_path / "e")]
    assert main(["eval", "--methods", "unet-reg", "--weights-dir", str(w), *common]) == 2
    assert str(w / "traj_encoder_small.safetensors") in _err_line(capsys)
    for stem in ("traj_encoder_small", "unet_reg_small"):
        for suffix in (".safetensors", ".json"):
            shutil.copy(WEIGHTS_DIR / f"{stem}{suffix}", w / f"{stem}{suffix}")
    victim = w / "unet_reg_small.safetensors"
    raw = bytearray(victim.read_bytes())
    raw[len(raw) // 2] ^= 0xFF
    victim.write_bytes(bytes(raw))
    assert main(["eval", "--methods", "unet-reg", "--weights-dir", str(w), *common]) == 2
    err = _err_line(capsys)
    assert str(victim) in err and "corrupt" in err
    # torch's size-mismatch list becomes one line that names the file.
    path = tmp_path / "lin.safetensors"
    save_weights(torch.nn.Linear(2, 3), path, {"n": 3}, {})
    with pytest.raises(WeightsError, match=r"lin\.safetensors does not fit the network"):
        load_weights(torch.nn.Linear(2, 4), path)


def test_train_mistakes_exit_2_and_a_plain_retrain_leaves_the_weights_untouched(
    data, tmp_path, capsys, one_thread
):
    shipped = _digests(WEIGHTS_DIR)
    run = tmp_path / "run"
    base = ["train", "cmtp", "--data", str(data), "--batch", "4", "--no-bf16", "--run-dir"]
    assert main([*base, str(run), "--steps", "1"]) == 0  # default --weights-dir: the shipped one
    assert _digests(WEIGHTS_DIR) == shipped
    assert (run / "weights" / "traj_encoder_small.safetensors").is_file()
    assert "unchanged" in capsys.readouterr().out
    cases = [
        ([*base, str(run), "--steps", "1"], "--resume"),  # a checkpoint is never trained over
        ([*base, str(tmp_path / "r2"), "--steps", "0"], "--steps"),
        ([*base, str(tmp_path / "r3"), "--calibrate-only"], "--calibrate-only"),
        (["train", "cmtp", "--data", str(tmp_path / "none"), "--run-dir", str(tmp_path / "r4")],
         "fourcnet data generate"),
        (["train", "reg", "--data", str(data), "--weights-dir", str(tmp_path / "empty"),
          "--run-dir", str(tmp_path / "r5"), "--steps", "1"], "traj_encoder_small"),
        (["train", "mpn", "--channels", "32,x", "--data", str(data)], "--channels"),
        (["train", "cmtp", "--minutes", "nan", "--data", str(data)], "max_minutes"),
    ]  # fmt: skip
    for argv, needle in cases:
        assert main(argv) == 2, argv
        assert needle in _err_line(capsys), argv
    (run / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert main([*base, str(run), "--steps", "2", "--resume"]) == 2
    assert str(run / "checkpoint.pt") in _err_line(capsys)
    assert _digests(WEIGHTS_DIR) == shipped
