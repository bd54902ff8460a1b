"""ROS 2 topics over Zenoh as rmw_zenoh sends them: keys, liveliness tokens, attachments, QoS.

A ROS 2 node on rmw_zenoh (the Zenoh RMW of ROS 2 Jazzy and later) is a Zenoh session; this
module makes a plain Zenoh session look like one to it, following rmw_zenoh's design document
(``docs/ros2.md`` cites what was followed):

- **topic key** ``<domain>/<fully qualified name without its leading />/<DDS type name>/<type
  hash>``, e.g. ``0/joint_states/sensor_msgs::msg::dds_::JointState_/RIHS01_a13e...``
  (:func:`topic_key`); the DDS type name of ``pkg/msg/Name`` is ``pkg::msg::dds_::Name_``
  (:func:`dds_type_name`), the hash the type's RIHS01 hash
  (:func:`pft.ros2.messages.type_hash`);
- **liveliness tokens**, one per node and one per publisher or subscription, in the hermetic
  admin space ``@ros2_lv`` (:func:`node_token`, :func:`entity_token`): ``@ros2_lv/<domain>/
  <session zid>/<node id>/<entity id>/<MP|MS|NN>/<enclave>/<namespace>/<node>[/<topic>/<type>/
  <hash>/<qos>]``, every ``/`` inside a name replaced by ``%`` (:func:`mangle`), an empty
  enclave or namespace written ``%``;
- **QoS** in rmw_zenoh's compact form (:func:`qos_string`): ``reliability:durability:
  history,depth:deadline_s,deadline_ns:lifespan_s,lifespan_ns:liveliness,lease_s,lease_ns``
  with every value equal to rmw_zenoh's default (reliable, volatile, keep last 42, infinite
  durations, automatic liveliness) left empty, e.g. ``::,10:,:,:,,`` for reliable, volatile,
  keep last 10, and ``:1:,1:,:,:,,`` for a latched (transient local, depth 1) topic;
- **attachment** of every sample (:class:`Attachment`): the sequence number (int64, from 1),
  the source timestamp (int64 ns since the UNIX epoch) and the publisher's GID (16 bytes), as
  zenoh-ext serialises them: 8 bytes little endian, 8 bytes little endian, one byte 16 (the
  length), the 16 bytes: 33 bytes in all;
- **payload**: the message in CDR with its 4-byte encapsulation header
  (:func:`pft.ros2.messages.encode`).

Transient local topics use Zenoh's advanced publisher with a cache of ``depth`` samples and
publisher detection (and sporadic heartbeats for miss detection), and the subscriber side the
advanced subscriber that detects late publishers and queries their cache, as rmw_zenoh does.

:class:`Ros2Node` holds a session's node identity; :class:`Ros2Publisher` and
:class:`Ros2Subscriber` are one topic each. A subscriber decodes in Zenoh's callback thread and
hands the message to the caller's callback; a sample that is not a message of the topic's type
(or has a malformed attachment) is counted and logged (at most one line a second per topic,
:class:`pft.bus.RejectionLog`), never raised into Zenoh's thread.
"""

from __future__ import annotations

import hashlib
import logging
import re
import struct
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, Literal

import zenoh
import zenoh.ext

from pft.bus.runtime import RejectionLog
from pft.errors import PftError
from pft.ros2 import messages

log = logging.getLogger("pft.ros2")

ADMIN_SPACE: Final = "@ros2_lv"
"""The hermetic key prefix of rmw_zenoh's liveliness tokens."""

ENTITY_KINDS: Final = {
    "node": "NN",
    "publisher": "MP",
    "subscription": "MS",
    "service": "SS",
    "client": "SC",
}
"""rmw_zenoh's two-letter code of each kind of entity (pft declares NN, MP and MS)."""

GID_SIZE: Final = 16
"""Bytes of a publisher GID (``RMW_GID_STORAGE_SIZE``)."""

_ATTACHMENT = struct.Struct("<qqB16s")
ATTACHMENT_SIZE: Final = _ATTACHMENT.size
"""Bytes of an attachment: 8 (sequence number) + 8 (timestamp) + 1 (GID length) + 16 (GID)."""

