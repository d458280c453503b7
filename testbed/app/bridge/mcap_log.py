"""MCAP recording of every message the bridge publishes or receives, in ROS 2 encoding.

The file follows the MCAP ``ros2`` profile as rosbag2 writes it: one schema per message type
(encoding ``ros2msg``, the concatenated ``.msg`` definition), one channel per topic and type
(message encoding ``cdr``), each record the exact CDR bytes that crossed the wire. Log time
is simulation time (ns), so a replay lines up with ``/clock``; publish time is the
attachment's wall-clock source timestamp (ns since the Unix epoch).

The writer is chunked (`CHUNK_BYTES`) and `flush` closes the chunk in progress and hands it
to the OS; the server flushes about once a wall second. A process killed outright (SIGKILL,
power aside) thus leaves a file whose complete chunks read back in order with a streaming
reader (`mcap.reader.NonSeekingReader`), only the summary and the last second missing.
SIGTERM and Ctrl-C finish the file (footer, summary) as a normal end does. A write that
fails (a full disk, a lost mount) stops the recording: the file is renamed to
``<name>.partial``, so no unfinished file is left under the final name, and the error names
both paths (`testbed.core.runio.write_error`).
"""

from __future__ import annotations

import threading
from pathlib import Path

from testbed.app.bridge import interrupts, messages
from testbed.core.runio import write_error

CHUNK_BYTES = 256 * 1024
"""Uncompressed size at which a chunk is closed and written, flush or not."""


class McapLog:
    """A thread-safe MCAP writer; `write` may be called from Zenoh callback threads."""

    def __init__(self, path: Path) -> None:
        from mcap.writer import Writer

        self.path = Path(path)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        self._file = open(self.path, "wb")  # noqa: SIM115 - closed in close()
        self._writer = Writer(self._file, chunk_size=CHUNK_BYTES)
        self._writer.start(profile="ros2", library="fourcnet-bridge")
        self._schemas: dict[str, int] = {}
        self._channels: dict[tuple[str, str], int] = {}
        self._sequence: dict[int, int] = {}
        self._lock = threading.Lock()
        self.counts: dict[str, int] = {}
        """Messages written per topic."""
        self.closed = False
        self.error: Exception | None = None
        """The error of a failed write; `flush` raises it in the caller's thread."""

    def _channel(self, topic: str, ros_type: str) -> int:
        key = (topic, ros_type)
        if key not in self._channels:
            if ros_type not in self._schemas:
                self._schemas[ros_type] = self._writer.register_schema(
                    name=ros_type, encoding="ros2msg", data=messages.msgdef(ros_type).encode()
                )
            self._channels[key] = self._writer.register_channel(
                topic=topic, message_encoding="cdr", schema_id=self._schemas[ros_type]
            )
        return self._channels[key]

    def write(
        self, topic: str, ros_type: str, data: bytes, log_time_ns: int, publish_time_ns: int
    ) -> None:
        """Append one CDR message of ``ros_type`` on ``topic`` (no-op once closed)."""
        with interrupts.critical(), self._lock:
            if self.closed:
                return
            try:
                cid = self._channel(topic, ros_type)
                seq = self._sequence.get(cid, 0) + 1
                self._sequence[cid] = seq
                self._writer.add_message(
                    channel_id=cid,
                    log_time=int(log_time_ns),
                    data=bytes(data),
                    publish_time=int(publish_time_ns),
                    sequence=seq,
                )
            except OSError as exc:
                raise self._failed(exc) from None
            self.counts[topic] = self.counts.get(topic, 0) + 1

    def flush(self) -> None:
        """Close the chunk in progress and hand everything written so far to the OS; raise
        the error of a write that failed, in whichever thread it happened."""
        with interrupts.critical(), self._lock:
            if self.error is not None:
                raise self.error
            if not self.closed:
                try:
                    self._writer.flush()
                except OSError as exc:
                    raise self._failed(exc) from None

    def close(self) -> None:
        """Write the summary and close the file (idempotent)."""
        with interrupts.critical(), self._lock:
            if self.closed:
                return
            self.closed = True
            try:
                self._writer.finish()
            except OSError as exc:
                raise self._failed(exc) from None
            finally:
                self._file.close()

    def _failed(self, exc: OSError) -> Exception:
        """Stop recording after a failed write: close the file, move it to ``.partial`` and
        return the one-line error naming both paths (the OSError itself if not an IO fault
        that `write_error` knows)."""
        self.closed = True
        try:
            self._file.close()
        except OSError:
            pass  # what the OS could not take is lost; the chunks before it are on disk
        partial = self.path.with_name(self.path.name + ".partial")
        try:
            self.path.replace(partial)
        except OSError:
            partial = self.path
        err = write_error(exc, self.path)
        if err is None:
            self.error = exc
        else:
            self.error = type(err)(f"{err}; the recording up to the failed write is kept in "
                                   f"{partial}")
        return self.error
