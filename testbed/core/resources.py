"""Where the shipped data lives: the Jackal MJCF, the world presets and the trained weights.

They are package data of the ``fourcnet`` distribution, found with `importlib.resources`,
so an installed wheel works from any folder. The weights folder can be overridden with
``--weights DIR`` (commands that load networks) or the ``FOURCNET_WEIGHTS`` environment
variable.
"""

from __future__ import annotations

import os
from pathlib import Path

WEIGHTS_ENV = "FOURCNET_WEIGHTS"
"""Environment variable naming a weights folder to use instead of the shipped one."""


def assets_dir() -> Path:
    """Return the folder of the shipped assets (``jackal/``, ``worlds/``, ``weights/``)."""
    return Path(__file__).resolve().parents[2] / "assets"


def shipped_weights_dir() -> Path:
    """Return the folder of the weights shipped with the package."""
    return assets_dir() / "weights"


def weights_dir(override: str | Path | None = None) -> Path:
    """Return the weights folder: ``override``, else ``$FOURCNET_WEIGHTS``, else the shipped
    one."""
    if override:
        return Path(override)
    env = os.environ.get(WEIGHTS_ENV)
    if env:
        return Path(env)
    return shipped_weights_dir()