_NAME_TOKEN = re.compile(r"[A-Za-z_][A-Za-z0-9_]*\Z")
_DOMAIN_MAX: Final = 232
"""Largest ROS domain id (as for DDS: 0..232)."""


class Ros2NameError(PftError):
    """A ROS 2 name (topic, namespace, node) or domain id that ROS 2 would not accept.

    Attributes:
        what: which name, e.g. ``--ros-namespace``.
        value: the name given.
        reason: what is wrong.
    """

    def __init__(self, what: str, value: object, reason: str) -> None:
        self.what = what
        self.value = value
        self.reason = reason
        super().__init__(f"{what} {value!r}: {reason}")


class AttachmentError(PftError):
    """Bytes that are not an rmw_zenoh attachment."""


# --------------------------------------------------------------------------------------------
# names and keys


def check_domain(domain: int) -> int:
    """A ROS domain id, checked to be an integer in [0, 232]."""
    if isinstance(domain, bool) or not isinstance(domain, int) or not 0 <= domain <= _DOMAIN_MAX:
        raise Ros2NameError("--ros-domain", domain, f"must be an integer in [0, {_DOMAIN_MAX}]")
    return domain


def _check_tokens(what: str, value: str, path: str) -> None:
    for token in path.strip("/").split("/"):
        if not _NAME_TOKEN.match(token):
            raise Ros2NameError(
                what,
                value,
                f"part {token!r} must be letters, digits and underscores, not starting with a "
                "digit (ROS 2 name rules)",
            )


def check_namespace(namespace: str) -> str:
    """A namespace as ROS 2 writes it: ``/`` or ``/a/b`` (a missing leading ``/`` is added).

    Raises:
        Ros2NameError: a part that is empty or not ``[A-Za-z_][A-Za-z0-9_]*``.
    """
    ns = namespace.strip()
    if ns in ("", "/"):
        return "/"
    if not ns.startswith("/"):
        ns = "/" + ns
    if ns.endswith("/") or "//" in ns:
        raise Ros2NameError("--ros-namespace", namespace, "has an empty part or a trailing /")
    _check_tokens("--ros-namespace", namespace, ns)
    return ns


def check_node_name(name: str) -> str:
    """A node name: one token ``[A-Za-z_][A-Za-z0-9_]*``."""
    if not _NAME_TOKEN.match(name):
        raise Ros2NameError("node name", name, "must be letters, digits and underscores")
    return name


def fully_qualified_name(topic: str, namespace: str = "/") -> str:
    """The fully qualified name of a topic.

    An absolute ``/a/b`` stays as given, a relative ``a/b`` goes under the namespace
    (``/ns/a/b``).

    Raises:
        Ros2NameError: an empty part, a trailing ``/``, or a part that is not a ROS 2 token
            (``~`` and substitutions are not supported).
    """
    if not topic or topic.endswith("/") or "//" in topic:
        raise Ros2NameError("topic", topic, "is empty, has an empty part or a trailing /")
    ns = check_namespace(namespace)
    fqn = topic if topic.startswith("/") else (ns.rstrip("/") + "/" + topic)
    _check_tokens("topic", topic, fqn)
    return fqn


def dds_type_name(typename: str) -> str:
    """The DDS name of a ROS 2 type: ``pkg/msg/Name`` -> ``pkg::msg::dds_::Name_``."""
    parts = typename.split("/")
    if len(parts) != 3 or parts[1] not in ("msg", "srv", "action") or not all(parts):
        raise Ros2NameError("type", typename, "must read <package>/msg/<Name>")
    return f"{parts[0]}::{parts[1]}::dds_::{parts[2]}_"


def topic_key(domain: int, fqn: str, typename: str) -> str:
    """The key expression a topic's samples travel on.

    Args:
        domain: the ROS domain id.
        fqn: the topic's fully qualified name (:func:`fully_qualified_name`).
        typename: the ROS 2 type, e.g. ``sensor_msgs/msg/JointState``.

    Returns:
        ``<domain>/<fqn without the leading />/<DDS type name>/<RIHS01 hash>``.
    """
    return "/".join(
        (
            str(check_domain(domain)),
            fqn.strip("/"),
            dds_type_name(typename),
            messages.type_hash(typename),
        )
    )


