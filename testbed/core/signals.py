"""SIGTERM handled like Ctrl-C: `Terminated`, a KeyboardInterrupt, raised in the main thread.

systemd, ``docker stop``, batch schedulers and supervising scripts stop a process with
SIGTERM. `handle_sigterm` makes it raise `Terminated` in the main thread, so every cleanup
that runs on Ctrl-C (staging folders removed, locks released, recordings closed, finished
work kept) runs on SIGTERM too; the command then exits with `exit_code` (143 for SIGTERM,
130 for Ctrl-C).
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable
from typing import Any


class Terminated(KeyboardInterrupt):
    """The process received SIGTERM (``signum``); handled wherever Ctrl-C is."""

    def __init__(self, signum: int = signal.SIGTERM) -> None:
        super().__init__(f"signal {signal.Signals(signum).name}")
        self.signum = int(signum)


def _raise_terminated(signum: int, frame: Any) -> None:
    raise Terminated(signum)


def handle_sigterm() -> Callable[..., Any] | int | None:
    """Make SIGTERM raise `Terminated` in the main thread; return the previous handler (None
    when called outside the main thread, where Python cannot set handlers)."""
    if threading.current_thread() is not threading.main_thread():
        return None
    return signal.signal(signal.SIGTERM, _raise_terminated)


def exit_code(exc: KeyboardInterrupt) -> int:
    """Return the shell's exit code for an interrupt: 128 + the signal (143 SIGTERM, 130 SIGINT)."""
    return 128 + (exc.signum if isinstance(exc, Terminated) else int(signal.SIGINT))
