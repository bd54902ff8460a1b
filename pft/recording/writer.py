"""An MCAP file in rosbag2's layout, written message by message (:class:`McapWriter`).

The writer is synchronous and single-threaded: :class:`pft.recording.recorder.Recorder` runs it
in a background thread. Messages are gathered in chunks (zstd-compressed, with message
indexes); a chunk is closed and written out, and the file flushed to the operating system,
when it reaches ``chunk_size`` bytes or when ``flush_period`` seconds passed since the last
flush, whichever comes first. So a process killed without warning (SIGKILL, a power cut
aside) leaves a file whose every closed chunk is readable by a streaming reader; what is lost
is the chunk still open (at most ``flush_period`` of messages) and the summary at the end
(``docs/recording.md``). :meth:`McapWriter.close` writes the last chunk, the ``rosbag2``
metadata record and the summary (schemas, channels, statistics, chunk and metadata indexes).
"""

from __future__ import annotations

import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import IO, Any, Final

from pft.recording import layout
from pft.recording.errors import RecordingError

CHUNK_SIZE: Final = 512 * 1024
"""A chunk is closed when its uncompressed records exceed this many bytes."""

FLUSH_PERIOD: Final = 1.0
"""A chunk is closed and the file flushed at least this often while messages come [s]."""

LIBRARY: Final = "pft"
"""The header's library field (followed by the pft version)."""


def _library() -> str:
    try:
        from importlib.metadata import version

        return f"{LIBRARY} {version('pft')}"
    except Exception:  # an uninstalled checkout: no version to name
        return LIBRARY


@dataclass
class _Topic:
    channel: int
    msgtype: str
    type_hash: str
    qos: tuple[layout.Qos, ...]
    count: int = 0


@dataclass
class WriterStats:
    """What a writer wrote so far.

    Attributes:
        messages: messages written.
        first_ns: log time of the first message [ns], or None.
        last_ns: log time of the newest message [ns], or None.
        counts: messages per topic.
    """

    messages: int = 0
    first_ns: int | None = None
    last_ns: int | None = None
    counts: dict[str, int] = field(default_factory=dict)


