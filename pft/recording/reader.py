"""Read a recording or a rosbag2 bag: :func:`open_bag` gives a :class:`Bag` of its messages.

What it reads:

- an MCAP file (``FILE.mcap``: a pft recording, ``ros2 bag record -s mcap``'s file, any
  MCAP of CDR messages): every record from the start, in file order, with the ``mcap``
  library's streaming reader. A file without its summary (its writer was killed) is read up
  to the last complete record: every closed chunk; :attr:`Bag.truncated` says so.
- a rosbag2 bag: its folder (``metadata.yaml`` with sqlite3 or MCAP storage) or its
  ``.db3`` file, through ``rosbags``.

Messages are decoded with the ROS 2 Jazzy type store (:data:`pft.ros2.messages.TYPESTORE`).
Every failure is a :class:`pft.recording.errors.RecordingError` naming the file, the topic
when there is one, and what is wrong.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from pft.recording.errors import RecordingError


@dataclass(frozen=True)
class BagMessage:
    """One message as stored.

    Attributes:
        topic: its topic.
        msgtype: its ROS 2 type.
        log_time_ns: when it was recorded [ns].
        data: its CDR bytes.
    """

    topic: str
    msgtype: str
    log_time_ns: int
    data: bytes


@dataclass
class Bag:
    """The messages of a recording or bag, in log-time order.

    Attributes:
        path: the file or folder.
        topics: topic -> ROS 2 type.
        encodings: topic -> message encoding (``cdr`` for ROS 2 topics).
        custom_data: the bag's ``custom_data`` (a pft recording names its robot there).
        truncated: the file ends before its summary (its writer did not close it).
        messages: every message, sorted by log time (ties in file order).
    """

    path: Path
    topics: dict[str, str] = field(default_factory=dict)
    encodings: dict[str, str] = field(default_factory=dict)
    custom_data: dict[str, str] = field(default_factory=dict)
    truncated: bool = False
    messages: list[BagMessage] = field(default_factory=list)

    def count(self, topic: str) -> int:
        """Messages on ``topic``."""
        return sum(1 for m in self.messages if m.topic == topic)

    def on(self, topics: str | Iterable[str]) -> Iterator[BagMessage]:
        """The messages of one topic or several, in log-time order."""
        wanted = {topics} if isinstance(topics, str) else set(topics)
        return (m for m in self.messages if m.topic in wanted)

    def require(self, topic: str, *types: str) -> str:
        """The type of ``topic``, checked to be one of ``types`` (any when none given).

        Raises:
            RecordingError: the bag has no such topic (the message lists the topics it has),
                or the topic holds another type.
        """
        msgtype = self.topics.get(topic)
        if msgtype is None:
            have = ", ".join(sorted(self.topics)) or "none"
            raise RecordingError(self.path, f"no such topic in the bag (it has: {have})", topic)
        if types and msgtype not in types:
            raise RecordingError(
                self.path, f"holds {msgtype}, expected {' or '.join(types)}", topic
            )
        return msgtype

    def decode(self, message: BagMessage) -> Any:
        """The message as a ``rosbags`` message object.

        Raises:
            RecordingError: not CDR, a type the Jazzy store lacks, or bytes that are not a
                message of its type.
        """
        from pft.ros2 import messages

        encoding = self.encodings.get(message.topic, "cdr")
        if encoding != "cdr":
            raise RecordingError(self.path, f"messages are {encoding!r}, not CDR", message.topic)
        try:
            return messages.decode(message.data, message.msgtype)
        except messages.MessageError as exc:
            raise RecordingError(
                self.path, f"message at {message.log_time_ns} ns: {exc}", message.topic
            ) from exc


def open_bag(path: str | Path) -> Bag:
    """Read every message of an MCAP file or a rosbag2 bag (see the module docstring).

    Raises:
        RecordingError: no such file, not an MCAP file or bag, or unreadable.
    """
    p = Path(path)
    if not p.exists():
        raise RecordingError(p, "no such file or folder")
    if p.is_file() and p.suffix == ".mcap":
        return _read_mcap(p)
    if p.is_dir() or p.suffix == ".db3":
        return _read_rosbag2(p)
    raise RecordingError(p, "not a recording: expected FILE.mcap, FILE.db3 or a rosbag2 folder")


def _read_mcap(path: Path) -> Bag:
    from mcap.exceptions import McapError
    from mcap.records import Channel, DataEnd, Footer, Message, Metadata, Schema
    from mcap.stream_reader import StreamReader

    bag = Bag(path)
    schemas: dict[int, str] = {}
    channels: dict[int, tuple[str, str]] = {}
    found: list[tuple[int, int, int, bytes]] = []
    complete = False
    try:
        f = open(path, "rb")  # closed by the with block below
    except OSError as exc:
        raise RecordingError(path, f"cannot be read: {exc.strerror or exc}") from exc
    with f:
        head = f.read(8)
        if head != b"\x89MCAP0\r\n":
            raise RecordingError(path, "not an MCAP file (no MCAP magic at its start)")
        f.seek(0)
        try:
            for record in StreamReader(f, skip_magic=False, emit_chunks=False).records:
                if isinstance(record, Schema):
                    schemas[record.id] = record.name
                elif isinstance(record, Channel):
                    msgtype = schemas.get(record.schema_id, "")
                    channels[record.id] = (record.topic, msgtype)
                    bag.topics[record.topic] = msgtype
                    bag.encodings[record.topic] = record.message_encoding
                elif isinstance(record, Message):
                    found.append((record.log_time, len(found), record.channel_id, record.data))
                elif isinstance(record, Metadata) and record.name == "rosbag2":
                    bag.custom_data.update(_custom_data(record.metadata))
                elif isinstance(record, DataEnd | Footer):
                    complete = True
        except (McapError, EOFError, ValueError, OSError) as exc:
            if not found and not channels:
                raise RecordingError(path, f"not a readable MCAP file: {exc}") from exc
            complete = False
        except Exception as exc:  # struct.error from a record cut short
            if not found and not channels:
                raise RecordingError(path, f"not a readable MCAP file: {exc}") from exc
            complete = False
    bag.truncated = not complete
    found.sort()
    for log_time, _, channel, data in found:
        topic, msgtype = channels.get(channel, ("", ""))
        if topic:
            bag.messages.append(BagMessage(topic, msgtype, int(log_time), bytes(data)))
    return bag


def _custom_data(metadata: dict[str, str]) -> dict[str, str]:
    """The ``custom_data`` of a ``rosbag2`` metadata record's ``serialized_metadata``."""
    text = metadata.get("serialized_metadata", "")
    if not text:
        return {}
    try:
        from ruamel.yaml import YAML  # rosbags reads its YAML with it

        info = YAML(typ="safe").load(text)
    except Exception:  # a foreign writer's metadata we cannot read: no custom data
        return {}
    custom = info.get("custom_data") if isinstance(info, dict) else None
    return {str(k): str(v) for k, v in custom.items()} if isinstance(custom, dict) else {}


def _read_rosbag2(path: Path) -> Bag:
    from rosbags.rosbag2 import Reader, ReaderError

    bag = Bag(path)
    try:
        with Reader(path) as reader:
            for c in reader.connections:
                bag.topics[c.topic] = c.msgtype
                bag.encodings[c.topic] = getattr(c.ext, "serialization_format", "cdr")
            custom = getattr(reader.storage.metadata, "custom", None)  # metadata.yaml's
            if isinstance(custom, dict):
                bag.custom_data.update({str(k): str(v) for k, v in custom.items()})
            found = [
                (t, k, c.topic, c.msgtype, bytes(raw))
                for k, (c, t, raw) in enumerate(reader.messages())
            ]
    except (ReaderError, FileNotFoundError, OSError, KeyError, ValueError) as exc:
        raise RecordingError(path, f"not a readable rosbag2 bag: {exc}") from exc
    found.sort()
    bag.messages = [BagMessage(topic, msgtype, int(t), raw) for t, _, topic, msgtype, raw in found]
    return bag
