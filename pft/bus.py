"""The Zenoh bus shared by every ``pft`` process: session configuration, key expressions, caps.

Every process (learner service, executor daemon, simulated robot, demo, router) builds its
``zenoh.Config`` the same way: start from ``--config FILE.json5`` when given (else Zenoh's
defaults), then apply ``--mode``, ``--connect``, ``--listen`` and the multicast-scouting switch
on top, and the two settings ``pft`` changes from Zenoh's defaults (:func:`bus_defaults`: the
receive limit, and shared memory off) unless the file sets them itself.
:func:`add_bus_arguments` adds those flags to a parser, :func:`options_from_args` reads them
back, :func:`make_config` builds the configuration and :func:`open_session` opens it.
:class:`RejectionLog` keeps a burst of rejected payloads from flooding a process's log.

Key expressions (DESIGN.md), for a robot name such as ``athlete``:

=====================  ===========================  ============================================
key                    from -> to                   payload
=====================  ===========================  ============================================
``pft/<robot>/tube``         learner -> executor     tube JSON ``pft.tube/1`` (also a queryable)
``pft/<robot>/environment``  perception -> learner   environment JSON
``pft/<robot>/state``        robot -> executor       binary ``pft.state/1`` (pft.codec)
``pft/<robot>/command``      executor -> robot       binary ``pft.command/1`` (pft.codec)
``pft/<robot>/status``       executor -> anyone      JSON ``pft.status/1`` (pft.codec)
``pft/<robot>/disturb``      harness -> plant        push JSON (pft.sim.disturbance)
``pft/<robot>/sim``          simulator -> anyone     facts JSON ``pft.sim/1`` (also a queryable)
``pft/alive/<robot>/<role>`` every process           liveliness token (no payload)
=====================  ===========================  ============================================

Every receiver checks the payload size against :data:`PAYLOAD_CAPS` before decoding, so a
runaway publisher cannot make a controller parse megabytes at its control rate.

**Oversized messages** (measured with Zenoh 1.10 on loopback, ``tests/system/test_oversize.py``).
Two limits stand in a large payload's way. (1) A payload over its topic's cap but within the
transport's limit (:func:`max_message_size`: the largest cap + 1 MiB = 17 MiB) is delivered
and rejected by the receiver before decoding, its reason on the executor's status
(``extra.tube_rejected``: "tube payload of 16777217 bytes exceeds the cap of 16777216 bytes").
(2) A larger message (20 MiB, say) never reaches the application: the receiving Zenoh
reassembles its fragments only up to the limit, then drops the message and discards its
remaining fragments (logged by Zenoh at TRACE level only: "Defragmentation buffer full").
The link stays up, nothing reconnects, the session's liveliness tokens stay declared, and the
next message is delivered as usual; the receiver buffers at most the limit, once. The
application sees nothing, so nothing of it is counted or reported on a status. A ``pft
router`` has the same limit, so behind one such a message is dropped at the router already.
Zenoh's shared memory is off (:func:`bus_defaults`), so a large payload travels the link
like any other.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import logging
import math
import re
import signal
import socket
import threading
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from types import FrameType
from typing import Final, Literal

import zenoh

from pft.errors import PftError

PREFIX: Final = "pft"
"""First chunk of every key expression of the project."""

TOPICS: Final = ("tube", "environment", "state", "command", "status", "disturb", "sim")
"""The data topics under ``pft/<robot>/``."""

ROLES: Final = ("learner", "executor", "robot", "operator", "router", "demo")
"""Roles that declare a liveliness token ``pft/alive/<robot>/<role>``."""

MODES: Final = ("peer", "client", "router")
"""Zenoh session modes accepted by ``--mode``."""

Mode = Literal["peer", "client", "router"]

_KiB: Final = 1024
_MiB: Final = 1024 * 1024

PAYLOAD_CAPS: Final[dict[str, int]] = {
    "tube": 16 * _MiB,
    "environment": 256 * _KiB,
    "state": 64 * _KiB,
    "command": 64 * _KiB,
    "status": 64 * _KiB,
    "disturb": 64 * _KiB,
    "sim": 64 * _KiB,
}
"""Largest accepted payload per topic [bytes]. A 200-step 3D tube is about 60 KiB of JSON; a
36-joint state 700 bytes; the caps leave room for long, high-dimensional tubes."""

ENDPOINT_PROTOCOLS: Final = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe")
"""Link protocols an endpoint may name (``tcp/127.0.0.1:7447``)."""

_NAME = re.compile(r"^[A-Za-z0-9_\-]+$")


class BusError(PftError):
    """Root of the errors of the Zenoh bus layer."""


class BusConfigError(BusError):
    """A Zenoh configuration (file, flag or endpoint) is invalid.

    Attributes:
        where: what was being configured (a file path, a flag, a config key).
        reason: what is wrong.
    """

    def __init__(self, where: str, reason: str) -> None:
        self.where = where
        self.reason = reason
        super().__init__(f"{where}: {reason}")


class InvalidName(BusError):
    """A robot name or role cannot be used as a key-expression chunk.

    Attributes:
        kind: "robot" or "role".
        name: the offending name.
        choices: valid names when the set is closed (roles), else empty.
    """

    def __init__(self, kind: str, name: str, choices: Sequence[str] = ()) -> None:
        self.kind = kind
        self.name = name
        self.choices = list(choices)
        hint = (
            f"; valid: {', '.join(self.choices)}"
            if self.choices
            else ("; use letters, digits, '_' or '-'")
        )
        super().__init__(f"invalid {kind} name {name!r}{hint}")


class PayloadTooLarge(BusError):
    """A received or outgoing payload exceeds its topic's cap.

    Attributes:
        topic: one of :data:`TOPICS`.
        size: payload size [bytes].
        cap: the cap [bytes].
    """

    def __init__(self, topic: str, size: int, cap: int) -> None:
        self.topic = topic
        self.size = size
        self.cap = cap
        super().__init__(f"{topic} payload of {size} bytes exceeds the cap of {cap} bytes")


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot.

    Attributes:
        robot: robot name, e.g. "athlete".
    """

    robot: str

    def __post_init__(self) -> None:
        if not _NAME.match(self.robot):
            raise InvalidName("robot", self.robot)

    def topic(self, name: str) -> str:
        """Key expression ``pft/<robot>/<name>`` of one of :data:`TOPICS`."""
        if name not in TOPICS:
            raise InvalidName("topic", name, TOPICS)
        return f"{PREFIX}/{self.robot}/{name}"

    @property
    def tube(self) -> str:
        """``pft/<robot>/tube``."""
        return self.topic("tube")

    @property
    def environment(self) -> str:
        """``pft/<robot>/environment``."""
        return self.topic("environment")

    @property
    def state(self) -> str:
        """``pft/<robot>/state``."""
        return self.topic("state")

    @property
    def command(self) -> str:
        """``pft/<robot>/command``."""
        return self.topic("command")

    @property
    def status(self) -> str:
        """``pft/<robot>/status``."""
        return self.topic("status")

    @property
    def disturb(self) -> str:
        """``pft/<robot>/disturb``."""
        return self.topic("disturb")

    @property
    def sim(self) -> str:
        """``pft/<robot>/sim``: facts of the simulated robot (not on a real robot)."""
        return self.topic("sim")

    def alive(self, role: str) -> str:
        """Liveliness key ``pft/alive/<robot>/<role>`` of one of :data:`ROLES`."""
        if role not in ROLES:
            raise InvalidName("role", role, ROLES)
        return f"{PREFIX}/alive/{self.robot}/{role}"

    @property
    def alive_all(self) -> str:
        """Liveliness key expression matching every role of this robot."""
        return f"{PREFIX}/alive/{self.robot}/*"


