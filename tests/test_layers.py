"""Layering that shows at run time: ``fourcnet --help`` and ``fourcnet view --help`` import
neither torch nor MuJoCo (nor dm_control), so they answer at once (issue 12)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
HEAVY = ("torch", "mujoco", "dm_control")


def _imported(args: list[str]) -> tuple[set[str], str]:
    """Return the top-level packages ``python -m testbed.cli ARGS`` imported, and stdout."""
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "testbed.cli", *args],
        cwd=ROOT,
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr[-2000:]
    names = {
        line.rsplit("|", 1)[1].strip().split(".")[0]
        for line in proc.stderr.splitlines()
        if line.startswith("import time:") and "|" in line
    }
    return names, proc.stdout


@pytest.mark.parametrize("args", [["--help"], ["view", "--help"]])
def test_help_imports_neither_torch_nor_mujoco(args):
    names, out = _imported(args)
    assert "testbed" in names and "usage: fourcnet" in out  # the help really was built
    assert not names & set(HEAVY), sorted(names & set(HEAVY))
