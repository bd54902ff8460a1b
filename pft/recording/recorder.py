"""The recorder a service feeds every message it sends and receives (:class:`Recorder`).

A service calls :meth:`Recorder.put` with a :class:`Track` (the topic, its ROS 2 type, and how
the pft payload becomes that message) and the payload as it travels on the bus. ``put`` only
stamps the payload with the time of reception and appends it to a bounded queue: it never
blocks, never converts, never touches the disk, so the control loop's timing does not depend
on the recording. A background thread takes the queue in order, converts each payload
(``Track.convert``), CDR-encodes it and writes it with :class:`pft.recording.writer.McapWriter`.

When the queue is full (the disk stalled, or more messages than the writer can keep up with)
the payload is dropped and counted (:attr:`Recorder.dropped`): the first drop is logged at
once, the total when the recording closes, and the count is written into the bag's
``custom_data`` (``pft_dropped``). A payload that fails to convert is counted the same way
(:attr:`Recorder.failed`, ``pft_failed``) and its first reason logged.

Log times are wall-clock nanoseconds since the Unix epoch, read from a monotonic clock
anchored to the wall clock when the recorder starts, and taken under the same lock as the
enqueueing: they never go backwards, and the file holds the messages in log-time order.
"""

from __future__ import annotations

import collections
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

from pft.recording import layout
from pft.recording.errors import RecordingError
from pft.recording.writer import CHUNK_SIZE, FLUSH_PERIOD, McapWriter, WriterStats

QUEUE_SIZE: Final = 8192
"""Payloads waiting to be written, at most; one more is dropped (about 80 s of a 50 Hz loop's
state, command and status)."""

CLOSE_TIMEOUT: Final = 10.0
"""Longest :meth:`Recorder.close` waits for the queue to be written [s]."""

log = logging.getLogger("pft.recording")


@dataclass(frozen=True)
class Track:
    """One recorded topic and how a payload becomes its message.

    Attributes:
        topic: the ROS 2 topic, e.g. ``/joint_states``.
        msgtype: its type, e.g. ``sensor_msgs/msg/JointState``.
        convert: the payload as a ``rosbags`` message of ``msgtype`` (called in the writer's
            thread; raising an exception or returning None skips the payload and counts it
            as failed); None when the payload is that message already. A ``bytes`` result is
            taken as the CDR-encoded message.
        qos: what the topic's publisher offers.
    """

    topic: str
    msgtype: str
    convert: Callable[[Any], Any] | None = None
    qos: layout.Qos = layout.RELIABLE


@dataclass(frozen=True)
class RecordingSummary:
    """What a closed recording holds.

    Attributes:
        path: the file.
        messages: messages written.
        counts: messages per topic.
        dropped: payloads dropped because the queue was full.
        failed: payloads that did not convert.
        duration_s: from the first message to the last [s].
        closed: the file got its summary (False: the writer failed or did not finish in time).
    """

    path: Path
    messages: int
    counts: dict[str, int]
    dropped: int
    failed: int
    duration_s: float
    closed: bool

    def line(self) -> str:
        """One line for a log or a terminal."""
        lost = f", {self.dropped} dropped" if self.dropped else ""
        bad = f", {self.failed} not converted" if self.failed else ""
        return (
            f"recorded {self.messages} messages on {len(self.counts)} topics over "
            f"{self.duration_s:.1f} s to {self.path}{lost}{bad}"
        )


