"""Screenshots of the web viewer, checked to show the viewer with its maps: `make screenshots`.

For each figure it runs a short trial (``fourcnet run``), serves its recording with
``fourcnet view --web --port 0`` (free ports), loads the page in headless Chromium driven
over the DevTools protocol (``--remote-debugging-pipe``: no extra Python package), captures
the page every few seconds until two captures in a row look rendered, and writes the PNG::

    .venv/bin/python tools/screenshots.py            # both figures into docs/figures/
    .venv/bin/python tools/screenshots.py --only viewer_hilly4

A capture counts as rendered (`rendered`) when it has many distinct colours (the loading
screen and a blank page have a few hundred at most) and the maps column on the right shows
map greys (empty panels are black); the page has settled when the next capture is the same
(mean change under MAX_CHANGE grey levels: the recording has finished streaming in).
Exit code 1 (one line naming the figure and the measures) when a figure never renders
within ``--timeout`` seconds; 2 when Chromium is missing.
"""

from __future__ import annotations

import argparse
import base64
import fcntl
import io
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
from PIL import Image

ROOT = Path(__file__).resolve().parents[1]
FOURCNET = Path(sys.executable).parent / "fourcnet"
WIDTH, HEIGHT = 1600, 1000  # px, the page's viewport
FIGURES = {  # name: `fourcnet run` flags (short trials: each ends on its energy budget)
    "viewer_default": [],
    "viewer_hilly4": ["--world", "hilly-garden", "--robots", "4"],
}
MAX_TIME = "120"  # s simulated at most per trial
MIN_COLOURS = 600  # distinct colours (5 bits per channel) of a rendered viewer
MIN_MAP_SHARE = 0.10  # share of the maps column in map greys (about 1 % while loading)
MAX_CHANGE = 1.0  # mean grey-level change between two captures of a settled page
CHROMIUM_FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--remote-debugging-pipe",
)


