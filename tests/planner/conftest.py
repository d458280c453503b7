"""Shared fixtures for the planner tests; puts the repository root on ``sys.path``.

Without an installed package (``pip install -e .``) or ``pythonpath`` in pyproject, pytest's
rootdir insertion only adds this folder, so ``import planner`` would fail.
"""

from __future__ import annotations

import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))