def check_payload_size(topic: str, size: int) -> None:
    """Raise :class:`PayloadTooLarge` when ``size`` [bytes] exceeds the cap of ``topic``."""
    cap = PAYLOAD_CAPS.get(topic)
    if cap is None:
        raise InvalidName("topic", topic, TOPICS)
    if size > cap:
        raise PayloadTooLarge(topic, size, cap)


@dataclass
class _Burst:
    """The rejections on one key since its last log line."""

    logged_at: float
    level: int
    more: int = 0
    last: str = ""


class RejectionLog:
    """Log lines of rejected payloads, limited per key so that a burst cannot flood the log.

    The first rejection on a key is logged in full (``KEY: MESSAGE``). While rejections keep
    coming on that key, at most one summary line follows per ``period``: ``N more rejected on
    KEY in the last 1.0 s; last: MESSAGE``. A key without a rejection for a whole period starts
    afresh: its next rejection is logged in full again. Counts and reasons for a status are the
    caller's to keep; this only decides what reaches the log. Call it from one thread.

    Args:
        logger: where the lines go.
        period: shortest time between two lines of one key [s], > 0.
    """

    def __init__(self, logger: logging.Logger, period: float = 1.0) -> None:
        if not (math.isfinite(period) and period > 0):
            raise ValueError(f"rejection log period {period!r} s: must be a positive number")
        self.logger = logger
        self.period = float(period)
        self._bursts: dict[str, _Burst] = {}

    def rejected(
        self, key: str, message: str, level: int = logging.WARNING, now: float | None = None
    ) -> None:
        """Note one rejected payload on ``key`` and log it now, later or in a summary.

        Args:
            key: the key expression the payload came on.
            message: why it was rejected.
            level: the logging level of its line.
            now: ``time.monotonic()`` [s] (now when None).
        """
        now = time.monotonic() if now is None else now
        self.flush(now)
        burst = self._bursts.get(key)
        if burst is None:
            self._bursts[key] = _Burst(logged_at=now, level=level)
            self.logger.log(level, "%s: %s", key, message)
            return
        burst.more += 1
        burst.last = message
        burst.level = max(burst.level, level)

    def flush(self, now: float | None = None, final: bool = False) -> None:
        """Write the summaries that are due (every pending one when ``final``).

        Args:
            now: ``time.monotonic()`` [s] (now when None).
            final: the caller stops: summarise every key with rejections not yet logged.
        """
        now = time.monotonic() if now is None else now
        for key, burst in list(self._bursts.items()):
            if now - burst.logged_at < self.period and not final:
                continue
            if burst.more == 0:
                del self._bursts[key]  # a quiet period: the next one is logged in full
                continue
            self.logger.log(
                burst.level,
                "%d more rejected on %s in the last %.1f s; last: %s",
                burst.more,
                key,
                now - burst.logged_at,
                burst.last,
            )
            self._bursts[key] = _Burst(logged_at=now, level=logging.NOTSET)