def mangle(name: str) -> str:
    """A name as one key chunk: every ``/`` replaced by ``%`` (``""`` and ``"/"`` -> ``"%"``)."""
    return name.replace("/", "%") if name else "%"


# --------------------------------------------------------------------------------------------
# QoS

Reliability = Literal["reliable", "best_effort"]
Durability = Literal["volatile", "transient_local"]
History = Literal["keep_last", "keep_all"]

# rmw's enum values (rmw/types.h), as rmw_zenoh writes them into the token
_RELIABILITY: Final = {"reliable": 1, "best_effort": 2}
_DURABILITY: Final = {"transient_local": 1, "volatile": 2}
_HISTORY: Final = {"keep_last": 1, "keep_all": 2}
DEFAULT_DEPTH: Final = 42
"""rmw_zenoh's default history depth (a depth left out of a token means 42)."""


@dataclass(frozen=True)
class QoS:
    """The QoS of a topic endpoint (deadline, lifespan and liveliness are left at defaults).

    Attributes:
        reliability: ``reliable`` (rmw_zenoh's default) or ``best_effort``.
        durability: ``volatile`` (default) or ``transient_local`` (latched: late subscribers
            get the last ``depth`` samples).
        history: ``keep_last`` (default) or ``keep_all``.
        depth: the history depth, >= 1.
    """

    reliability: Reliability = "reliable"
    durability: Durability = "volatile"
    history: History = "keep_last"
    depth: int = 10

    def __post_init__(self) -> None:
        if self.reliability not in _RELIABILITY:
            raise ValueError(f"QoS reliability {self.reliability!r}")
        if self.durability not in _DURABILITY:
            raise ValueError(f"QoS durability {self.durability!r}")
        if self.history not in _HISTORY:
            raise ValueError(f"QoS history {self.history!r}")
        if not isinstance(self.depth, int) or self.depth < 1:
            raise ValueError(f"QoS depth {self.depth!r} must be an integer >= 1")


DEFAULT_QOS: Final = QoS()
"""Reliable, volatile, keep last 10 (``rclcpp``'s default profile)."""
LATCHED_QOS: Final = QoS(durability="transient_local", depth=1)
"""Reliable, transient local, keep last 1: the last sample reaches late joiners."""


def qos_string(qos: QoS) -> str:
    """The QoS chunk of a liveliness token, in rmw_zenoh's compact form (see the module doc)."""
    reliability = "" if qos.reliability == "reliable" else str(_RELIABILITY[qos.reliability])
    durability = "" if qos.durability == "volatile" else str(_DURABILITY[qos.durability])
    history = "" if qos.history == "keep_last" else str(_HISTORY[qos.history])
    depth = "" if qos.depth == DEFAULT_DEPTH else str(qos.depth)
    return f"{reliability}:{durability}:{history},{depth}:,:,:,,"


# --------------------------------------------------------------------------------------------
# liveliness tokens and GIDs


def node_token(
    domain: int, zid: str, node_id: int, namespace: str, node: str, enclave: str = ""
) -> str:
    """The liveliness token of a node.

    Returns:
        ``@ros2_lv/<domain>/<zid>/<nid>/<nid>/NN/<enclave>/<namespace>/<node>``, the names
        mangled.
    """
    return "/".join(
        (
            ADMIN_SPACE,
            str(check_domain(domain)),
            zid,
            str(node_id),
            str(node_id),
            ENTITY_KINDS["node"],
            mangle(enclave),
            mangle(check_namespace(namespace)),
            mangle(check_node_name(node)),
        )
    )


def entity_token(
    domain: int,
    zid: str,
    node_id: int,
    entity_id: int,
    kind: Literal["publisher", "subscription"],
    namespace: str,
    node: str,
    fqn: str,
    typename: str,
    qos: QoS,
    enclave: str = "",
) -> str:
    """The liveliness token of a publisher (``MP``) or subscription (``MS``).

    Returns:
        ``@ros2_lv/<domain>/<zid>/<nid>/<id>/<MP|MS>/<enclave>/<namespace>/<node>/<topic>/
        <DDS type>/<hash>/<qos>``, the names mangled (``/joint_states`` -> ``%joint_states``).
    """
    return "/".join(
        (
            ADMIN_SPACE,
            str(check_domain(domain)),
            zid,
            str(node_id),
            str(entity_id),
            ENTITY_KINDS[kind],
            mangle(enclave),
            mangle(check_namespace(namespace)),
            mangle(check_node_name(node)),
            mangle(fqn),
            dds_type_name(typename),
            messages.type_hash(typename),
            qos_string(qos),
        )
    )


