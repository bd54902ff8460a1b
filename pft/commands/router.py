"""``pft router``: a Zenoh router for deployments with one host per process.

The Python package of Zenoh has no ``zenohd``; this is a session in router mode, which routes
for its clients and applies the TLS and access control of its configuration
(``deploy/*/router.json5``). It runs until SIGTERM or SIGINT.
"""

from __future__ import annotations

import argparse

from pft import bus
from pft.commands.robot_arg import key_name


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the router's flags: the shared Zenoh flags (``--config``, ``--listen``, ...)."""
    bus.add_bus_arguments(parser)


def run(args: argparse.Namespace) -> int:
    """Run the router until stopped; returns the exit status.

    ``--robot`` names only the router's liveliness token: a robot file's ``name``, or the value.
    """
    return bus.run_router(bus.options_from_args(args), robot=key_name(args.robot))


if __name__ == "__main__":
    _parser = argparse.ArgumentParser(prog="pft router", description=__doc__)
    add_arguments(_parser)
    raise SystemExit(run(_parser.parse_args()))
