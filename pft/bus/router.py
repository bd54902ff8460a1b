"""The ``pft router``: a Zenoh session in router mode, run until stopped."""

from __future__ import annotations

from dataclasses import replace

from pft.bus.keys import Keys
from pft.bus.runtime import StopFlag
from pft.bus.session import BusOptions, open_session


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
