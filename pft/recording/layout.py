"""rosbag2's MCAP layout: message definitions, QoS profiles and the bag's metadata, as text.

What ``ros2 bag record -s mcap`` (rosbag2's MCAP storage plugin, ``rosbag2_storage_mcap``, on
Jazzy and later) puts in a file, and so what ``ros2 bag info``, Foxglove, the ``mcap`` tools
and ``rosbags`` expect:

- the header's profile ``ros2``;
- one schema per message type: name ``pkg/msg/Type``, encoding ``ros2msg``, data the complete
  message definition (the type's ``.msg`` text, then each type it uses, each after a line of
  80 ``=`` and a line ``MSG: pkg/msg/Type``; :func:`message_definition`);
- one channel per topic: message encoding ``cdr``, metadata ``offered_qos_profiles`` (a YAML
  list of the publisher's QoS, :func:`qos_yaml`) and ``topic_type_hash`` (the type's RIHS01
  hash);
- messages whose log time and publish time are both the time of reception [ns since the Unix
  epoch];
- on close, a metadata record ``rosbag2`` whose ``serialized_metadata`` is the bag's
  ``metadata.yaml`` content, version 9 (:func:`bag_metadata_yaml`).

The YAML is written by :func:`to_yaml` (block style, strings quoted as JSON does, which YAML
reads the same), so no YAML library is needed to write a recording.
"""

from __future__ import annotations

import json
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final

BAG_VERSION: Final = 9
"""The rosbag2 metadata version written (Jazzy's)."""

ROS_DISTRO: Final = "jazzy"
"""The ROS 2 release whose message definitions and type hashes the recordings use."""

SEPARATOR: Final = "=" * 80
"""The line between the definitions of a ``ros2msg`` schema."""

_INFINITE: Final = {"sec": 9223372036, "nsec": 854775807}
"""rclcpp's "infinite" duration as rosbag2 writes it (deadline, lifespan, lease)."""


@dataclass(frozen=True)
class Qos:
    """The QoS a publisher offers, as far as a recording keeps it.

    Attributes:
        reliability: ``reliable`` or ``best_effort``.
        durability: ``volatile`` or ``transient_local`` (latched).
        depth: history depth (0 with history ``unknown``, as rosbag2 records a discovered
            publisher).
    """

    reliability: str = "reliable"
    durability: str = "volatile"
    depth: int = 0

    def as_dict(self) -> dict[str, Any]:
        """The profile as rosbag2 version 9 writes it."""
        return {
            "history": "keep_last" if self.depth > 0 else "unknown",
            "depth": self.depth,
            "reliability": self.reliability,
            "durability": self.durability,
            "deadline": dict(_INFINITE),
            "lifespan": dict(_INFINITE),
            "liveliness": "automatic",
            "liveliness_lease_duration": dict(_INFINITE),
            "avoid_ros_namespace_conventions": False,
        }


RELIABLE: Final = Qos()
"""A reliable, volatile publisher (every topic but the latched ones)."""

LATCHED: Final = Qos(durability="transient_local", depth=1)
"""A reliable, transient-local publisher keeping its last message (the tube, its markers)."""


def _scalar(value: Any) -> str:
    if value is None:
        return "~"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        return json.dumps(value)
    return json.dumps(str(value))  # a JSON string is a YAML double-quoted scalar


def to_yaml(value: Any, indent: int = 0) -> str:
    """Block-style YAML of nested dicts, lists and scalars (str, int, float, bool, None).

    Args:
        value: what to write; dict keys are strings.
        indent: spaces before every line.

    Returns:
        The YAML text, one key or item a line, ending with a newline.
    """
    pad = " " * indent
    if isinstance(value, Mapping):
        if not value:
            return pad + "{}\n"
        out = []
        for key, item in value.items():
            if isinstance(item, Mapping) and item:
                out.append(f"{pad}{key}:\n{to_yaml(item, indent + 2)}")
            elif isinstance(item, list | tuple) and item:
                out.append(f"{pad}{key}:\n{to_yaml(item, indent + 2)}")
            elif isinstance(item, Mapping):
                out.append(f"{pad}{key}: {{}}\n")
            elif isinstance(item, list | tuple):
                out.append(f"{pad}{key}: []\n")
            else:
                out.append(f"{pad}{key}: {_scalar(item)}\n")
        return "".join(out)
    if isinstance(value, list | tuple):
        if not value:
            return pad + "[]\n"
        out = []
        for item in value:
            text = to_yaml(item, indent + 2)
            out.append(f"{pad}- {text[indent + 2 :]}")
        return "".join(out)
    return pad + _scalar(value) + "\n"