def colours(img: np.ndarray) -> int:
    """Return the number of distinct colours of an ``[H, W, 3]`` image at 5 bits per channel."""
    q = (img[..., :3] // 8).astype(np.int32)
    return len(np.unique(q[..., 0] << 10 | q[..., 1] << 5 | q[..., 2]))


def map_share(img: np.ndarray) -> float:
    """Return the share of the maps column (the right 40 %, above the time panel) in map
    greys: neutral pixels between black and white, which the viewer's own chrome (white or
    near-black) and empty panels (black) lack."""
    h, w = img.shape[:2]
    part = img[: h - h // 8, int(w * 0.6) :, :3].astype(np.int16)
    grey, spread = part.mean(-1), part.max(-1) - part.min(-1)
    return float(((grey > 40) & (grey < 215) & (spread < 20)).mean())


def rendered(img: np.ndarray) -> tuple[bool, str]:
    """Return whether a capture shows the loaded viewer with its maps, and the measures."""
    n, share = colours(img), map_share(img)
    ok = n >= MIN_COLOURS and share >= MIN_MAP_SHARE
    return ok, (
        f"{n} colours (need {MIN_COLOURS}), maps column {share:.0%} map greys "
        f"(need {MIN_MAP_SHARE:.0%})"
    )


class Chromium:
    """Headless Chromium driven over the DevTools protocol on a pipe (fds 3 and 4)."""

    def __init__(self, exe: str, profile: Path) -> None:
        to_child, self._write = os.pipe()
        self._read, from_child = os.pipe()

        def fds() -> None:  # in the child: its command pipe as fd 3, its replies as fd 4
            high = [fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_child, from_child)]
            os.dup2(high[0], 3)
            os.dup2(high[1], 4)

        self.proc = subprocess.Popen(
            [
                exe,
                *CHROMIUM_FLAGS,
                f"--user-data-dir={profile}",
                f"--window-size={WIDTH},{HEIGHT}",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            preexec_fn=fds,
            pass_fds=(to_child, from_child, 3, 4),  # 3, 4: made by fds()
            start_new_session=True,
        )
        os.close(to_child)
        os.close(from_child)
        self._buf = b""
        self._id = 0
        self.session: str | None = None

    def call(self, method: str, timeout: float = 60.0, **params) -> dict:
        """Send one command (to the attached page once there is one); return its result."""
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params}
        if self.session is not None and not method.startswith("Target."):
            msg["sessionId"] = self.session
        os.write(self._write, json.dumps(msg).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            while b"\0" in self._buf:
                raw, self._buf = self._buf.split(b"\0", 1)
                reply = json.loads(raw)
                if reply.get("id") == self._id:
                    if "error" in reply:
                        raise RuntimeError(f"{method}: {reply['error']}")
                    return reply["result"]
            chunk = os.read(self._read, 1 << 20)
            if not chunk:
                raise RuntimeError(f"Chromium exited during {method}")
            self._buf += chunk
        raise TimeoutError(f"{method} got no reply in {timeout:.0f} s")

    def open(self, url: str) -> None:
        """Open ``url`` in a new page of WIDTH x HEIGHT and attach to it."""
        target = self.call("Target.createTarget", url="about:blank")["targetId"]
        self.session = self.call("Target.attachToTarget", targetId=target, flatten=True)[
            "sessionId"
        ]
        self.call(
            "Emulation.setDeviceMetricsOverride",
            width=WIDTH,
            height=HEIGHT,
            deviceScaleFactor=1,
            mobile=False,
        )
        # The native viewer's default dark theme (a headless page would otherwise be light).
        self.call(
            "Emulation.setEmulatedMedia",
            features=[{"name": "prefers-color-scheme", "value": "dark"}],
        )
        self.call("Page.navigate", url=url)

    def capture(self) -> bytes:
        """Return the page as PNG bytes."""
        return base64.b64decode(self.call("Page.captureScreenshot", format="png")["data"])

    def close(self) -> None:
        for fd in (self._write, self._read):
            os.close(fd)
        try:
            os.killpg(self.proc.pid, signal.SIGTERM)
            self.proc.wait(timeout=10)
        except (ProcessLookupError, subprocess.TimeoutExpired):
            os.killpg(self.proc.pid, signal.SIGKILL)
            self.proc.wait()


def run_trial(out: Path, flags: list[str]) -> Path:
    """Run one trial into ``out``; return its run folder."""
    cmd = [
        str(FOURCNET),
        "run",
        *flags,
        "--max-time",
        MAX_TIME,
        "--out",
        str(out),
        "--no-progress",
        "--overwrite",
    ]
    done = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if done.returncode != 0:
        raise SystemExit(f"screenshots: `{' '.join(cmd)}` failed: {done.stderr.strip()[-400:]}")
    (summary,) = out.glob("*/*/summary.json")
    return summary.parent


def serve(run: Path) -> tuple[subprocess.Popen, str]:
    """Start ``fourcnet view RUN --web`` on free ports; return it and the URL it serves."""
    proc = subprocess.Popen(
        [str(FOURCNET), "view", str(run), "--web", "--port", "0"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
    )
    line = proc.stdout.readline()
    match = re.search(r"(http://\S+)", line)
    if match is None:
        proc.terminate()
        raise SystemExit(f"screenshots: `fourcnet view {run} --web` printed no URL: {line!r}")
    return proc, match.group(1)


def shoot(exe: str, url: str, dest: Path, timeout: float, verbose: bool = False) -> str:
    """Save the capture of ``url`` once it is rendered and settled to ``dest``; return its
    measures. Raises TimeoutError with the last measures when it never is."""
    with tempfile.TemporaryDirectory(prefix="fourcnet-chromium-") as profile:
        browser = Chromium(exe, Path(profile))
        try:
            browser.open(url)
            deadline, last, before = time.monotonic() + timeout, "nothing captured", None
            while time.monotonic() < deadline:
                time.sleep(3.0)
                png = browser.capture()
                img = np.asarray(Image.open(io.BytesIO(png)).convert("RGB")).astype(np.float32)
                ok, last = rendered(img)
                change = None if before is None else float(np.abs(img - before).mean())
                if ok and change is not None and change < MAX_CHANGE:
                    dest.write_bytes(png)
                    return f"{last}, {change:.2f} grey levels changed since the capture before"
                if verbose:
                    print(f"  {last}, change {change}", file=sys.stderr, flush=True)
                    dest.with_suffix(".last.png").write_bytes(png)
                before = img if ok else None
            raise TimeoutError(last)
        finally:
            browser.close()


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "figures")
    parser.add_argument("--only", choices=sorted(FIGURES), action="append")
    parser.add_argument("--chromium", default=shutil.which("chromium") or "/usr/bin/chromium")
    parser.add_argument("--timeout", type=float, default=240.0, help="s per figure to render")
    parser.add_argument("--verbose", action="store_true", help="print every capture's measures")
    args = parser.parse_args(argv)
    if not Path(args.chromium).is_file():
        print(
            f"screenshots: no Chromium at {args.chromium}; install it (Debian: apt-get "
            "install chromium) or pass --chromium PATH",
            file=sys.stderr,
        )
        return 2
    args.out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="fourcnet-screens-") as tmp:
        for name in args.only or FIGURES:
            t0 = time.monotonic()
            run = run_trial(Path(tmp) / name, FIGURES[name])
            viewer, url = serve(run)
            dest = args.out / f"{name}.png"
            try:
                measures = shoot(args.chromium, url, dest, args.timeout, args.verbose)
            except TimeoutError as err:
                print(
                    f"screenshots: {name}: the viewer did not render in {args.timeout:.0f} s "
                    f"({err})",
                    file=sys.stderr,
                )
                return 1
            finally:
                viewer.send_signal(signal.SIGTERM)
                viewer.wait(timeout=30)
            print(
                f"{dest.relative_to(ROOT) if dest.is_relative_to(ROOT) else dest}: {measures}"
                f", {time.monotonic() - t0:.0f} s"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
