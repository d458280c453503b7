"""Run folders: staged and atomic, locked, never clobbered; atomic files; append-only metrics.

A trial writes ``runs/out/<study>/<trial-id>/``: ``config.json``, ``metrics.jsonl`` as it goes,
``recording.rrd`` (when recording) and ``summary.json`` last. Everything is written into a
hidden staging folder beside it (``<study>/.tmp-<trial-id>-<pid>-<hex>/``) that `StagedRun`
moves into place only when the trial is complete, so a folder named after a trial holds a
whole trial, or (after a failed run) its partial files without a summary, or does not exist: a
folder with a valid ``summary.json`` is complete and a batch rerun skips it. An existing
complete run is refused unless ``overwrite``; then the old folder is swapped out only at the
end (a killed rerun leaves it intact). A writer holds
``<study>/.<trial-id>.lock`` (``fcntl.flock``, released by the kernel when the process dies),
so a second writer of the same trial is refused instead of racing it (the file is removed when
the writer is done); staging folders left by killed writers are deleted by the next writer
that takes the lock.

Every file that must never be seen half-written (summaries, sidecars, manifests, study
reports) goes through `write_bytes_atomic` or its text and JSON forms: a temporary file in the
same folder, flushed and fsynced once, given the default file mode, then renamed over the
target. This module does not import numpy (study workers import it before their thread
limits are set); it converts numpy values only when numpy is loaded.
"""

from __future__ import annotations

import ctypes
import errno
import fcntl
import glob
import hashlib
import json
import math
import os
import re
import secrets
import shutil
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import IO, Any

from testbed.core.config import RunFailed, UserError

SUMMARY = "summary.json"  # written last: its presence (valid JSON) marks a complete run
STAGING_PREFIX = ".tmp-"  # staging folders: .tmp-<trial-id>-<pid>-<hex>; hidden, never complete
_RENAME_EXCHANGE = 2  # linux/fs.h: swap two paths atomically (renameat2)
_AT_FDCWD = -100


class OutputError(UserError):
    """An output folder is complete already, being written by another process, or not
    writable; the message names the folder and what to do instead."""


class OutputFull(RunFailed):
    """A write failed because the device is full or the quota is spent (ENOSPC, EDQUOT); the
    message names the path. Nothing half-written is left under a final name."""


_FULL = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "disk quota exceeded"}
_DENIED = {
    errno.EROFS: "read-only file system",
    errno.EACCES: "permission denied",
    errno.EPERM: "operation not permitted",
}


def write_error(exc: BaseException, path: Path | str | None = None) -> Exception | None:
    """Return the one-line error of a failed write, or None for any other error: an OSError,
    or another library's error whose message ends in ``(os error N)``.

    ENOSPC and EDQUOT give `OutputFull` (a run that could not finish, exit 1); EROFS, EACCES
    and EPERM give `OutputError` (an output path the user has to change, exit 2). The message
    names the path (the OSError's own file name where it has one, else ``path``).
    """
    code = exc.errno if isinstance(exc, OSError) else None
    if code is None:  # Rust libraries (safetensors, rerun) say "... (os error 28)"
        found = re.search(r"\(os error (\d+)\)", str(exc))
        code = int(found.group(1)) if found else None
    if code not in _FULL.keys() | _DENIED.keys():
        return None
    where = getattr(exc, "filename", None)
    where = where if where is not None else path
    where = f"{where}: " if where is not None else ""
    if code in _FULL:
        return OutputFull(f"{where}{_FULL[code]} ({errno.errorcode[code]}); free some "
                          "space or pick another output folder (--out), then rerun")
    return OutputError(f"{where}cannot write: {_DENIED[code]} "
                       f"({errno.errorcode[code]}); pick a writable output folder (--out)")


@contextmanager
def writing(path: Path | str | None) -> Iterator[None]:
    """Turn an OSError of a full, read-only or forbidden output inside the block into
    `write_error`'s one-line error naming ``path``; other errors pass unchanged."""
    try:
        yield
    except Exception as exc:
        err = write_error(exc, path)
        if err is None:
            raise
        raise err from None


