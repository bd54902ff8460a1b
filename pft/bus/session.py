"""How a process joins the bus: its Zenoh configuration, built the same way everywhere.

Every process (learner service, executor daemon, simulated robot, demo, router) builds its
``zenoh.Config`` the same way: start from ``--config FILE.json5`` when given (else Zenoh's
defaults), then apply ``--mode``, ``--connect``, ``--listen`` and the multicast-scouting switch
on top, and the two settings ``pft`` changes from Zenoh's defaults (:func:`bus_defaults`: the
receive limit, and shared memory off) unless the file sets them itself.
:func:`add_bus_arguments` adds those flags to a parser, :func:`options_from_args` reads them
back, :func:`make_config` builds the configuration and :func:`open_session` opens it;
:func:`loopback` gives the options of a session on ``127.0.0.1`` (tests, the demo).
"""

from __future__ import annotations

import argparse
import json
import math
import re
import socket
from dataclasses import dataclass
from pathlib import Path
from typing import Final, Literal

import zenoh

from pft.bus.errors import BusConfigError
from pft.bus.keys import PAYLOAD_CAPS

MODES: Final = ("peer", "client", "router")
"""Zenoh session modes accepted by ``--mode``."""

Mode = Literal["peer", "client", "router"]

ENDPOINT_PROTOCOLS: Final = ("tcp", "udp", "tls", "quic", "ws", "unixsock-stream", "unixpipe")
"""Link protocols an endpoint may name (``tcp/127.0.0.1:7447``)."""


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


_FRAMING: Final = 1024 * 1024
"""Room for a message's framing above the largest payload cap [bytes]."""


def max_message_size() -> int:
    """The transport's receive limit [bytes]: the largest payload cap plus 1 MiB of framing.

    A message beyond every cap would be rejected after decoding anyway; the transport refuses
    it before it is reassembled, so a runaway peer cannot make a process buffer a gigabyte.
    """
    return max(PAYLOAD_CAPS.values()) + _FRAMING


def bus_defaults() -> dict[str, object]:
    """The Zenoh settings ``pft`` changes from Zenoh's defaults, by configuration key.

    - :data:`MAX_MESSAGE_KEY`: :func:`max_message_size` (Zenoh's is 1 GiB).
    - :data:`SHARED_MEMORY_KEY`: off (Zenoh's default: on); every payload travels the link.

    Why shared memory is off, and what it cost when on: ``docs/bus.md``.
    """
    return {MAX_MESSAGE_KEY: max_message_size(), SHARED_MEMORY_KEY: False}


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


def add_bus_arguments(parser: argparse.ArgumentParser, robot: bool = True) -> None:
    """Add the bus flags every process shares.

    Flags: ``--config FILE.json5``, ``--mode``, ``--connect ENDPOINT`` and ``--listen ENDPOINT``
    (repeatable), ``--multicast/--no-multicast``, ``--connect-timeout SECONDS``, and
    ``--robot NAME_OR_FILE`` when ``robot``: a shipped robot's name or a robot file
    (``FILE.toml``), whose ``name`` is the key chunk ``pft/<name>/...`` (each command reads it
    with :mod:`pft.commands.robot_arg`).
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
        group.add_argument(
            "--robot",
            default="athlete",
            metavar="NAME_OR_FILE",
            help="a shipped robot's name (`pft robots`) or a robot file FILE.toml; its name is "
            "the key chunk of pft/<name>/... (default %(default)s)",
        )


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