class McapWriter:
    """Writes one MCAP file in rosbag2's layout (:mod:`pft.recording.layout`).

    Args:
        path: the file (created with its folder; an existing file is replaced).
        custom_data: key-value pairs for the bag's ``custom_data`` (the robot's name).
        chunk_size: see :data:`CHUNK_SIZE` [bytes].
        flush_period: see :data:`FLUSH_PERIOD` [s].
        typestore: the ``rosbags`` type store of the message types (default: Jazzy's).

    Raises:
        RecordingError: the file cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        *,
        custom_data: dict[str, str] | None = None,
        chunk_size: int = CHUNK_SIZE,
        flush_period: float = FLUSH_PERIOD,
        typestore: Any = None,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        self.custom_data = dict(custom_data or {})
        self.flush_period = float(flush_period)
        self.typestore = typestore if typestore is not None else layout.typestore()
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: IO[bytes] = open(self.path, "wb")  # closed by close()
        except OSError as exc:
            raise RecordingError(path, f"cannot be written: {exc.strerror or exc}") from exc
        self._writer = Writer(self._file, chunk_size=chunk_size, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library=_library())
        self._file.flush()
        self._schemas: dict[str, int] = {}
        self._topics: dict[str, _Topic] = {}
        self._last_flush = time.monotonic()
        self._pending = 0
        self.stats = WriterStats()
        self.closed = False

    def add_topic(self, name: str, msgtype: str, qos: layout.Qos = layout.RELIABLE) -> None:
        """Declare a topic (its channel, and its type's schema once per type).

        Args:
            name: the topic, e.g. ``/joint_states``.
            msgtype: its ROS 2 type, e.g. ``sensor_msgs/msg/JointState``.
            qos: what its publisher offers.

        Raises:
            RecordingError: ``msgtype`` is not in the type store, or the topic was declared
                with another type.
        """
        known = self._topics.get(name)
        if known is not None:
            if known.msgtype != msgtype:
                raise RecordingError(
                    self.path, f"declared as {known.msgtype}, not {msgtype}", topic=name
                )
            return
        if msgtype not in self.typestore.types:
            raise RecordingError(self.path, f"unknown message type {msgtype}", topic=name)
        schema = self._schemas.get(msgtype)
        if schema is None:
            text = layout.message_definition(self.typestore, msgtype)
            schema = self._writer.register_schema(msgtype, "ros2msg", text.encode())
            self._schemas[msgtype] = schema
        type_hash = str(self.typestore.hash_rihs01(msgtype))
        channel = self._writer.register_channel(
            name,
            "cdr",
            schema,
            {"offered_qos_profiles": layout.qos_yaml([qos]), "topic_type_hash": type_hash},
        )
        self._topics[name] = _Topic(channel, msgtype, type_hash, (qos,))
        self.stats.counts[name] = 0

    def has_topic(self, name: str) -> bool:
        """Whether ``name`` was declared."""
        return name in self._topics

    def write(self, name: str, data: bytes, log_time_ns: int) -> None:
        """Write one CDR-encoded message of a declared topic.

        Args:
            name: the topic.
            data: the message, CDR-encoded (``typestore.serialize_cdr``).
            log_time_ns: when it was received [ns since the Unix epoch].

        Raises:
            RecordingError: the topic was not declared, or the file cannot be written.
        """
        topic = self._topics.get(name)
        if topic is None:
            raise RecordingError(self.path, "written before it was declared", topic=name)
        try:
            self._writer.add_message(topic.channel, log_time_ns, data, log_time_ns)
        except OSError as exc:
            raise RecordingError(self.path, f"write failed: {exc.strerror or exc}") from exc
        topic.count += 1
        st = self.stats
        st.messages += 1
        st.counts[name] = topic.count
        st.first_ns = log_time_ns if st.first_ns is None else min(st.first_ns, log_time_ns)
        st.last_ns = log_time_ns if st.last_ns is None else max(st.last_ns, log_time_ns)
        self._pending += 1
        self._file.flush()  # a chunk the writer closed on its size goes out whole

    def write_message(self, name: str, message: Any, log_time_ns: int) -> None:
        """Serialise ``message`` (a ``rosbags`` message of the topic's type) and write it."""
        topic = self._topics.get(name)
        if topic is None:
            raise RecordingError(self.path, "written before it was declared", topic=name)
        data = self.typestore.serialize_cdr(message, topic.msgtype)
        self.write(name, bytes(data), log_time_ns)

    def maybe_flush(self, now: float | None = None) -> bool:
        """Close the open chunk and flush when ``flush_period`` passed; returns whether it did."""
        t = time.monotonic() if now is None else now
        if self._pending and t - self._last_flush >= self.flush_period:
            self.flush()
            return True
        return False

    def flush(self) -> None:
        """Close the open chunk (if it holds messages) and flush the file to the OS."""
        if self._pending:
            self._writer.flush()
            self._pending = 0
        self._file.flush()
        self._last_flush = time.monotonic()

    def close(self) -> WriterStats:
        """Write the last chunk, the ``rosbag2`` metadata record and the summary; close.

        Returns:
            What was written. A second call does nothing.
        """
        if self.closed:
            return self.stats
        self.closed = True
        try:
            meta = layout.bag_metadata_yaml(
                self.path.name,
                [
                    layout.TopicCount(name, t.msgtype, t.type_hash, t.qos, t.count)
                    for name, t in self._topics.items()
                ],
                self.stats.first_ns or 0,
                self.stats.last_ns or 0,
                self.custom_data,
            )
            self._writer.add_metadata("rosbag2", {"serialized_metadata": meta})
            self._writer.finish()
            self._file.flush()
            os.fsync(self._file.fileno())
        except OSError as exc:
            raise RecordingError(self.path, f"close failed: {exc.strerror or exc}") from exc
        finally:
            self._file.close()
        return self.stats
