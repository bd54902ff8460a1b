"""What a process does on the bus while it runs: stop signals, liveliness, streams, rejections.

- :class:`StopFlag`: SIGTERM/SIGINT as a flag a service loop polls (and, around long
  computations, as :class:`pft.bus.errors.Interrupted`).
- :func:`alive_roles`, :func:`wait_alive`: the liveliness tokens ``pft/alive/<robot>/<role>``.
- :func:`declare_stream_publisher`: the publisher of a control-rate stream.
- :class:`RejectionLog`: log lines of rejected payloads, a burst summarised.
- :func:`shared_memory_kib`: how much of a process's memory is Zenoh shared memory (``/proc``).
"""

from __future__ import annotations

import contextlib
import logging
import math
import signal
import threading
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from types import FrameType

import zenoh

from pft.bus.errors import Interrupted
from pft.bus.keys import Keys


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


def shared_memory_kib(pid: int | str = "self") -> int:
    """The resident memory of a process mapped from ``/dev/shm`` [KiB] (Linux ``smaps``).

    Zenoh's shared memory lives there; with :func:`pft.bus.session.bus_defaults` a ``pft``
    process maps none.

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