def _jsonable(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, list | tuple):
        return [_jsonable(v) for v in x]
    np = sys.modules.get("numpy")  # a numpy value exists only once numpy is imported
    if np is not None and isinstance(x, np.ndarray | np.generic):
        return _jsonable(x.tolist())
    if isinstance(x, float) and not math.isfinite(x):
        return None  # JSON has no NaN/inf; null means "not defined" (e.g. VTS with no path)
    if isinstance(x, Path):
        return str(x)
    return x


def sha256_file(path: Path) -> str:
    """Return the hex sha256 of a file's bytes (datasets, weights)."""
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            h.update(block)
    return h.hexdigest()


def _umask() -> int:
    """Return the process umask (read from /proc where possible: setting it is not atomic)."""
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith("Umask:"):
                return int(line.split()[1], 8)
    except (OSError, ValueError, IndexError):
        pass
    old = os.umask(0o022)
    os.umask(old)
    return old


def default_file_mode() -> int:
    """Return the mode ``open()`` gives a new file (0o666 less the umask; usually 0o644)."""
    return 0o666 & ~_umask()


def give_default_mode(path: Path) -> None:
    """Set ``path`` to the default file mode: ``tempfile.mkstemp`` creates files 0600, which
    would leave atomically written results unreadable to the user's group."""
    os.chmod(path, default_file_mode())


def write_bytes_atomic(path: Path, data: bytes) -> None:
    """Write ``data`` to ``path`` so that it is never seen half-written (creating the folder).

    The bytes go to a temporary file ``.<name>.<random>.tmp`` in the same folder, are
    flushed and fsynced, get the default file mode (0o666 less the umask, like any file
    ``open()`` creates) and are renamed over ``path``. On any error the temporary file is
    removed and ``path`` is as it was.
    """
    path = Path(path)
    with writing(path):
        path.parent.mkdir(parents=True, exist_ok=True)
        fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.", suffix=".tmp")
        try:
            with os.fdopen(fd, "wb") as f:
                f.write(data)
                f.flush()
                os.fsync(f.fileno())
            give_default_mode(Path(tmp))
            os.replace(tmp, path)
        except BaseException:
            Path(tmp).unlink(missing_ok=True)
            raise


def write_text_atomic(path: Path, text: str) -> None:
    """Write ``text`` (UTF-8) to ``path`` with `write_bytes_atomic`."""
    write_bytes_atomic(path, text.encode())


def write_json_atomic(path: Path, data: Any, indent: int = 2) -> None:
    """Write ``data`` as JSON (sorted keys, ``indent`` spaces, a final newline) to ``path``
    with `write_bytes_atomic`. numpy values become lists and numbers, paths strings, and
    non-finite floats null."""
    text = json.dumps(_jsonable(data), indent=indent, sort_keys=True) + "\n"
    write_bytes_atomic(path, text.encode())


def ensure_dir(path: Path, what: str) -> Path:
    """Return ``path`` after creating it (with parents); raise OutputError naming ``what``
    (e.g. ``--out``) when it cannot be created or written."""
    path = Path(path)
    try:
        path.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        if isinstance(write_error(exc), OutputFull):
            raise OutputFull(f"{what} {path}: cannot create the folder ({exc.strerror}); free "
                             "some space or pick another output folder") from None
        raise OutputError(
            f"{what} {path}: cannot create the folder ({exc.strerror}); pick a writable path"
        ) from None
    if not os.access(path, os.W_OK | os.X_OK):
        raise OutputError(f"{what} {path}: folder is not writable; pick a writable path")
    return path


def missing_dirs(path: Path) -> list[Path]:
    """Return the folders `ensure_dir` would create for ``path``, innermost first."""
    out, p = [], Path(path).absolute()
    while not p.exists() and p != p.parent:
        out.append(p)
        p = p.parent
    return out


def remove_empty(dirs: list[Path]) -> None:
    """Remove the folders of `missing_dirs` (innermost first) that are still empty."""
    for d in dirs:
        try:
            d.rmdir()
        except OSError:
            return  # not empty (or gone): leave it and its parents


