"""Open a trial's rerun recording in the native viewer or serve it to a browser.

``fourcnet view RUN`` calls `view`. The viewer is the ``rerun`` binary shipped inside the
rerun-sdk wheel, run as ``python -m rerun_cli`` so it is found without an activated venv.
"""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path
from urllib.parse import quote

from testbed.core.config import UserError
from testbed.core.signals import Terminated, exit_code, handle_sigterm

RECORDING_NAME = "recording.rrd"  # file a trial writes into its run folder (DESIGN.md)
DEFAULT_WEB_PORT = 9090  # HTTP port of the web viewer
STOP_TIMEOUT_S = 5.0  # seconds the viewer gets to exit on SIGTERM before SIGKILL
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
        raise RecordingDamaged(
            f"{path}: the recording is empty (0 bytes); rerun the trial with recording on"
        )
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


def web_viewer_url(port: int = DEFAULT_WEB_PORT, grpc_port: int | None = None) -> str:
    """Return the browser URL of a web viewer on loopback ``port`` reading gRPC ``grpc_port``
    (default ``port + 1``, as `view` serves it)."""
    grpc_port = port + 1 if grpc_port is None else grpc_port
    source = quote(f"rerun+http://{LOOPBACK}:{grpc_port}/proxy", safe="")
    return f"http://{LOOPBACK}:{port}/?url={source}"


def viewer_command(
    recording: Path,
    *,
    web: bool = False,
    port: int = DEFAULT_WEB_PORT,
    grpc_port: int | None = None,
) -> list[str]:
    """Return the ``rerun`` command line that shows ``recording`` natively or on the web
    (HTTP on ``port``, gRPC on ``grpc_port``, default ``port + 1``)."""
    cmd = [sys.executable, "-m", "rerun_cli"]
    if web:
        cmd += [
            "--web-viewer",
            "--bind",
            LOOPBACK,
            "--web-viewer-port",
            str(port),
            "--port",
            str(port + 1 if grpc_port is None else grpc_port),
        ]
    return [*cmd, str(recording)]