def qos_yaml(profiles: Sequence[Qos]) -> str:
    """The ``offered_qos_profiles`` of a channel: the YAML list of the publishers' QoS."""
    return to_yaml([q.as_dict() for q in profiles]).rstrip("\n")


def message_definition(typestore: Any, msgtype: str) -> str:
    """The complete ``ros2msg`` definition of ``msgtype`` as rosbag2 writes it.

    The type's own fields first, then every type it uses, each after :data:`SEPARATOR` and a
    line ``MSG: pkg/msg/Type`` (rosbag2's form; ``rosbags`` writes ``MSG: pkg/Type``).

    Args:
        typestore: a ``rosbags`` type store holding ``msgtype`` and its field types.
        msgtype: e.g. ``sensor_msgs/msg/JointState``.
    """
    text, _ = typestore.generate_msgdef(msgtype, ros_version=2)
    lines = []
    for line in str(text).split("\n"):
        if line.startswith("MSG: ") and "/msg/" not in line:
            package, _, name = line[5:].partition("/")
            line = f"MSG: {package}/msg/{name}"
        lines.append(line)
    return "\n".join(lines)


@dataclass(frozen=True)
class TopicCount:
    """One topic of a bag's metadata.

    Attributes:
        name: the topic, e.g. ``/joint_states``.
        msgtype: its type, e.g. ``sensor_msgs/msg/JointState``.
        type_hash: the type's RIHS01 hash.
        qos: the publishers' QoS.
        count: messages written.
    """

    name: str
    msgtype: str
    type_hash: str
    qos: tuple[Qos, ...]
    count: int


def bag_metadata_yaml(
    file_name: str,
    topics: Sequence[TopicCount],
    start_ns: int,
    end_ns: int,
    custom_data: Mapping[str, str] | None = None,
) -> str:
    """The ``serialized_metadata`` of the ``rosbag2`` metadata record (``metadata.yaml``, v9).

    Args:
        file_name: the MCAP file's name (its ``relative_file_paths``).
        topics: every topic with its message count.
        start_ns: log time of the first message [ns]; 0 without messages.
        end_ns: log time of the last message [ns].
        custom_data: free key-value pairs (the robot's name, the pft version).
    """
    count = sum(t.count for t in topics)
    duration = max(0, end_ns - start_ns) if count else 0
    start = start_ns if count else 0
    info = {
        "version": BAG_VERSION,
        "storage_identifier": "mcap",
        "duration": {"nanoseconds": duration},
        "starting_time": {"nanoseconds_since_epoch": start},
        "message_count": count,
        "topics_with_message_count": [
            {
                "topic_metadata": {
                    "name": t.name,
                    "type": t.msgtype,
                    "serialization_format": "cdr",
                    "offered_qos_profiles": [q.as_dict() for q in t.qos],
                    "type_description_hash": t.type_hash,
                },
                "message_count": t.count,
            }
            for t in topics
        ],
        "compression_format": "",
        "compression_mode": "",
        "relative_file_paths": [file_name],
        "files": [
            {
                "path": file_name,
                "starting_time": {"nanoseconds_since_epoch": start},
                "duration": {"nanoseconds": duration},
                "message_count": count,
            }
        ],
        "custom_data": dict(custom_data or {}),
        "ros_distro": ROS_DISTRO,
    }
    return to_yaml(info)


def typestore() -> Any:
    """The ``rosbags`` type store of :data:`ROS_DISTRO` (:data:`pft.ros2.messages.TYPESTORE`)."""
    from pft.ros2.messages import TYPESTORE

    return TYPESTORE
