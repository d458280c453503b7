"""Open a trial's rerun recording in the native viewer or serve it to a browser.

``fourcnet view RUN`` calls `view`. The viewer is the ``rerun`` binary shipped inside the
rerun-sdk wheel, run as ``python -m rerun_cli`` so it is found without an activated venv.
"""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path
from urllib.parse import quote

from testbed.core.config import UserError

RECORDING_NAME = "recording.rrd"  # file a trial writes into its run folder (DESIGN.md)
DEFAULT_WEB_PORT = 9090  # HTTP port of the web viewer
DEFAULT_GRPC_PORT = 9876  # gRPC port the web viewer streams the recording from
LOOPBACK = "127.0.0.1"  # the web viewer is served to this machine only
DISPLAY_VARS = ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET")  # any one lets a window open


class RecordingNotFound(UserError, FileNotFoundError):
    """The path given to ``fourcnet view`` is neither an .rrd file nor a run folder with one."""


def find_recording(target: Path) -> Path:
    """Return the ``.rrd`` of ``target``: the file itself, or ``recording.rrd`` in a run folder.

    Raises RecordingNotFound (a FileNotFoundError) naming the path looked at and how to get
    a recording there.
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
        raise RecordingNotFound(
            f"no rerun recording at {candidate}{hint}. Pass a trial folder "
            f"(runs/out/<study>/<trial-id>/) or an .rrd file; trials write {RECORDING_NAME} "
            "only when recording is enabled, so rerun the trial with recording on."
        )
    raise RecordingNotFound(
        f"no rerun recording at {candidate}: expected an existing .rrd file or a trial folder "
        f"holding {RECORDING_NAME} (runs/out/<study>/<trial-id>/)."
    )


RRD_MAGIC = b"RRF2"  # an .rrd file begins with it
RRD_FOOTER = b"RRF2FOOT"  # and a finished one ends with this frame (12 bytes) after its manifest


class RecordingDamaged(UserError):
    """The recording given to ``fourcnet view`` is empty, not an .rrd, or cut short."""


def check_recording(path: Path) -> None:
    """Raise RecordingDamaged naming ``path`` when it is empty, not a rerun file (no ``RRF2``
    header) or truncated (no ``RRF2FOOT`` footer: the writer was killed or its disk filled)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        with open(path, "rb") as f:
            head = f.read(len(RRD_MAGIC))
            f.seek(max(0, size - 64))
            tail = f.read()
    except OSError as err:
        raise RecordingDamaged(f"{path}: cannot read the recording ({err.strerror})") from None
    if size == 0:
        raise RecordingDamaged(f"{path}: the recording is empty (0 bytes); rerun the trial with "
                               "recording on")
    if head != RRD_MAGIC:
        raise RecordingDamaged(f"{path}: not a rerun recording (no RRF2 header)")
    if RRD_FOOTER not in tail:
        raise RecordingDamaged(
            f"{path}: the recording is truncated ({size} bytes, no end-of-file footer: its "
            "writer was killed or its disk filled); rerun the trial with recording on"
        )


def partial_run(recording: Path) -> Path | None:
    """Return the run folder of ``recording`` when it is a trial's run folder without a
    summary.json (a failed or stopped trial's partial files), else None."""
    folder = Path(recording).parent
    if (folder / "config.json").is_file() and not (folder / "summary.json").is_file():
        return folder
    return None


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


def has_display() -> bool:
    """Return True when a native window can open: not Linux/BSD, or a display variable is set."""
    if not sys.platform.startswith(("linux", "freebsd", "openbsd")):
        return True
    return any(os.environ.get(v) for v in DISPLAY_VARS)


def view(
    target: Path,
    web: bool = False,
    port: int = DEFAULT_WEB_PORT,
    grpc_port: int = DEFAULT_GRPC_PORT,
) -> int:
    """Show a trial recording; return 0, or 2 for a user mistake, or the viewer's failure code.

    target: a run folder holding ``recording.rrd``, or an ``.rrd`` file. web: serve the web
    viewer on 127.0.0.1:``port`` (HTTP) and ``grpc_port`` instead of opening a window; the
    URL is printed and the call blocks until interrupted (Ctrl-C returns 0). Returns 2 with a
    one-line message when there is no recording, an empty or truncated one (`check_recording`)
    or (natively) no display; a run folder without summary.json is labelled partial and still
    shown. Returns 1 when the
    viewer fails, even where it exits 0 after printing ``Error: ...`` (rerun does when it
    cannot open a window).
    """
    try:
        recording = find_recording(target)
        check_recording(recording)
    except (RecordingNotFound, RecordingDamaged) as err:
        print(f"fourcnet view: {err}", file=sys.stderr)
        return 2
    partial = partial_run(recording)
    if partial is not None:
        print(f"fourcnet view: {partial} is a partial run (no summary.json: the trial failed or "
              "was stopped); showing what it recorded", file=sys.stderr)
    for name, p in (("--port", port), ("grpc port", grpc_port)):
        if not 1 <= int(p) <= 65535:
            print(f"fourcnet view: {name} {p} is not a TCP port; use 1-65535", file=sys.stderr)
            return 2
    if not web and not has_display():
        print(
            f"fourcnet view: no display to open a window on ({', '.join(DISPLAY_VARS)} are "
            f"unset); run `fourcnet view {target} --web` and open the printed URL in a browser",
            file=sys.stderr,
        )
        return 2
    cmd = viewer_command(recording, web=web, port=port, grpc_port=grpc_port)
    if web:
        print(f"Serving {recording} at {web_viewer_url(port, grpc_port)} (Ctrl-C to stop)")
    try:
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, text=True, errors="replace")
    except OSError as err:
        print(
            f"fourcnet view: could not start the rerun viewer ({err}); "
            "is rerun-sdk installed in this environment?",
            file=sys.stderr,
        )
        return 1
    error = None
    try:
        for line in proc.stderr:  # forwarded as it comes; rerun reports failures here
            sys.stderr.write(line)
            if line.startswith("Error:") and error is None:
                error = line.strip()
        code = proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        proc.wait()
        return 0
    if code == 0 and error is None:
        return 0
    print(
        f"fourcnet view: the rerun viewer failed (exit code {code}: {error or 'see above'}); "
        f"try `fourcnet view {target} --web`",
        file=sys.stderr,
    )
    return code or 1
