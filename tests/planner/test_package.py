"""The planner package's import boundary (DESIGN.md: arrays only, never MuJoCo)."""

from __future__ import annotations

import ast
import subprocess
import sys
from pathlib import Path

import planner

PLANNER_DIR = Path(planner.__file__).resolve().parent
THIRD_PARTY = {"numpy", "scipy", "pyastar2d"}


def imported_modules(path: Path) -> set[str]:
    tree = ast.parse(path.read_text())
    names = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            names.update(alias.name for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            names.add(node.module)
    return names


def test_planner_imports_only_numpy_scipy_stdlib_and_testbed_maps():
    files = sorted(PLANNER_DIR.glob("*.py"))
    assert len(files) >= 7
    for path in files:
        for name in imported_modules(path):
            top = name.split(".")[0]
            if top == "testbed":
                assert name == "testbed.maps", (path.name, name)
            else:
                ok = top in THIRD_PARTY | {"planner"} or top in sys.stdlib_module_names
                assert ok, (path.name, name)


def test_importing_planner_does_not_load_mujoco():
    code = "import sys, planner; print('mujoco' in sys.modules, len(planner.__all__))"
    root = PLANNER_DIR.parent
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=root, capture_output=True, text=True, check=True
    )
    loaded, exported = out.stdout.split()
    assert loaded == "False"
    assert int(exported) == len(planner.__all__)