@dataclass(frozen=True)
class BusOptions:
    """How a process joins the bus; every field left at its default keeps the file's value.

    Attributes:
        config_file: a Zenoh JSON5 configuration file, or None for Zenoh's defaults.
        mode: "peer", "client" or "router", or None to keep the file's (Zenoh default: peer).
        connect: endpoints to connect to, e.g. ("tcp/127.0.0.1:7447",); replace the file's.
        listen: endpoints to listen on; replace the file's.
        multicast: multicast scouting on (True) / off (False), or None to keep the file's.
        connect_timeout: how long opening the session keeps trying to reach the ``connect``
            endpoints [s] (-1: forever), retrying every 0.1 s to 1 s; None keeps the file's
            (Zenoh's default for a client is to give up at once).
        scouting_delay: how long opening a router's session waits for scouting to find its
            peers before it returns [s] (Zenoh's ``scouting/delay``), >= 0; None keeps the
            file's (Zenoh's default: 0.5 s).
    """

    config_file: Path | None = None
    mode: Mode | None = None
    connect: tuple[str, ...] = ()
    listen: tuple[str, ...] = ()
    multicast: bool | None = None
    connect_timeout: float | None = None
    scouting_delay: float | None = None


def loopback(port: int, mode: Mode = "client", listen: bool = False) -> BusOptions:
    """Options for a session on ``tcp/127.0.0.1:<port>`` with multicast scouting off.

    The listening side (the router or hub) does not wait on opening for peers to scout
    (``scouting_delay`` 0): with multicast off and nothing to connect to there are none, and a
    router would otherwise wait Zenoh's 0.5 s for nothing. Its clients connect when they start.

    Args:
        port: TCP port on 127.0.0.1.
        mode: session mode.
        listen: listen on the endpoint (the router or hub) instead of connecting to it.

    Returns:
        The options; tests and the demo use these so no traffic leaves the loopback interface.
    """
    endpoint = (f"tcp/127.0.0.1:{int(port)}",)
    if listen:
        return BusOptions(mode=mode, listen=endpoint, multicast=False, scouting_delay=0.0)
    return BusOptions(mode=mode, connect=endpoint, multicast=False, connect_timeout=10.0)