def port_free(port: int, host: str = LOOPBACK) -> bool:
    """Return whether a server can listen on ``host:port`` now (bound and released at once,
    with SO_REUSEADDR as servers use, so only a live listener makes it busy)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        try:
            sock.bind((host, port))
        except OSError:
            return False
    return True


def free_port(host: str = LOOPBACK, avoid: int | None = None) -> int:
    """Return a TCP port the system reports free on ``host`` (never ``avoid``)."""
    while True:
        with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
            sock.bind((host, 0))
            port = int(sock.getsockname()[1])
        if port != avoid:
            return port


def serve_ports(port: int, grpc_port: int | None) -> tuple[int, int]:
    """Return the ``(web, gRPC)`` ports `view` serves on: ``port`` (0 = any free port) and
    ``grpc_port`` (None = ``port + 1``, or any free port when ``port`` is 0)."""
    if port == 0:
        port = free_port()
        if grpc_port is None:
            grpc_port = free_port(avoid=port)
    return port, port + 1 if grpc_port is None else grpc_port


def _group_alive(pgid: int) -> bool:
    """Return whether process group ``pgid`` still has a member."""
    try:
        os.killpg(pgid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


def stop_viewer(proc: subprocess.Popen) -> None:
    """Stop the viewer and everything it started: SIGTERM to its process group (it runs in
    its own session), SIGKILL to what is left after STOP_TIMEOUT_S."""
    try:
        os.killpg(proc.pid, signal.SIGTERM)
    except ProcessLookupError:
        pass
    deadline = time.monotonic() + STOP_TIMEOUT_S
    while time.monotonic() < deadline:
        proc.poll()  # reaps the wrapper so only live members keep the group
        if not _group_alive(proc.pid):
            return
        time.sleep(0.05)
    try:
        os.killpg(proc.pid, signal.SIGKILL)
    except ProcessLookupError:
        pass
    proc.wait()


def has_display() -> bool:
    """Return True when a native window can open: not Linux/BSD, or a display variable is set."""
    if not sys.platform.startswith(("linux", "freebsd", "openbsd")):
        return True
    return any(os.environ.get(v) for v in DISPLAY_VARS)


def _port_taken(port: int, what: str, flag: str) -> str | None:
    """Return the one-line error for a busy ``port`` (``what``: its role), else None."""
    if port_free(port):
        return None
    return (
        f"fourcnet view: port {port} ({what}) on {LOOPBACK} is already in use (another "
        f"`fourcnet view` or rerun viewer?); pick a free one with `{flag} N` (`--port 0` "
        "picks free ports)"
    )


def _failure(line: str) -> bool:
    """Return whether a rerun stderr line reports a failure (it may still exit 0)."""
    return line.startswith("Error:") or "address already in use" in line.lower()


def view(
    target: Path,
    web: bool = False,
    port: int = DEFAULT_WEB_PORT,
    grpc_port: int | None = None,
) -> int:
    """Show a trial recording; return 0, or 2 for a user mistake, or the viewer's failure code.

    target: a run folder holding ``recording.rrd``, or an ``.rrd`` file. web: serve the web
    viewer on 127.0.0.1:``port`` (HTTP; 0 = any free port) and ``grpc_port`` (gRPC, the
    recording's stream; None = ``port + 1``) instead of opening a window; the URL is printed
    and the call blocks until interrupted. Ctrl-C returns 0 and SIGTERM 143, both after
    stopping the viewer and every process it started (`stop_viewer`).

    Returns 2 with a one-line message when there is no recording, an empty or truncated one
    (`check_recording`), a port is not a TCP port or is already taken, or (natively) there is
    no display; a run folder without summary.json is labelled partial and still shown.
    Returns 1 when the viewer fails, even where it exits 0 after printing ``Error: ...``
    (rerun does when it cannot open a window).
    """
    try:
        recording = find_recording(target)
        check_recording(recording)
    except (RecordingNotFound, RecordingDamaged) as err:
        print(f"fourcnet view: {err}", file=sys.stderr)
        return 2
    partial = partial_run(recording)
    if partial is not None:
        print(
            f"fourcnet view: {partial} is a partial run (no summary.json: the trial failed or "
            "was stopped); showing what it recorded",
            file=sys.stderr,
        )
    ports = (("--port", port, 0), ("--grpc-port", grpc_port, 1))
    for name, p, low in ports:
        if p is not None and not low <= int(p) <= 65535:
            print(f"fourcnet view: {name} {p} is not a TCP port; use {low}-65535", file=sys.stderr)
            return 2
    if not web and not has_display():
        print(
            f"fourcnet view: no display to open a window on ({', '.join(DISPLAY_VARS)} are "
            f"unset); run `fourcnet view {target} --web` and open the printed URL in a browser",
            file=sys.stderr,
        )
        return 2
    if web:
        port, grpc_port = serve_ports(int(port), grpc_port)
        if port == grpc_port:
            print(
                f"fourcnet view: --grpc-port {grpc_port} is the web port; use another",
                file=sys.stderr,
            )
            return 2
        for p, what, flag in ((port, "web viewer", "--port"), (grpc_port, "gRPC", "--grpc-port")):
            if not 1 <= p <= 65535:
                print(f"fourcnet view: {flag} {p} is not a TCP port; use 1-65535", file=sys.stderr)
                return 2
            taken = _port_taken(p, what, flag)
            if taken is not None:
                print(taken, file=sys.stderr)
                return 2
    cmd = viewer_command(recording, web=web, port=port, grpc_port=grpc_port)
    previous = handle_sigterm()  # SIGTERM stops the viewer as Ctrl-C does
    try:
        return _run_viewer(cmd, target, recording, web, port, grpc_port)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def _run_viewer(
    cmd: list[str], target: Path, recording: Path, web: bool, port: int, grpc_port: int | None
) -> int:
    """Run the viewer ``cmd`` in its own session until it exits or the user stops it."""
    try:
        proc = subprocess.Popen(
            cmd, stderr=subprocess.PIPE, text=True, errors="replace", start_new_session=True
        )
    except OSError as err:
        print(
            f"fourcnet view: could not start the rerun viewer ({err}); "
            "is rerun-sdk installed in this environment?",
            file=sys.stderr,
        )
        return 1
    error = None
    try:
        if web:
            print(
                f"Serving {recording} at {web_viewer_url(port, grpc_port)} (Ctrl-C to stop)",
                flush=True,
            )
        for line in proc.stderr:  # forwarded as it comes; rerun reports failures here
            sys.stderr.write(line)
            if error is None and _failure(line):
                error = line.strip()
        code = proc.wait()
    except KeyboardInterrupt as exc:
        stop_viewer(proc)
        return exit_code(exc) if isinstance(exc, Terminated) else 0
    finally:
        if proc.poll() is None or _group_alive(proc.pid):
            stop_viewer(proc)
    if code == 0 and error is None:
        return 0
    print(
        f"fourcnet view: the rerun viewer failed (exit code {code}: {error or 'see above'}); "
        f"try `fourcnet view {target} --web`",
        file=sys.stderr,
    )
    return code or 1