def gid_of(token: str) -> bytes:
    """A 16-byte GID of an entity, a hash of its liveliness token.

    rmw_zenoh takes XXH3-128 of the token; pft takes BLAKE2b-128 (``hashlib``, no extra
    dependency): both are stable per entity and unique in practice, which is what a receiver
    uses a GID for. ``docs/ros2.md`` says so.
    """
    return hashlib.blake2b(token.encode("utf-8"), digest_size=GID_SIZE).digest()


# --------------------------------------------------------------------------------------------
# attachment


@dataclass(frozen=True)
class Attachment:
    """What rmw_zenoh attaches to every sample.

    Attributes:
        sequence_number: the publisher's count of samples, from 1.
        source_timestamp: when the sample was sent [ns since the UNIX epoch].
        gid: the publisher's GID, 16 bytes.
    """

    sequence_number: int
    source_timestamp: int
    gid: bytes

    def to_bytes(self) -> bytes:
        """The 33 bytes: int64 LE, int64 LE, ``0x10``, the GID."""
        if len(self.gid) != GID_SIZE:
            raise AttachmentError(f"GID has {len(self.gid)} bytes, expected {GID_SIZE}")
        return _ATTACHMENT.pack(self.sequence_number, self.source_timestamp, GID_SIZE, self.gid)

    @classmethod
    def from_bytes(cls, data: bytes) -> Attachment:
        """Read an attachment.

        Raises:
            AttachmentError: not 33 bytes, or a GID length other than 16.
        """
        if len(data) != ATTACHMENT_SIZE:
            raise AttachmentError(
                f"attachment has {len(data)} bytes, expected {ATTACHMENT_SIZE} "
                "(sequence number, timestamp, 16-byte GID)"
            )
        seq, stamp, n, gid = _ATTACHMENT.unpack(data)
        if n != GID_SIZE:
            raise AttachmentError(f"attachment GID length byte is {n}, expected {GID_SIZE}")
        return cls(sequence_number=seq, source_timestamp=stamp, gid=gid)


# --------------------------------------------------------------------------------------------
# node, publisher, subscriber


class Ros2Node:
    """The ROS 2 identity of a Zenoh session: domain, namespace, node name, its token.

    Declares the node's liveliness token at once; :meth:`close` undeclares it (and every
    publisher and subscriber made from this node). Entity ids count from 1 within the node.

    Args:
        session: an open Zenoh session.
        name: the node name, e.g. ``pft_sim``.
        domain: the ROS domain id (``ROS_DOMAIN_ID``), 0..232.
        namespace: the node's namespace (``/`` for none); relative topics go under it.
    """

    def __init__(
        self, session: zenoh.Session, name: str, domain: int = 0, namespace: str = "/"
    ) -> None:
        self.session = session
        self.name = check_node_name(name)
        self.domain = check_domain(domain)
        self.namespace = check_namespace(namespace)
        self.zid = str(session.info.zid())
        self.node_id = 0
        self._next_entity = 1
        self._lock = threading.Lock()
        self._entities: list[Ros2Publisher | Ros2Subscriber] = []
        self.token_key = node_token(self.domain, self.zid, self.node_id, self.namespace, name)
        self._token = session.liveliness().declare_token(self.token_key)

    def _entity_id(self) -> int:
        with self._lock:
            ident = self._next_entity
            self._next_entity += 1
            return ident

    def _endpoint(
        self, kind: Literal["publisher", "subscription"], topic: str, typename: str, qos: QoS
    ) -> tuple[str, str, str]:
        """A new entity's fully qualified topic, sample key and liveliness token key."""
        fqn = fully_qualified_name(topic, self.namespace)
        token = entity_token(
            self.domain,
            self.zid,
            self.node_id,
            self._entity_id(),
            kind,
            self.namespace,
            self.name,
            fqn,
            typename,
            qos,
        )
        return fqn, topic_key(self.domain, fqn, typename), token

    def publisher(self, topic: str, typename: str, qos: QoS = DEFAULT_QOS) -> Ros2Publisher:
        """A publisher of ``typename`` on ``topic`` (relative topics under the namespace)."""
        pub = Ros2Publisher(self, topic, typename, qos)
        self._entities.append(pub)
        return pub

    def subscriber(
        self,
        topic: str,
        typename: str,
        callback: Callable[[Any, MessageInfo], None],
        qos: QoS = DEFAULT_QOS,
        on_reject: Callable[[str], None] | None = None,
    ) -> Ros2Subscriber:
        """A subscription to ``topic`` handing each decoded message to ``callback``.

        ``on_reject(reason)`` is called (in Zenoh's thread) for each rejected sample.
        """
        sub = Ros2Subscriber(self, topic, typename, callback, qos, on_reject)
        self._entities.append(sub)
        return sub

    def close(self) -> None:
        """Undeclare every entity of the node, then the node's token."""
        for entity in reversed(self._entities):
            entity.close()
        self._entities.clear()
        self._token.undeclare()


