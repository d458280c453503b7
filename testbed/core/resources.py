"""Where the shipped data lives: the Jackal MJCF, the world presets and the trained weights.

They are package data of the ``fourcnet`` distribution: the repository's ``assets/`` folder,
installed as the package ``fourcnet_assets`` (setup.py) and found with `importlib.resources`,
so an installed wheel works from any folder and an editable install reads the checkout's
``assets/``. The weights folder can be overridden with ``--weights DIR`` (commands that load
networks) or the ``FOURCNET_WEIGHTS`` environment variable.
"""

from __future__ import annotations

import importlib.resources
import os
from functools import cache
from pathlib import Path

ASSETS_PACKAGE = "fourcnet_assets"
"""The import name of the package whose folder is ``assets/``."""
WEIGHTS_ENV = "FOURCNET_WEIGHTS"
"""Environment variable naming a weights folder to use instead of the shipped one."""


@cache
def assets_dir() -> Path:
    """Return the folder of the shipped assets (``jackal/``, ``worlds/``, ``weights/``)."""
    try:
        root = importlib.resources.files(ASSETS_PACKAGE)
    except ModuleNotFoundError:
        raise RuntimeError(
            f"the package data {ASSETS_PACKAGE!r} is not installed: reinstall fourcnet "
            "(pip install -e . in a checkout)"
        ) from None
    if not isinstance(root, Path):
        raise RuntimeError(
            f"{ASSETS_PACKAGE} is installed as {root!r}, not as a folder: install fourcnet "
            "into a folder (pip installs wheels unzipped)"
        )
    return root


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