class MetricsLog:
    """Append-only JSON-lines log, flushed per line so a crash keeps what was written."""

    def __init__(self, path: Path) -> None:
        self.path = Path(path)
        with writing(self.path):
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._f = open(self.path, "w")  # noqa: SIM115 - closed in close()

    def write(self, row: dict[str, Any]) -> None:
        """Append one row (`OutputFull` or `OutputError` naming the file when it fails)."""
        with writing(self.path):
            self._f.write(json.dumps(_jsonable(row), sort_keys=True) + "\n")
            self._f.flush()

    def close(self) -> None:
        """Close the file (idempotent; a failed flush of a failed run is not raised again)."""
        if not self._f.closed:
            try:
                self._f.close()
            except OSError:
                pass  # the write that failed already raised


def is_complete(run_dir: Path) -> bool:
    """Return True when ``run_dir`` holds a finished trial: a valid ``summary.json`` (a JSON
    object) in a folder that is not a hidden staging folder."""
    run_dir = Path(run_dir)
    if run_dir.name.startswith("."):
        return False
    try:
        return isinstance(json.loads((run_dir / SUMMARY).read_text()), dict)
    except (OSError, ValueError):
        return False


def refuse_complete(run_dir: Path) -> None:
    """Raise OutputError when ``run_dir`` already holds a complete run."""
    if is_complete(run_dir):
        raise OutputError(
            f"run {run_dir} is already complete; use --overwrite to replace it (the old "
            "folder stays until the new run finishes) or another --out/--study"
        )


def _busy(final: Path, lock: Path) -> OutputError:
    """Return the error for a run folder that another process is writing."""
    try:
        holder = lock.read_text().strip() or "another process"
    except OSError:
        holder = "another process"
    return OutputError(
        f"run {final} is being written by {holder}; wait for it to finish or use another "
        "--out/--study"
    )


def check_run_folder(final: Path, overwrite: bool = False) -> None:
    """Raise OutputError now where `StagedRun` would refuse ``final`` later: it holds a
    complete run (and not ``overwrite``), or another process is writing it. (A fast check
    before an expensive setup; `StagedRun` decides under the lock.)"""
    final = Path(final)
    if not overwrite:
        refuse_complete(final)
    lock = final.parent / f".{final.name}.lock"
    try:
        f = open(lock)  # noqa: SIM115 - closed below; opening never creates it
    except OSError:
        return  # no writer has the lock file
    with f:
        try:
            fcntl.flock(f.fileno(), fcntl.LOCK_SH | fcntl.LOCK_NB)
        except BlockingIOError:
            raise _busy(final, lock) from None


def _exchange(a: Path, b: Path) -> bool:
    """Swap paths ``a`` and ``b`` atomically (Linux renameat2); return False if unsupported."""
    try:
        fn = ctypes.CDLL(None, use_errno=True).renameat2
    except (AttributeError, OSError):
        return False
    fn.argtypes = [ctypes.c_int, ctypes.c_char_p, ctypes.c_int, ctypes.c_char_p, ctypes.c_uint]
    rc = fn(_AT_FDCWD, os.fsencode(a), _AT_FDCWD, os.fsencode(b), _RENAME_EXCHANGE)
    if rc == 0:
        return True
    err = ctypes.get_errno()
    if err in (errno.ENOSYS, errno.EINVAL, errno.ENOTSUP):
        return False  # kernel or file system without RENAME_EXCHANGE
    raise OSError(err, os.strerror(err), str(b))


