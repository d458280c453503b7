"""Import ``piq`` (the FSIM reference) without torchvision, which must not be installed here.

piq 0.8.0 imports torchvision at module level for its VGG/Inception feature extractors
(``piq.perceptual``, ``piq.feature_extractors.fid_inception``) even though ``piq.fsim`` never
uses it, and the registry's torchvision wheels break beside this CPU torch. So a minimal fake
``torchvision`` goes into ``sys.modules`` for the duration of the import, exposing only the
names piq's import chain binds at import time: ``torchvision.models`` with ``vgg16``,
``vgg19`` and ``inception_v3`` (functions, never called here: calling one raises), and
``torchvision.models.inception`` with ``InceptionA``, ``InceptionC`` and ``InceptionE`` (piq
subclasses them at import; constructing one raises). ``torchvision.models.utils`` is left
out on purpose: piq catches that ImportError and falls back to ``torch.utils.model_zoo``.
The fake is removed from ``sys.modules`` afterwards so nothing else in the test session can
mistake it for the real package.
"""

from __future__ import annotations

import importlib.util
import sys
import types
from typing import Any

import torch


def _unavailable(name: str) -> Any:
    """Return a stand-in for the model builder ``name`` that raises when called."""

    def model(*args: Any, **kwargs: Any) -> Any:
        raise RuntimeError(f"torchvision.models.{name} is a test shim; torchvision is absent")

    return model


class _UnavailableBlock(torch.nn.Module):
    """Base for piq's Inception block subclasses; constructing one raises."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        raise RuntimeError("torchvision Inception blocks are a test shim; torchvision is absent")


def load_piq() -> types.ModuleType | None:
    """Return the ``piq`` module imported behind a fake torchvision, or None if absent."""
    if "piq" in sys.modules:
        return sys.modules["piq"]
    if importlib.util.find_spec("piq") is None:
        return None
    fake = types.ModuleType("torchvision")
    fake.__version__ = "0.0.0+piq-shim"
    models = types.ModuleType("torchvision.models")
    for name in ("vgg16", "vgg19", "inception_v3"):
        setattr(models, name, _unavailable(name))
    inception = types.ModuleType("torchvision.models.inception")
    for name in ("InceptionA", "InceptionC", "InceptionE"):
        setattr(inception, name, type(name, (_UnavailableBlock,), {}))
    models.inception = inception
    fake.models = models
    fakes = {m.__name__: m for m in (fake, models, inception)}
    saved = {k: sys.modules.get(k) for k in fakes}
    sys.modules.update(fakes)
    try:
        import piq
    finally:
        for key, mod in saved.items():
            if mod is None:
                sys.modules.pop(key, None)
            else:
                sys.modules[key] = mod
    return piq
