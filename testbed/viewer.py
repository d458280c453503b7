"""Open a trial's rerun recording in the native viewer or serve it to a browser.

``fourcnet view RUN`` calls `view`. The viewer is the ``rerun`` binary shipped inside the
rerun-sdk wheel, run as ``python -m rerun_cli`` so it is found without an activated venv.
"""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path
from urllib.parse import quote

RECORDING_NAME = "recording.rrd"  # file a trial writes into its run folder (DESIGN.md)
DEFAULT_WEB_PORT = 9090  # HTTP port of the web viewer
DEFAULT_GRPC_PORT = 9876  # gRPC port the web viewer streams the recording from
LOOPBACK = "127.0.0.1"  # the web viewer is served to this machine only


def find_recording(target: Path) -> Path:
    """Return the ``.rrd`` of ``target``: the file itself, or ``recording.rrd`` in a run folder.

    Raises FileNotFoundError naming the path looked at and how to get a recording there.
    """
    target = Path(target)
    candidate = target / RECORDING_NAME if target.is_dir() else target
    if candidate.is_file() and candidate.suffix == ".rrd":
        return candidate
    if target.is_dir():
        others = sorted(target.glob("*.rrd"))
        if len(others) == 1:
            return others[0]
        hint = f" (it holds {len(others)} .rrd files; name one)" if others else ""
        raise FileNotFoundError(
            f"no rerun recording at {candidate}{hint}. Pass a trial folder "
            f"(runs/out/<study>/<trial-id>/) or an .rrd file; trials write {RECORDING_NAME} "
            "only when recording is enabled, so rerun the trial with recording on."
        )
    raise FileNotFoundError(
        f"no rerun recording at {candidate}: expected an existing .rrd file or a trial folder "
        f"holding {RECORDING_NAME} (runs/out/<study>/<trial-id>/)."
    )


def web_viewer_url(port: int = DEFAULT_WEB_PORT, grpc_port: int = DEFAULT_GRPC_PORT) -> str:
    """Return the browser URL of a web viewer on loopback ``port`` reading gRPC ``grpc_port``."""
    source = quote(f"rerun+http://{LOOPBACK}:{grpc_port}/proxy", safe="")
    return f"http://{LOOPBACK}:{port}/?url={source}"


def viewer_command(
    recording: Path,
    *,
    web: bool = False,
    port: int = DEFAULT_WEB_PORT,
    grpc_port: int = DEFAULT_GRPC_PORT,
) -> list[str]:
    """Return the ``rerun`` command line that shows ``recording`` natively or on the web."""
    cmd = [sys.executable, "-m", "rerun_cli"]
    if web:
        cmd += [
            "--web-viewer",
            "--bind",
            LOOPBACK,
            "--web-viewer-port",
            str(port),
            "--port",
            str(grpc_port),
        ]
    return [*cmd, str(recording)]


def view(
    target: Path,
    web: bool = False,
    port: int = DEFAULT_WEB_PORT,
    grpc_port: int = DEFAULT_GRPC_PORT,
) -> int:
    """Show a trial recording and return the viewer's exit code (1 if there is none).

    target: a run folder holding ``recording.rrd``, or an ``.rrd`` file. web: serve the web
    viewer on 127.0.0.1:``port`` (HTTP) and ``grpc_port`` instead of opening a window; the
    URL is printed and the call blocks until interrupted (Ctrl-C returns 0).
    """
    try:
        recording = find_recording(target)
    except FileNotFoundError as err:
        print(f"fourcnet view: {err}", file=sys.stderr)
        return 1
    cmd = viewer_command(recording, web=web, port=port, grpc_port=grpc_port)
    if web:
        print(f"Serving {recording} at {web_viewer_url(port, grpc_port)} (Ctrl-C to stop)")
    try:
        return subprocess.call(cmd)
    except KeyboardInterrupt:
        return 0
    except OSError as err:
        print(
            f"fourcnet view: could not start the rerun viewer ({err}); "
            "is rerun-sdk installed in this environment?",
            file=sys.stderr,
        )
        return 1