class StagedRun:
    """A run folder being written: lock, refuse-or-overwrite, stage, then commit.

    ``with StagedRun(final, overwrite) as stage:`` takes ``.<name>.lock`` beside ``final``
    (OutputError if another process holds it), deletes staging folders of dead writers,
    refuses a complete ``final`` unless ``overwrite``, and yields a fresh staging folder
    ``.tmp-<name>-<pid>-<hex>/`` to write into. `commit` moves the staging folder to ``final``
    (swapping out an old folder atomically, then deleting it). Leaving the block without a
    commit leaves an existing ``final`` as it was and deletes the staging folder; after an
    ordinary exception (not an interrupt, not a failed write) with no ``final`` yet, the partial
    files move there for diagnosis, without a summary, so the folder is not complete.
    """

    def __init__(self, final: Path, overwrite: bool = False) -> None:
        self.final = Path(final)
        self.overwrite = overwrite
        self.stage: Path | None = None
        self._lock: IO[str] | None = None
        self.committed = False

    @property
    def lock_path(self) -> Path:
        """Return the lock file of this run folder."""
        return self.final.parent / f".{self.final.name}.lock"

    def __enter__(self) -> Path:
        parent = ensure_dir(self.final.parent, "run folder")
        with writing(self.lock_path):
            self._lock = self._acquire()
        try:
            with writing(self.lock_path):
                fd = self._lock.fileno()
                os.ftruncate(fd, 0)
                os.pwrite(fd, f"pid {os.getpid()}\n".encode(), 0)  # unbuffered: close cannot fail
            self.remove_stale()
            if not self.overwrite:
                refuse_complete(self.final)
            tag = f"{os.getpid()}-{secrets.token_hex(4)}"
            self.stage = parent / f"{STAGING_PREFIX}{self.final.name}-{tag}"
            with writing(self.stage):
                self.stage.mkdir()
        except BaseException:
            self._release()
            raise
        return self.stage

    def _acquire(self) -> IO[str]:
        """Return the open lock file, locked; raise OutputError if another process holds it."""
        while True:
            f = open(self.lock_path, "a+")  # noqa: SIM115 - closed in _release
            try:
                fcntl.flock(f.fileno(), fcntl.LOCK_EX | fcntl.LOCK_NB)
            except BlockingIOError:
                f.close()
                raise _busy(self.final, self.lock_path) from None
            try:
                same = os.stat(self.lock_path).st_ino == os.fstat(f.fileno()).st_ino
            except FileNotFoundError:
                same = False
            if same:
                return f
            f.close()  # the holder removed the file as we opened it: lock the new one

    def remove_stale(self) -> None:
        """Delete this run's staging folders left by killed writers (the lock is ours, so no
        live process is writing them)."""
        prefix = f"{STAGING_PREFIX}{self.final.name}-"
        ours = re.compile(r"(old-)?\d+(-[0-9a-f]{8})?")  # not a longer trial id beginning so
        for p in self.final.parent.glob(f"{glob.escape(prefix)}*"):
            if ours.fullmatch(p.name[len(prefix) :]):
                shutil.rmtree(p, ignore_errors=True)

    def commit(self) -> Path:
        """Return the final folder after moving the complete staging folder into place."""
        if self.stage is None:
            raise RuntimeError("StagedRun.commit outside its with-block")
        if self.final.exists() and not self.overwrite:
            refuse_complete(self.final)  # appeared during the run: only a non-locking writer
        if self.final.exists():
            if not _exchange(self.stage, self.final):
                old = self.final.with_name(f"{STAGING_PREFIX}{self.final.name}-old-{os.getpid()}")
                os.replace(self.final, old)
                os.replace(self.stage, self.final)
                self.stage = old
            shutil.rmtree(self.stage, ignore_errors=True)  # now the old run
        else:
            os.replace(self.stage, self.final)
        self.stage = None
        self.committed = True
        return self.final

    def _release(self) -> None:
        if self._lock is not None:
            # Unlink while still holding the lock; a process that opened the old file checks
            # the inode after locking and retries (see _acquire).
            self.lock_path.unlink(missing_ok=True)
            try:
                self._lock.close()  # closing the descriptor releases the flock
            except OSError:
                pass  # nothing buffered is lost: the pid line was written unbuffered
            self._lock = None

    def __exit__(self, exc_type, exc, tb) -> None:
        try:
            if self.stage is not None:
                failed = exc_type is not None and issubclass(exc_type, Exception)
                # A failed write leaves nothing half-written under the final name.
                io = write_error(exc) is not None if isinstance(exc, OSError) else False
                io = io or isinstance(exc, OutputFull | OutputError)
                if failed and not io and not self.final.exists():
                    # A failed run (not an interrupt) keeps its partial files for diagnosis
                    # where that replaces nothing; without a summary it is never complete.
                    (self.stage / SUMMARY).unlink(missing_ok=True)
                    os.replace(self.stage, self.final)
                else:
                    shutil.rmtree(self.stage, ignore_errors=True)
                self.stage = None
        finally:
            self._release()