def free_tcp_port(host: str = "127.0.0.1") -> int:
    """A TCP port on ``host`` that is free now (the OS picks it; a race is possible but rare)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as sock:
        sock.bind((host, 0))
        return int(sock.getsockname()[1])


def validate_endpoint(endpoint: str, where: str = "endpoint") -> str:
    """Check that ``endpoint`` reads ``<protocol>/<address>`` with a known protocol.

    Args:
        endpoint: e.g. "tcp/127.0.0.1:7447" or "tls/router.example:7447".
        where: the flag or key it came from, for the message.

    Returns:
        The endpoint unchanged.

    Raises:
        BusConfigError: the endpoint has no protocol, an unknown one, or no address.
    """
    proto, sep, address = endpoint.partition("/")
    if not sep or not address:
        raise BusConfigError(where, f"endpoint {endpoint!r} must read <protocol>/<address>")
    if proto not in ENDPOINT_PROTOCOLS:
        raise BusConfigError(
            where,
            f"endpoint {endpoint!r} has unknown protocol {proto!r}; "
            f"valid: {', '.join(ENDPOINT_PROTOCOLS)}",
        )
    return endpoint


MAX_MESSAGE_KEY: Final = "transport/link/rx/max_message_size"
"""Zenoh's receive limit for one reassembled message [bytes] (Zenoh's default: 1 GiB)."""
SHARED_MEMORY_KEY: Final = "transport/shared_memory/enabled"
"""Zenoh's shared-memory transport switch (Zenoh's default: on)."""
SCOUTING_DELAY_KEY: Final = "scouting/delay"
"""How long opening a router's session waits for scouting [ms] (Zenoh's default: 500)."""


def max_message_size() -> int:
    """The transport's receive limit [bytes]: the largest payload cap plus 1 MiB of framing.

    A message beyond every cap would be rejected after decoding anyway; the transport refuses
    it before it is reassembled, so a runaway peer cannot make a process buffer a gigabyte.
    """
    return max(PAYLOAD_CAPS.values()) + _MiB


def bus_defaults() -> dict[str, object]:
    """The Zenoh settings ``pft`` changes from Zenoh's defaults, by configuration key.

    - :data:`MAX_MESSAGE_KEY`: :func:`max_message_size` (Zenoh's is 1 GiB).
    - :data:`SHARED_MEMORY_KEY`: off. With it on (Zenoh's default), a payload over 3 KiB put to
      a process on the same host travels through the sender's 16 MiB shared-memory pool, which
      the receiver maps on first use and keeps mapped, with the sender's 1.25 MiB metadata
      segment, for the rest of its life, also after the sender exits (eclipse-zenoh/zenoh
      issue 2787). Measured with Zenoh 1.10: the executor daemon's resident memory grew by
      19-22 MiB for every process that ever put it a tube (19.4 MiB at the soak's first tube
      switch), and never shrank. ``pft``'s only payloads over 3 KiB are tubes; over loopback
      TCP instead, a 172 kB tube took 0.5 ms longer (median) to arrive and be validated.
    """
    return {MAX_MESSAGE_KEY: max_message_size(), SHARED_MEMORY_KEY: False}


def shared_memory_kib(pid: int | str = "self") -> int:
    """The resident memory of a process mapped from ``/dev/shm`` [KiB] (Linux ``smaps``).

    Zenoh's shared memory lives there; with :func:`bus_defaults` a ``pft`` process maps none.

    Args:
        pid: the process id ("self": this process).
    """
    total = 0
    shared = False
    with open(f"/proc/{pid}/smaps", encoding="utf-8", errors="replace") as f:
        for line in f:
            fields = line.split()
            if fields and "-" in fields[0]:  # a mapping's first line: range perms ... [path]
                shared = len(fields) > 5 and fields[5].startswith("/dev/shm/")
            elif shared and fields and fields[0] == "Rss:":
                total += int(fields[1])
    return total


_OWN_SETTING: Final = {MAX_MESSAGE_KEY: "max_message_size", SHARED_MEMORY_KEY: "shared_memory"}
"""The member a configuration file names to keep its own value of a :func:`bus_defaults` key."""


_JSON5_STRING_OR_COMMENT = re.compile(
    r"(\"(?:\\.|[^\"\\])*\"|'(?:\\.|[^'\\])*')|//[^\n]*|/\*.*?\*/", re.DOTALL
)


def _names_member(text: str, name: str) -> bool:
    """Whether the JSON5 ``text`` has an object member ``name`` (comments ignored)."""
    code = _JSON5_STRING_OR_COMMENT.sub(lambda m: m.group(1) or " ", text)
    return re.search(rf"""(?:^|[{{,\s])(["']?){re.escape(name)}\1\s*:""", code) is not None


def _insert(config: zenoh.Config, key: str, value: object) -> None:
    try:
        config.insert_json5(key, json.dumps(value))
    except zenoh.ZError as exc:
        raise BusConfigError(key, f"rejected value {value!r}: {exc}") from exc


def make_config(options: BusOptions) -> zenoh.Config:
    """Build the Zenoh configuration of a process.

    Args:
        options: file and overrides.

    Returns:
        A fresh ``zenoh.Config`` (not yet opened).

    Raises:
        BusConfigError: the file is missing or malformed, or an override is invalid.
    """
    text = ""
    if options.config_file is not None:
        path = Path(options.config_file)
        if not path.is_file():
            raise BusConfigError(str(path), "Zenoh configuration file not found")
        try:
            config = zenoh.Config.from_file(str(path))
            text = path.read_text(encoding="utf-8")
        except (zenoh.ZError, OSError, UnicodeDecodeError) as exc:
            raise BusConfigError(str(path), f"not a valid Zenoh configuration: {exc}") from exc
    else:
        config = zenoh.Config()
    if options.mode is not None:
        if options.mode not in MODES:
            raise BusConfigError("mode", f"{options.mode!r} is not one of {', '.join(MODES)}")
        _insert(config, "mode", options.mode)
    if options.connect:
        eps = [validate_endpoint(e, "connect") for e in options.connect]
        _insert(config, "connect/endpoints", eps)
    if options.listen:
        eps = [validate_endpoint(e, "listen") for e in options.listen]
        _insert(config, "listen/endpoints", eps)
    if options.multicast is not None:
        _insert(config, "scouting/multicast/enabled", bool(options.multicast))
    if options.connect_timeout is not None:
        timeout = float(options.connect_timeout)
        if timeout < 0 and timeout != -1:
            raise BusConfigError("connect-timeout", f"{timeout} s must be >= 0, or -1 (forever)")
        _insert(config, "connect/timeout_ms", -1 if timeout < 0 else int(timeout * 1000))
        _insert(config, "connect/retry", {"period_init_ms": 100, "period_max_ms": 1000})
    if options.scouting_delay is not None:
        delay = float(options.scouting_delay)
        if not (math.isfinite(delay) and delay >= 0):
            raise BusConfigError(SCOUTING_DELAY_KEY, f"{delay} s must be a number >= 0")
        _insert(config, SCOUTING_DELAY_KEY, round(delay * 1000))
    for key, value in bus_defaults().items():  # a file that sets one itself keeps its own
        if not _names_member(text, _OWN_SETTING[key]):
            _insert(config, key, value)
    return config


def open_session(options: BusOptions) -> zenoh.Session:
    """Open a Zenoh session; use it as a context manager so it is always closed.

    Raises:
        BusConfigError: the configuration is invalid, or Zenoh cannot open it (for example a
            listen endpoint already in use, or a TLS file that cannot be read).
    """
    config = make_config(options)
    try:
        return zenoh.open(config)
    except zenoh.ZError as exc:
        where = str(options.config_file) if options.config_file else "zenoh session"
        raise BusConfigError(where, f"cannot open the session: {exc}") from exc


def declare_stream_publisher(session: zenoh.Session, key: str, encoding: str) -> zenoh.Publisher:
    """The publisher of a control-rate stream (states, commands) on ``key``.

    Real-time priority, sent at once (express: not batched with other messages), and dropped
    rather than queued when the link is congested: of a stream only the newest sample matters.

    Args:
        session: an open session.
        key: the key expression, e.g. ``pft/athlete/state``.
        encoding: the payload's encoding, e.g. ``pft.codec.STATE_ENCODING``.
    """
    return session.declare_publisher(
        key,
        encoding=zenoh.Encoding(encoding),
        congestion_control=zenoh.CongestionControl.DROP,
        priority=zenoh.Priority.REAL_TIME,
        express=True,
    )


def add_bus_arguments(parser: argparse.ArgumentParser, robot: bool = True) -> None:
    """Add the bus flags every process shares.

    Flags: ``--config FILE.json5``, ``--mode``, ``--connect ENDPOINT`` and ``--listen ENDPOINT``
    (repeatable), ``--multicast/--no-multicast``, ``--connect-timeout SECONDS``, and
    ``--robot NAME`` when ``robot``.
    """
    group = parser.add_argument_group("Zenoh")
    group.add_argument("--config", type=Path, metavar="FILE.json5", help="Zenoh configuration file")
    group.add_argument("--mode", choices=MODES, help="session mode (overrides the file)")
    group.add_argument(
        "--connect",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to connect to, e.g. tcp/127.0.0.1:7447 (repeatable)",
    )
    group.add_argument(
        "--listen",
        action="append",
        default=[],
        metavar="ENDPOINT",
        help="endpoint to listen on, e.g. tcp/0.0.0.0:7447 (repeatable)",
    )
    group.add_argument(
        "--multicast",
        action=argparse.BooleanOptionalAction,
        default=None,
        help="multicast scouting on/off (default: as the configuration says)",
    )
    group.add_argument(
        "--connect-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="keep trying to reach the --connect endpoints this long at start (-1: forever)",
    )
    if robot:
        group.add_argument("--robot", default="athlete", help="robot name in the key expressions")


def options_from_args(args: argparse.Namespace) -> BusOptions:
    """The :class:`BusOptions` of flags added by :func:`add_bus_arguments`."""
    return BusOptions(
        config_file=getattr(args, "config", None),
        mode=getattr(args, "mode", None),
        connect=tuple(getattr(args, "connect", None) or ()),
        listen=tuple(getattr(args, "listen", None) or ()),
        multicast=getattr(args, "multicast", None),
        connect_timeout=getattr(args, "connect_timeout", None),
    )


class Interrupted(BusError):
    """A stop signal arrived during a computation run under :meth:`StopFlag.interrupting`.

    Attributes:
        signum: the signal number (0 when the flag was set without a signal).
    """

    def __init__(self, signum: int) -> None:
        self.signum = signum
        super().__init__(f"stopped by signal {signum}")


class StopFlag:
    """A flag set by SIGTERM or SIGINT, so a service loop can close its session and return.

    Use :meth:`install` in the main thread of a process; :meth:`wait` sleeps until the flag is
    set or the timeout passes.
    """

    def __init__(self) -> None:
        self._event = threading.Event()
        self.signal: int | None = None
        self._interrupting = 0

    def install(self) -> StopFlag:
        """Route SIGTERM and SIGINT to this flag (main thread only); returns self."""
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, self._handler)
        return self

    def _handler(self, signum: int, frame: FrameType | None) -> None:
        self.signal = signum
        self._event.set()
        if self._interrupting:
            raise Interrupted(signum)

    @contextlib.contextmanager
    def interrupting(self) -> Iterator[None]:
        """Within this block a signal also raises :class:`Interrupted` in the main thread.

        For long computations that do not poll the flag (learning at start-up), so that
        SIGTERM stops them at once instead of after they finish.
        """
        if self._event.is_set():
            raise Interrupted(self.signal or 0)
        self._interrupting += 1
        try:
            yield
        finally:
            self._interrupting -= 1

    def set(self) -> None:
        """Ask the loop to stop."""
        self._event.set()

    def is_set(self) -> bool:
        """Whether a stop was asked."""
        return self._event.is_set()

    def wait(self, timeout: float | None = None) -> bool:
        """Sleep until stopped or ``timeout`` [s] passed; returns whether stopped."""
        return self._event.wait(timeout)


def alive_roles(session: zenoh.Session, robot: str, timeout: float = 1.0) -> set[str]:
    """Roles whose liveliness token ``pft/alive/<robot>/<role>`` is currently declared.

    Args:
        session: an open session.
        robot: robot name.
        timeout: how long to wait for replies [s].
    """
    keys = Keys(robot)
    roles: set[str] = set()
    for reply in session.liveliness().get(keys.alive_all, timeout=timeout):
        sample = reply.ok
        if sample is not None:
            roles.add(str(sample.key_expr).rsplit("/", 1)[-1])
    return roles


def wait_alive(
    session: zenoh.Session,
    robot: str,
    roles: Iterable[str],
    timeout: float,
    stop: StopFlag | None = None,
) -> set[str]:
    """Wait until every role in ``roles`` has a liveliness token, or ``timeout`` [s] passes.

    Returns:
        The roles still missing (empty on success).
    """
    wanted = set(roles)
    deadline = time.monotonic() + timeout
    while True:
        missing = wanted - alive_roles(session, robot, timeout=0.5)
        if not missing or time.monotonic() >= deadline or (stop is not None and stop.is_set()):
            return missing
        time.sleep(0.1)


def run_router(options: BusOptions, robot: str = "athlete", stop: StopFlag | None = None) -> int:
    """Run a Zenoh router (a session in router mode) until ``stop`` is set.

    The Python package of Zenoh ships no ``zenohd`` binary; a session opened in router mode
    routes for its clients all the same, applies the configuration's access control and TLS,
    and so is the router of ``deploy/``.

    Args:
        options: the bus options; ``mode`` is forced to "router".
        robot: robot name of the router's liveliness token.
        stop: the stop flag (a new one with SIGTERM/SIGINT installed when None).

    Returns:
        Exit status 0.
    """
    flag = stop if stop is not None else StopFlag().install()
    with open_session(replace(options, mode="router")) as session:
        token = session.liveliness().declare_token(Keys(robot).alive("router"))
        try:
            while not flag.wait(0.5):
                pass
        finally:
            token.undeclare()
    return 0
