import importlib.util
import json
import sys
import types

import pytest
import torch

from predictor.nn.unet import UNet
from predictor.weights import WeightsError, load_weights, save_weights


def _original_stlpips():
    """Import the original stlpips package through a thin shim of its unused imports."""
    if importlib.util.find_spec("stlpips_pytorch") is None:  # `make install` installs it
        pytest.fail(
            "stlpips-pytorch (the reference ST-LPIPS) is not installed; install it with "
            "`make install`, or `.venv/bin/pip install --no-deps -r requirements-nodeps.txt`"
        )
    fake = {
        "torchvision": types.ModuleType("torchvision"),
        "torchvision.models": types.ModuleType("torchvision.models"),
        "torchsummary": types.ModuleType("torchsummary"),
        "IPython": types.ModuleType("IPython"),
    }
    fake["torchvision"].models = fake["torchvision.models"]
    fake["torchsummary"].summary = lambda *a, **k: None
    fake["IPython"].embed = lambda *a, **k: None
    saved = {k: sys.modules.get(k) for k in fake}
    sys.modules.update(fake)
    try:
        from stlpips_pytorch import stlpips

        return stlpips.LPIPS(net="alex", variant="shift_tolerant", verbose=False)
    finally:
        for k, v in saved.items():
            if v is None:
                sys.modules.pop(k, None)
            else:
                sys.modules[k] = v


def test_own_stlpips_matches_the_original_package():
    from predictor.perceptual import STLPIPS

    ref = _original_stlpips()
    mine = STLPIPS()
    g = torch.Generator().manual_seed(0)
    a = torch.rand(3, 1, 48, 48, generator=g) * 2 - 1
    b = (a + 0.3 * torch.randn(3, 1, 48, 48, generator=g)).clamp(-1, 1)
    expected = ref(a.expand(-1, 3, -1, -1), b.expand(-1, 3, -1, -1)).flatten()
    torch.testing.assert_close(mine(a, b), expected, atol=1e-6, rtol=1e-5)
    assert mine(a, a).abs().max() < 1e-6
    assert (mine(a, b) > 0).all()


def _net():
    torch.manual_seed(0)
    return UNet(3, 1, channels=(8, 8, 16), attn_levels=(), token_dim=0, cond="none")


def test_save_load_round_trip_is_bit_exact(tmp_path):
    net = _net()
    cfg = {"channels": [8, 8, 16]}
    side = save_weights(net, tmp_path / "mpn", cfg, {"steps": 3})
    rec = json.loads(side.read_text())
    assert rec["steps"] == 3 and len(rec["sha256"]) == 64
    other = UNet(3, 1, channels=(8, 8, 16), attn_levels=(), token_dim=0, cond="none")
    load_weights(other, tmp_path / "mpn.safetensors", cfg)
    for (k, a), (_, b) in zip(net.state_dict().items(), other.state_dict().items(), strict=True):
        assert torch.equal(a, b), k


def test_corrupt_or_mismatched_weights_fail_naming_the_file(tmp_path):
    net = _net()
    save_weights(net, tmp_path / "mpn", {"channels": [8, 8, 16]}, {})
    f = tmp_path / "mpn.safetensors"
    with pytest.raises(WeightsError, match=r"mpn\.json: config key 'channels' is \[8, 8, 16\]"):
        load_weights(_net(), f, {"channels": [8, 8, 32]})
    raw = bytearray(f.read_bytes())
    raw[-5] ^= 0xFF
    f.write_bytes(bytes(raw))
    with pytest.raises(WeightsError, match=r"mpn\.safetensors is corrupt"):
        load_weights(_net(), f)
    with pytest.raises(WeightsError, match="not found"):
        load_weights(_net(), tmp_path / "absent.safetensors")
