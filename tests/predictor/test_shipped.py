"""The shipped small-preset weights: they load, keep observed cells, and beat inpainting."""

from __future__ import annotations

import numpy as np
import pytest

from predictor import metrics, registry
from predictor.data.samples import make_map_samples
from predictor.learned import weights_path
from predictor.presets import get_preset
from tests.predictor.synthetic import held_out_samples


@pytest.fixture(scope="module")
def fixed_set() -> dict[str, np.ndarray]:
    """Return 24 seeded samples from maps no training set uses (seed 987654)."""
    return held_out_samples(3)


SHIPPED = ["unet-reg", "4cnet", "4cnet-cm"]


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_weights_beat_inpaint_on_unobserved_mse(name, fixed_set):
    for stem in ("traj_encoder", "unet_reg", "mpn", "cn", "obstacle_head", "map_net_ft"):
        assert weights_path(stem).is_file(), f"{weights_path(stem)} is not shipped"
    f = fixed_set
    pred = registry.make(name, None, resolution=get_preset("small").resolution, seed=0).predict(
        f["obs"], f["mask"], f["traj"]
    )
    base = registry.make("inpaint").predict(f["obs"], f["mask"], f["traj"])
    np.testing.assert_array_equal(pred.image[f["mask"]], f["obs"][f["mask"]])
    ours = np.nanmean(metrics.mse(pred.image, f["truth"], ~f["mask"]))
    theirs = np.nanmean(metrics.mse(base.image, f["truth"], ~f["mask"]))
    assert ours < theirs, f"{name}: MSE {ours:.0f} vs inpaint {theirs:.0f}"
    if name.startswith("4cnet"):
        assert pred.confidence is not None and pred.confidence.shape == f["truth"].shape
        assert (pred.confidence[f["mask"]] == 1).all()
        assert 0.0 <= pred.confidence.min() and pred.confidence.max() <= 1.0


@pytest.mark.parametrize(
    "name",
    ["4cnet", "4cnet-nocn", "4cnet-sep", "4cnet-paper", "unet-reg", "aem", "taem"],
)
def test_every_learned_exploration_method_runs_a_trial(name, tmp_path):
    from testbed.app.trial import Trial, TrialConfig
    from testbed.world.terrain import TerrainConfig

    cfg = TrialConfig(
        robots=2,
        predictor=name,
        budget="low",
        record=False,
        seed=1,
        terrain=TerrainConfig(size=(8.0, 8.0)),
    )
    s = Trial(cfg, tmp_path).run()
    assert s["predictor"] == name and s["team_coverage"] > 5
    assert s["timers"]["prediction"] > 0
    for r in s["robots"]:
        assert r["energy_used"] <= r["energy_budget"] + 0.15


def test_4cnet_nocn_is_4cnet_without_its_confidence(fixed_set):
    # 4cnet and 4cnet-nocn run the same fine-tuned map network (map_net_ft): the same maps,
    # and no confidence without the CN.
    f = fixed_set
    res = get_preset("small").resolution
    got = {
        n: registry.make(n, None, resolution=res, seed=0).predict(f["obs"], f["mask"], f["traj"])
        for n in ("4cnet", "4cnet-nocn")
    }
    np.testing.assert_array_equal(got["4cnet"].image, got["4cnet-nocn"].image)
    assert got["4cnet"].confidence is not None and got["4cnet-nocn"].confidence is None


def test_shipped_4cnet_beats_unet_reg_on_obstacles_within_5_percent_mse(fixed_set):
    # The map network's measured effect (docs/training.md), checked on the fixed set.
    f = fixed_set
    got = {}
    for name in ("unet-reg", "4cnet"):
        p = registry.make(name, None, resolution=get_preset("small").resolution, seed=0).predict(
            f["obs"], f["mask"], f["traj"]
        )
        m = metrics.evaluate(p.image, f["truth"], f["mask"], f["traj"], p.threshold)
        got[name] = {k: float(np.nanmean(v)) for k, v in m.items()}
    ours, reg = got["4cnet"], got["unet-reg"]
    assert ours["oiou_unobserved"] > reg["oiou_unobserved"] + 0.01, got
    assert ours["mse_unobserved"] <= 1.05 * reg["mse_unobserved"], got
    assert ours["vts_unobserved"] >= reg["vts_unobserved"], got


def test_shipped_4cnet_beats_inpaint_on_the_held_out_rocky_family():
    # 24 samples of the rocky generator family (obstacle shapes and relief no network trained
    # on), seed 987654: better MSE and OIOU than Telea.
    from predictor.data.families import with_family

    data = with_family(get_preset("small").data, "rocky")
    rows = [s for k in range(3) for s in make_map_samples(data, 987654, k)]
    truth = np.stack([r["truth"] for r in rows]).astype(np.float32) / 255.0
    mask = np.stack([r["observed"] for r in rows])
    traj = np.stack([r["trajectories"][-1] for r in rows]).astype(np.float32)
    obs = np.where(mask, truth, 0.0)
    got = {}
    for name in ("4cnet", "inpaint"):
        p = registry.make(name, None, resolution=get_preset("small").resolution, seed=0).predict(
            obs, mask, traj
        )
        m = metrics.evaluate(p.image, truth, mask, traj, p.threshold)
        got[name] = {k: float(np.nanmean(v)) for k, v in m.items()}
    ours, telea = got["4cnet"], got["inpaint"]
    assert ours["mse_unobserved"] < telea["mse_unobserved"], got
    assert ours["oiou_unobserved"] > telea["oiou_unobserved"] + 0.05, got


def test_shipped_weights_were_trained_with_the_encoders_shipped_beside_them():
    """Every shipped network that reads a trajectory encoder names the one it was trained
    with, and it is the shipped one (a retrained encoder promoted alone would fail here)."""
    from predictor.learned import check_trained_with, runtime_inputs
    from predictor.weights import WEIGHTS_DIR, read_sidecar

    p = get_preset("small")
    readers = 0
    for side in sorted(WEIGHTS_DIR.glob("*_small.json")):
        stem = side.name.removesuffix("_small.json")
        rec = read_sidecar(side)
        encoders = [n for n in runtime_inputs(stem) if n.startswith("traj_encoder")]
        for enc in encoders:
            assert enc in rec.get("trained_with", {}), f"{side.name} does not name its {enc}"
        check_trained_with(stem, rec, p, WEIGHTS_DIR)
        readers += bool(encoders)
    assert readers >= 6  # unet-reg, the two MPNs, the obstacle head, the map network, T-AEM


def test_every_shipped_weights_file_is_loaded_by_a_registered_predictor(monkeypatch):
    """The shipped folder holds only weights some registered predictor loads."""
    from predictor import fourcnet, learned
    from predictor.weights import WEIGHTS_DIR

    loaded: set[str] = set()
    load = learned.load_network

    def spy(stem, *args, **kwargs):
        loaded.add(stem)
        return load(stem, *args, **kwargs)

    monkeypatch.setattr(learned, "load_network", spy)
    monkeypatch.setattr(fourcnet, "load_network", spy)
    for name in registry.names():
        if name != "db" and not registry.needs_world(name):
            registry.make(name)
    shipped = {p.name.removesuffix("_small.safetensors")
               for p in WEIGHTS_DIR.glob("*_small.safetensors")}
    assert shipped == loaded, (sorted(shipped - loaded), sorted(loaded - shipped))
