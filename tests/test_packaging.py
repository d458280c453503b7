"""The built wheel works on its own: installed into a fresh virtual environment, it runs a trial
and a study from a folder outside the checkout, with the world presets, the Jackal MJCF and
the weights it ships (package data found with `importlib.resources`).

The wheel is built from a copy of the package sources (what setup.py packages, and
pyproject.toml, setup.py, README.md): setuptools builds in ``build/`` beside the sources and
copies everything there into the wheel, so a ``build/`` left in the checkout by an earlier
build would add modules deleted since. The fresh environment gets the wheel alone
(``--no-deps``); its third-party packages (numpy, torch, MuJoCo, ...) come from the
development environment through a ``.pth`` file naming a folder of links to them, which
leaves out the editable installs (this checkout's ``fourcnet``, plugins): nothing of the
checkout is importable there.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import sysconfig
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SOURCES = ("pyproject.toml", "setup.py", "README.md")
"""Files beside the packages that the build reads."""
PACKAGE_DIRS = ("testbed", "planner", "predictor", "experiments", "assets")
"""Folders of the packages setup.py lists (``assets`` is the package ``fourcnet_assets``)."""
TIMEOUT = 300

# Installed into the fresh environment: with FOURCNET_TEST_OPEN_LOG set, every process
# appends the weights files it opens to that file (an audit hook: no change to the code).
OPEN_LOG_MODULE = '''
import os
import sys

_LOG = os.environ.get("FOURCNET_TEST_OPEN_LOG")


def _hook(event, args):
    if event == "open" and isinstance(args[0], str) and args[0].endswith(".safetensors"):
        with open(_LOG, "a") as f:
            f.write(os.path.abspath(args[0]) + "\\n")


if _LOG:
    sys.addaudithook(_hook)
'''

STUDY = """
[study]
name = "wheel"
reference = "npe"

[base]
record = false
max_time = 5.0
log_period = 0.5
budget = "low"
robots = 1
terrain.size = [6.0, 6.0]

