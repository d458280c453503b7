"""SIGTERM and Ctrl-C that never land inside a half-written MCAP record.

Python runs a signal handler in the main thread between two bytecodes, so the exception it
raises (KeyboardInterrupt for Ctrl-C; `testbed.core.signals.Terminated` for SIGTERM under
``fourcnet``) can surface inside the MCAP writer while it appends a record, leaving the file
unreadable. Within `deferrable`, each Python-level handler of SIGTERM and SIGINT still runs
and raises what it raises, except inside a `critical` section (a record being written, the
recorder or session being closed), where it runs when the section ends. Handlers that are
not Python functions (the default action, ignored) are left alone; outside the main thread
both context managers do nothing, since Python runs handlers only there.
"""

from __future__ import annotations

import signal
import threading
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

_SIGNALS = (signal.SIGTERM, signal.SIGINT)
_depth = 0
_pending: tuple[Callable[..., Any], int, Any] | None = None


def _main() -> bool:
    return threading.current_thread() is threading.main_thread()


def _deferring(previous: Callable[..., Any]) -> Callable[[int, Any], None]:
    def handler(signum: int, frame: Any) -> None:
        global _pending
        if _depth:
            if _pending is None:
                _pending = (previous, signum, frame)
            return
        previous(signum, frame)

    return handler


@contextmanager
def deferrable() -> Iterator[None]:
    """Within: SIGTERM and SIGINT handlers wait for the end of `critical` sections."""
    if not _main():
        yield
        return
    previous = {}
    for s in _SIGNALS:
        h = signal.getsignal(s)
        if callable(h):
            previous[s] = signal.signal(s, _deferring(h))
    try:
        yield
    finally:
        for s, h in previous.items():
            signal.signal(s, h)


@contextmanager
def critical() -> Iterator[None]:
    """Hold SIGTERM and SIGINT (in the main thread) until the block ends, then handle them."""
    global _depth, _pending
    if not _main():
        yield
        return
    _depth += 1
    try:
        yield
    finally:
        _depth -= 1
        if _depth == 0 and _pending is not None:
            (handler, signum, frame), _pending = _pending, None
            handler(signum, frame)