class Ros2Publisher:
    """One ROS 2 publisher: key, liveliness token (``MP``), attachment, CDR payload.

    Transient local QoS uses Zenoh's advanced publisher with a cache of ``qos.depth`` samples,
    publisher detection and sporadic heartbeats, as rmw_zenoh does; volatile QoS a plain
    publisher. Best effort drops under congestion; reliable drops too unless history is keep
    all (then it blocks), also as rmw_zenoh does.

    Attributes:
        fqn: the topic's fully qualified name.
        typename: the ROS 2 type.
        key: the key expression of the samples.
        token_key: the liveliness token.
        gid: the publisher's 16-byte GID.
        sent: samples put.
    """

    def __init__(self, node: Ros2Node, topic: str, typename: str, qos: QoS) -> None:
        self.typename = typename
        self.qos = qos
        self.fqn, self.key, self.token_key = node._endpoint("publisher", topic, typename, qos)
        self.gid = gid_of(self.token_key)
        self._seq = 0
        self._lock = threading.Lock()
        self.sent = 0
        congestion = (
            zenoh.CongestionControl.BLOCK
            if qos.reliability == "reliable" and qos.history == "keep_all"
            else zenoh.CongestionControl.DROP
        )
        reliability = (
            zenoh.Reliability.RELIABLE
            if qos.reliability == "reliable"
            else zenoh.Reliability.BEST_EFFORT
        )
        self._pub: Any
        if qos.durability == "transient_local":
            miss = (
                zenoh.ext.MissDetectionConfig(heartbeat=None, sporadic_heartbeat=0.5)
                if qos.reliability == "reliable"
                else None
            )
            self._pub = zenoh.ext.declare_advanced_publisher(
                node.session,
                self.key,
                congestion_control=congestion,
                reliability=reliability,
                cache=zenoh.ext.CacheConfig(qos.depth),
                sample_miss_detection=miss,
                publisher_detection=True,
            )
        else:
            self._pub = node.session.declare_publisher(
                self.key, congestion_control=congestion, reliability=reliability
            )
        self._token = node.session.liveliness().declare_token(self.token_key)
        self._closed = False

    def put_bytes(self, payload: bytes) -> Attachment:
        """Put CDR bytes as the next sample, with the next attachment; returns the attachment."""
        with self._lock:
            self._seq += 1
            attachment = Attachment(self._seq, time.time_ns(), self.gid)
            self._pub.put(payload, attachment=attachment.to_bytes())
            self.sent += 1
        return attachment

    def publish(self, msg: object) -> Attachment:
        """Encode a message of the topic's type (CDR) and put it.

        Raises:
            pft.ros2.messages.MessageError: the message is of another type or cannot be
                serialised.
        """
        name = messages.typename_of(msg)
        if name != self.typename:
            raise messages.MessageError(self.typename, f"publisher of {self.fqn} got a {name}")
        return self.put_bytes(messages.encode(msg))

    def close(self) -> None:
        """Undeclare the token and the publisher (idempotent)."""
        if self._closed:
            return
        self._closed = True
        self._token.undeclare()
        self._pub.undeclare()


