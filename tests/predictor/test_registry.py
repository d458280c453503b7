"""The predictor registry: the names and tiers the entry points give, the error an unknown
name raises, the ground-truth mark, and each learned predictor's prediction on a fixed batch."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from predictor import registry
from predictor.base import NonPredictive, Oracle
from testbed.core.config import ConfigError
from tests.predictor.synthetic import held_out_samples

CORE = {"npe", "oracle", "inpaint", "db", "unet-reg", "aem", "taem", "4cnet", "4cnet-nocn",
        "4cnet-cm", "4cnet-paper"}
EXPERIMENTAL = {"oracle-obstacles", "oracle-heights", "4cnet-sep"}


def test_core_and_experimental_names_come_from_the_entry_points():
    assert set(registry.names("core")) == CORE
    assert len(registry.names("core")) <= 12
    assert set(registry.names("experimental")) == EXPERIMENTAL
    entries = registry.PREDICTORS.entries()
    tiers = [e.tier for e in entries]
    assert tiers == sorted(tiers, key=("core", "experimental", "plugin").index)  # core first
    for e in entries:
        if e.name in CORE | EXPERIMENTAL:
            assert e.distribution == "fourcnet" and e.summary, e


def test_an_unknown_name_lists_the_names_by_tier_and_the_command():
    with pytest.raises(ConfigError) as err:
        registry.make("4cnet-base")
    msg = str(err.value)
    assert "unknown predictor '4cnet-base'" in msg and "`fourcnet predictors`" in msg
    assert "core: 4cnet, 4cnet-cm" in msg and "experimental: 4cnet-sep" in msg
    assert all(name in msg for name in CORE | EXPERIMENTAL)


def test_the_oracles_need_the_world_and_a_plugin_oracle_does_too():
    assert registry.NEEDS_WORLD == {"oracle", "oracle-obstacles", "oracle-heights"}
    assert not registry.needs_world("4cnet")

    def truthful(ctx):
        return Oracle(ctx.truth)

    truthful.needs_truth = True
    registry.register("my-oracle", truthful)
    registry.register("my-npe", lambda ctx: NonPredictive())
    try:
        assert registry.needs_world("my-oracle") and not registry.needs_world("my-npe")
        assert "my-oracle" in registry.NEEDS_WORLD
        assert {"my-npe", "my-oracle"} <= set(registry.names("plugin"))
    finally:
        registry.PREDICTORS.unregister("my-oracle")
        registry.PREDICTORS.unregister("my-npe")
    with pytest.raises(ValueError, match="needs the world's ground truth"):
        registry.make("oracle-heights")


def test_listing_the_predictors_imports_no_torch():
    code = ("import sys; from predictor import registry; registry.PREDICTORS.entries(); "
            "assert 'torch' not in sys.modules, 'torch imported'")
    subprocess.run([sys.executable, "-c", code], check=True)


# Summary of each learned predictor's prediction (seed 3, first call) on the fixed batch:
# mean image and mean confidence over the unobserved cells, cells above its threshold, the
# threshold.
PINNED = {
    "unet-reg": (0.3947063, None, 1335, 0.6),
    "aem": (0.4131692, None, 1319, 0.6),
    "taem": (0.4127829, None, 1601, 0.6),
    "4cnet": (0.3826969, 0.3406921, 1623, 0.6),
    "4cnet-nocn": (0.3826969, None, 1623, 0.6),
    "4cnet-cm": (0.3946723, 0.3273601, 1515, 0.6),
    "4cnet-paper": (0.5174178, 0.2707585, 15276, 0.55),
    "4cnet-sep": (0.3960633, 0.3259301, 1515, 0.6),
}


@pytest.fixture(scope="module")
def batch() -> dict[str, np.ndarray]:
    """Return 16 seeded samples of two maps no training set uses (seed 987654)."""
    return held_out_samples(2)


@pytest.mark.parametrize("name", sorted(PINNED))
def test_each_learned_predictor_gives_its_pinned_prediction(name, batch):
    import torch

    from predictor.presets import get_preset

    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        p = registry.make(name, resolution=get_preset("small").resolution, seed=3)
        out = p.predict(batch["obs"], batch["mask"], batch["traj"])
    finally:
        torch.set_num_threads(threads)
    image, conf, above, threshold = PINNED[name]
    unobserved = ~batch["mask"]
    assert out.threshold == threshold
    assert out.image[unobserved].astype(np.float64).mean() == pytest.approx(image, abs=2e-6)
    if conf is None:
        assert out.confidence is None
    else:
        got = out.confidence[unobserved].astype(np.float64).mean()
        assert got == pytest.approx(conf, abs=2e-6)
    assert abs(int((out.image[unobserved] > threshold).sum()) - above) <= 2
    np.testing.assert_array_equal(out.image[batch["mask"]], batch["obs"][batch["mask"]])
