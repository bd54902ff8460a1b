"""``pft status [--robot NAME_OR_FILE] [--follow] [--once]``: the executor's status, one line.

Joins the bus (the Zenoh flags), waits for the executor's next status on
``pft/<robot>/status`` and prints it as one line: the status's time, the mode, the progress
along the tube, the Mahalanobis distance, the solve time and the last error, followed by
whether the learner, the executor and the robot are alive (their liveliness tokens
``pft/alive/<robot>/<role>``)::

    athlete t=24.36 s tracking progress 41.3 % d=1.12 solve=0.91 ms error=- |
        learner up, executor up, robot up

(one line, broken here to fit the page).

Without ``--follow`` (or with ``--once``) it prints the first status and exits 0, or exits 1
when none arrives within ``--timeout`` (the liveliness line says who is missing). With
``--follow`` it prints a line per status until Ctrl-C, at most one per ``--interval`` seconds
(0: every status, 50 a second for ATHLETE) but always the first one after a change of mode,
error or liveliness.
"""

from __future__ import annotations

import argparse
import math
import queue
import sys
import time
from collections.abc import Collection
from typing import TYPE_CHECKING

from pft import bus, codec

if TYPE_CHECKING:
    from pft.view.feed import Feed

ROLES = ("learner", "executor", "robot")
"""The processes whose liveliness the line ends with."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the status command's flags and the shared Zenoh flags."""
    parser.add_argument(
        "--follow", action="store_true", help="keep printing a line per status until Ctrl-C"
    )
    parser.add_argument(
        "--once",
        action="store_true",
        help="print the first status and exit (the default without --follow)",
    )
    parser.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        help="without --follow: wait this long for a status [s] (default 10)",
    )
    parser.add_argument(
        "--interval",
        type=float,
        default=0.2,
        help="with --follow: at most one line per this many seconds, changes excepted "
        "(default 0.2; 0: every status)",
    )
    bus.add_bus_arguments(parser)


def _number(value: float, unit: str, digits: int = 2) -> str:
    return f"{value:.{digits}f}{unit}" if math.isfinite(value) else "-"


def alive_text(alive: Collection[str], roles: Collection[str] = ROLES) -> str:
    """``learner up, executor up, robot DOWN``: the liveliness of ``roles``."""
    return ", ".join(f"{role} {'up' if role in alive else 'DOWN'}" for role in roles)


def status_line(robot: str, message: codec.StatusMessage, alive: Collection[str]) -> str:
    """The one line of a status (module docstring)."""
    s = message.status
    mode = s.mode + (" (paused)" if message.extra.get("paused") else "")
    error = s.last_error or "-"
    return (
        f"{robot} t={s.stamp:.2f} s {mode} progress {100.0 * s.progress:.1f} % "
        f"d={_number(s.mahalanobis, '')} solve={_number(s.solve_time_ms, ' ms')} "
        f"error={error} | {alive_text(alive)}"
    )


def run(args: argparse.Namespace) -> int:
    """Print the status line(s); 0 when a status was printed, 1 when none arrived."""
    from pft.commands.robot_arg import key_name
    from pft.view.feed import Feed

    name = key_name(args.robot)
    keys = bus.Keys(name)
    statuses: queue.Queue[codec.StatusMessage] = queue.Queue(maxsize=1000)

    def on_status(message: codec.StatusMessage) -> None:
        try:
            statuses.put_nowait(message)
        except queue.Full:  # a reader far behind: drop, the next one will do
            pass

    flag = bus.StopFlag().install()
    with bus.open_session(bus.options_from_args(args)) as session:
        feed = Feed(session, name, on_status=on_status, query=False)
        try:
            if not args.follow:
                return _once(feed, keys, statuses, float(args.timeout), flag)
            _follow(feed, name, statuses, max(0.0, float(args.interval)), flag)
            return 0
        finally:
            feed.close()


def _once(
    feed: Feed,
    keys: bus.Keys,
    statuses: queue.Queue[codec.StatusMessage],
    timeout: float,
    flag: bus.StopFlag,
) -> int:
    deadline = time.monotonic() + timeout
    while not flag.is_set():
        try:
            message = statuses.get(timeout=min(0.1, max(0.0, deadline - time.monotonic())))
        except queue.Empty:
            if time.monotonic() >= deadline:
                alive = feed.snapshot().alive
                print(
                    f"pft status: no status on {keys.status} within {timeout:g} s "
                    f"(is the executor running?) | {alive_text(alive)}",
                    file=sys.stderr,
                )
                return 1
            continue
        time.sleep(0.05)  # the liveliness history arrives with the first samples
        print(status_line(keys.robot, message, feed.snapshot().alive), flush=True)
        return 0
    return 130


def _follow(
    feed: Feed,
    name: str,
    statuses: queue.Queue[codec.StatusMessage],
    interval: float,
    flag: bus.StopFlag,
) -> None:
    last_print = -math.inf
    last_key: tuple[object, ...] | None = None
    while not flag.is_set():
        try:
            message = statuses.get(timeout=0.1)
        except queue.Empty:
            continue
        alive = feed.snapshot().alive
        key = (message.status.mode, message.status.last_error, frozenset(alive))
        now = time.monotonic()
        if key == last_key and now - last_print < interval:
            continue
        last_key, last_print = key, now
        print(status_line(name, message, alive), flush=True)