[grid]
predictor = ["npe"]
seed = [0, 1]
"""


def _run(cmd: list[str], cwd: Path, env: dict[str, str] | None = None) -> str:
    proc = subprocess.run(
        cmd, cwd=cwd, env=env, capture_output=True, text=True, timeout=TIMEOUT
    )
    assert proc.returncode == 0, f"{cmd[:3]}: exit {proc.returncode}\n{proc.stderr[-3000:]}"
    return proc.stdout


def _build_wheel(tmp: Path) -> Path:
    """Return the wheel built from a copy of the package sources."""
    src = tmp / "src"
    src.mkdir()
    for name in SOURCES:
        shutil.copy2(ROOT / name, src / name)
    skip = shutil.ignore_patterns("__pycache__", "*.pyc", "*_loss.png", "db_*.npz")
    for name in PACKAGE_DIRS:
        if (ROOT / name).is_dir():
            shutil.copytree(ROOT / name, src / name, ignore=skip)
    dist = tmp / "dist"
    pip = [sys.executable, "-m", "pip"]
    _run([*pip, "wheel", "--no-deps", "--no-build-isolation", "-q", "-w", str(dist), "."], src)
    (wheel,) = dist.glob("fourcnet-*.whl")
    return wheel


def _third_party_view(tmp: Path) -> Path:
    """Return a folder of links to the development environment's installed packages, less
    the editable installs (their metadata, finders and .pth files)."""
    dev = Path(sysconfig.get_paths()["purelib"])
    editable: set[str] = set()
    for info in dev.glob("*.dist-info"):
        try:
            url = json.loads((info / "direct_url.json").read_text())
        except (OSError, ValueError):
            continue
        if url.get("dir_info", {}).get("editable"):
            editable.add(info.name)
    view = tmp / "third-party"
    view.mkdir()
    for entry in dev.iterdir():
        if entry.name in editable or entry.name.startswith("__editable__"):
            continue
        if entry.suffix == ".pth":
            continue
        (view / entry.name).symlink_to(entry)
    return view


def _fresh_env(tmp: Path, wheel: Path) -> tuple[Path, Path]:
    """Return (bin folder, site-packages) of a new virtual environment with the wheel."""
    venv = tmp / "venv"
    _run([sys.executable, "-m", "venv", "--without-pip", str(venv)], tmp)
    python = venv / "bin" / "python"
    pip = [sys.executable, "-m", "pip", "--python", str(python)]
    _run([*pip, "install", "--no-deps", "--no-index", "-q", str(wheel)], tmp)
    site = Path(
        _run([str(python), "-c", "import sysconfig; print(sysconfig.get_paths()['purelib'])"],
             tmp).strip()
    )
    (site / "fourcnet-test-third-party.pth").write_text(f"{_third_party_view(tmp)}\n")
    (site / "_fourcnet_test_open_log.py").write_text(OPEN_LOG_MODULE)
    (site / "fourcnet-test-open-log.pth").write_text("import _fourcnet_test_open_log\n")
    return venv / "bin", site


def test_the_wheel_runs_a_trial_and_a_study_outside_the_checkout(tmp_path):
    wheel = _build_wheel(tmp_path)
    bin_dir, site = _fresh_env(tmp_path, wheel)
    work = tmp_path / "elsewhere"
    work.mkdir()
    log = tmp_path / "opened.txt"
    env = {k: v for k, v in os.environ.items()
           if k not in ("PYTHONPATH", "VIRTUAL_ENV", "FOURCNET_WEIGHTS")}
    env["FOURCNET_TEST_OPEN_LOG"] = str(log)

    where = json.loads(_run([str(bin_dir / "python"), "-c", (
        "import json, testbed, planner, predictor, fourcnet_assets\n"
        "from testbed.core.resources import assets_dir, weights_dir\n"
        "from testbed.world.presets import world_names\n"
        "print(json.dumps({'modules': [m.__file__ for m in (testbed, planner, predictor,"
        " fourcnet_assets)], 'assets': str(assets_dir()), 'weights': str(weights_dir()),"
        " 'worlds': world_names()}))"
    )], work, env))
    for path in [*where["modules"], where["assets"], where["weights"]]:
        assert Path(path).is_relative_to(site), path
    assert "sparse" in where["worlds"] and "hilly-garden" in where["worlds"]

    # The default predictor (the shipped networks) on a tiny world.
    _run([str(bin_dir / "fourcnet"), "run", "--terrain.size", "6", "6", "--max-time", "5",
          "--robots", "1", "--predictor", "4cnet", "--no-record", "--no-progress",
          "--out", str(work / "out")], work, env)
    (summary,) = (work / "out").glob("default/*/summary.json")
    assert json.loads(summary.read_text())["predictor"] == "4cnet"
    opened = {Path(p) for p in log.read_text().split()}
    assert opened, "the 4cnet trial opened no weights file"
    shipped = site / "fourcnet_assets" / "weights"
    assert all(p.parent == shipped for p in opened), sorted(map(str, opened))

    (work / "wheel.toml").write_text(STUDY)
    _run([str(bin_dir / "fourcnet"), "study", "wheel.toml", "--workers", "2", "--no-progress",
          "--out", str(work / "studies")], work, env)
    folder = work / "studies" / "wheel"
    assert len(list(folder.glob("*/summary.json"))) == 2
    assert (folder / "results.csv").is_file() and (folder / "table.md").is_file()


def test_the_weights_folder_is_the_override_then_the_environment_then_the_shipped_one(
    tmp_path, monkeypatch
):
    from testbed.core import resources

    monkeypatch.delenv(resources.WEIGHTS_ENV, raising=False)
    shipped = resources.shipped_weights_dir()
    assert shipped == resources.assets_dir() / "weights" and shipped.is_dir()
    assert resources.weights_dir() == shipped
    monkeypatch.setenv(resources.WEIGHTS_ENV, str(tmp_path / "env"))
    assert resources.weights_dir() == tmp_path / "env"
    assert resources.weights_dir(tmp_path / "flag") == tmp_path / "flag"