@dataclass(frozen=True)
class MessageInfo:
    """What came with a received message.

    Attributes:
        key: the key expression it came on.
        attachment: its rmw_zenoh attachment, or None when the sender attached none.
        received: when it was received [ns since the UNIX epoch].
    """

    key: str
    attachment: Attachment | None
    received: int


class Ros2Subscriber:
    """One ROS 2 subscription: key, liveliness token (``MS``), decoding, counting rejections.

    Every sample is decoded in Zenoh's callback thread as a message of the topic's type and
    handed with its :class:`MessageInfo` to ``callback``. A sample that cannot be decoded, or
    whose attachment is malformed, is counted in :attr:`rejected` (the reason in
    :attr:`last_error`) and logged at most once a second per topic; an exception raised by the
    callback is logged and counted in :attr:`callback_errors`. Nothing raises into Zenoh.

    Transient local QoS uses Zenoh's advanced subscriber that detects late publishers and
    queries their caches (and recovers missed samples when reliable), as rmw_zenoh does.
    """

    def __init__(
        self,
        node: Ros2Node,
        topic: str,
        typename: str,
        callback: Callable[[Any, MessageInfo], None],
        qos: QoS,
        on_reject: Callable[[str], None] | None = None,
    ) -> None:
        self.typename = typename
        self.qos = qos
        self.fqn, self.key, self.token_key = node._endpoint("subscription", topic, typename, qos)
        self._callback = callback
        self._on_reject = on_reject
        self._lock = threading.Lock()
        self._rejections = RejectionLog(log)
        self.received = 0
        self.rejected = 0
        self.callback_errors = 0
        self.last_error: str | None = None
        self._sub: Any
        if qos.durability == "transient_local":
            recovery = (
                zenoh.ext.RecoveryConfig(periodic_queries=None, heartbeat=True)
                if qos.reliability == "reliable"
                else None
            )
            self._sub = zenoh.ext.declare_advanced_subscriber(
                node.session,
                self.key,
                self._on_sample,
                history=zenoh.ext.HistoryConfig(detect_late_publishers=True, max_samples=qos.depth),
                recovery=recovery,
                subscriber_detection=True,
            )
        else:
            self._sub = node.session.declare_subscriber(self.key, self._on_sample)
        self._token = node.session.liveliness().declare_token(self.token_key)
        self._closed = False

    def _reject(self, reason: str) -> None:
        with self._lock:
            self.rejected += 1
            self.last_error = reason
            self._rejections.rejected(self.fqn, reason)
        if self._on_reject is not None:
            try:
                self._on_reject(reason)
            except Exception:  # never raise into Zenoh's thread
                log.exception("rejection callback of %s failed", self.fqn)

    def _on_sample(self, sample: zenoh.Sample) -> None:
        try:
            payload = sample.payload.to_bytes()
            raw_attachment = sample.attachment
            attachment = None
            if raw_attachment is not None:
                try:
                    attachment = Attachment.from_bytes(raw_attachment.to_bytes())
                except AttachmentError as exc:
                    self._reject(f"{self.typename}: {exc}")
                    return
            try:
                msg = messages.decode(payload, self.typename)
            except messages.MessageError as exc:
                self._reject(str(exc))
                return
            with self._lock:
                self.received += 1
            info = MessageInfo(str(sample.key_expr), attachment, time.time_ns())
            try:
                self._callback(msg, info)
            except Exception as exc:  # a caller's bug must not kill Zenoh's thread
                with self._lock:
                    self.callback_errors += 1
                    self.last_error = f"callback failed: {type(exc).__name__}: {exc}"
                log.exception("callback of %s failed", self.fqn)
        except Exception:  # pragma: no cover - last resort, never raise into Zenoh
            log.exception("sample on %s could not be handled", self.fqn)

    def flush_log(self, final: bool = False) -> None:
        """Write the due summary lines of rejections (call now and then, and at the end)."""
        with self._lock:
            self._rejections.flush(final=final)

    def close(self) -> None:
        """Undeclare the token and the subscriber (idempotent); log pending summaries."""
        if self._closed:
            return
        self._closed = True
        self._token.undeclare()
        self._sub.undeclare()
        self.flush_log(final=True)