class Recorder:
    """Records payloads to an MCAP file from any thread, written by a background thread.

    Args:
        path: the ``.mcap`` file (its folder is created; an existing file is replaced).
        custom_data: key-value pairs for the bag's ``custom_data`` (e.g. the robot's name).
        queue_size: see :data:`QUEUE_SIZE`.
        chunk_size: see :data:`pft.recording.writer.CHUNK_SIZE` [bytes].
        flush_period: see :data:`pft.recording.writer.FLUSH_PERIOD` [s].
        typestore: the ``rosbags`` type store (default: Jazzy's).

    Raises:
        RecordingError: the file cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        custom_data: dict[str, str] | None = None,
        queue_size: int = QUEUE_SIZE,
        chunk_size: int = CHUNK_SIZE,
        flush_period: float = FLUSH_PERIOD,
        typestore: Any = None,
    ) -> None:
        self.path = Path(path)
        self._writer = McapWriter(
            path,
            custom_data=custom_data,
            chunk_size=chunk_size,
            flush_period=flush_period,
            typestore=typestore,
        )
        self._queue: collections.deque[tuple[Track, Any, int]] = collections.deque()
        self._queue_size = int(queue_size)
        self._lock = threading.Lock()
        self._wake = threading.Event()
        self._closing = threading.Event()
        self._done = threading.Event()
        self._wall0 = time.time_ns()
        self._mono0 = time.monotonic_ns()
        self._last_ns = 0
        self.dropped = 0
        """Payloads dropped because the queue was full."""
        self.failed = 0
        """Payloads that did not convert."""
        self.error: str | None = None
        """Why the writer stopped (a disk error), or None."""
        self._stats = WriterStats()
        self._closed_ok = False
        self._thread = threading.Thread(target=self._run, name="pft-recorder", daemon=True)
        self._thread.start()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def now_ns(self) -> int:
        """The recorder's clock: wall-clock ns since the epoch, never going backwards."""
        return self._wall0 + (time.monotonic_ns() - self._mono0)

    def put(self, track: Track, payload: Any, log_time_ns: int | None = None) -> bool:
        """Queue ``payload`` for ``track``; never blocks.

        Args:
            track: the topic.
            payload: what ``track.convert`` takes (the bytes as they travel on the bus).
            log_time_ns: the time of reception [ns since the epoch]; None: now. A time before
                the last one queued is raised to it, so log times never go backwards.

        Returns:
            False when the payload was dropped (the queue full, or the recorder closing).
        """
        with self._lock:
            if self._closing.is_set():
                return False
            full = len(self._queue) >= self._queue_size
            if full:
                self.dropped += 1
            else:
                stamp = self.now_ns() if log_time_ns is None else int(log_time_ns)
                stamp = max(stamp, self._last_ns)
                self._last_ns = stamp
                self._queue.append((track, payload, stamp))
            first_drop = full and self.dropped == 1
        if first_drop:
            log.warning(
                "recording %s: queue full (%d payloads), dropping until the writer catches up",
                self.path,
                self._queue_size,
            )
        if full:
            return False
        self._wake.set()
        return True

    def _take(self) -> list[tuple[Track, Any, int]]:
        with self._lock:
            items = list(self._queue)
            self._queue.clear()
        return items

    def _write(self, track: Track, payload: Any, stamp: int) -> None:
        w = self._writer
        if not w.has_topic(track.topic):
            w.add_topic(track.topic, track.msgtype, track.qos)
        try:
            message = payload if track.convert is None else track.convert(payload)
        except Exception as exc:  # a payload from the bus that does not convert: counted
            message = None
            reason = f"{type(exc).__name__}: {exc}"
        else:
            reason = "nothing to record"
        if message is None:
            self.failed += 1
            if self.failed == 1:
                log.warning("recording %s: %s not recorded: %s", self.path, track.topic, reason)
            return
        if isinstance(message, bytes | bytearray | memoryview):
            w.write(track.topic, bytes(message), stamp)
        else:
            w.write_message(track.topic, message, stamp)

    def _run(self) -> None:
        try:
            while True:
                self._wake.wait(min(0.25, self._writer.flush_period / 4))
                self._wake.clear()
                closing = self._closing.is_set()
                for track, payload, stamp in self._take():
                    if self.error is None:
                        self._write(track, payload, stamp)
                if self.error is None:
                    self._writer.maybe_flush()
                if closing and not self._queue:
                    break
        except RecordingError as exc:
            self.error = str(exc)
            log.error("recording stopped: %s", exc)
        except Exception as exc:  # never let the recorder take the service down silently
            self.error = f"{self.path}: {type(exc).__name__}: {exc}"
            log.error("recording stopped: %s", self.error)
        finally:
            self._finish()

    def _finish(self) -> None:
        w = self._writer
        w.custom_data["pft_dropped"] = str(self.dropped)
        w.custom_data["pft_failed"] = str(self.failed)
        try:
            self._stats = w.close()
            self._closed_ok = self.error is None
        except RecordingError as exc:
            self.error = str(exc)
            log.error("recording not closed: %s", exc)
            self._stats = w.stats
        self._done.set()

    def close(self, timeout: float = CLOSE_TIMEOUT) -> RecordingSummary:
        """Write what is queued, then the summary; close the file.

        Args:
            timeout: the longest wait for the writer [s]; past it the file is left as it is
                (readable up to its last chunk).

        Returns:
            What the recording holds. Calling it again returns the same.
        """
        with self._lock:
            self._closing.set()
        self._wake.set()
        self._done.wait(timeout)
        st = self._stats if self._done.is_set() else self._writer.stats
        duration = 0.0
        if st.first_ns is not None and st.last_ns is not None:
            duration = (st.last_ns - st.first_ns) / 1e9
        summary = RecordingSummary(
            path=self.path,
            messages=st.messages,
            counts=dict(st.counts),
            dropped=self.dropped,
            failed=self.failed,
            duration_s=duration,
            closed=self._closed_ok,
        )
        return summary
