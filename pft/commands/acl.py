"""``pft acl ROBOT... [--test-rig] [-o FILE | --check FILE]``: the secured router's configuration.

Prints (or writes to ``-o FILE``) the configuration of the router of ``deploy/secure/`` for the
robots named: mutual TLS, the admin space off, and the access control of
:mod:`pft.bus.acl`, one subject per role and robot (certificate CN ``<role>.<robot>``) with
only its role's keys of its robot. A ROBOT is a robot name or a robot file (its ``name``).
``--test-rig`` adds the keys of a test rig (``disturb``, ``sim``, ``pause``).

``--check FILE`` writes nothing: it exits 0 when FILE is exactly what would be written and 1,
naming the first line that differs, when it is not (e.g. in CI, against the deployed file).

    pft acl athlete -o deploy/secure/router.json5
    pft acl --test-rig athlete -o deploy/secure/router-test-rig.json5
    pft acl left_arm right_arm --listen tls/10.213.0.1:7447 -o /etc/pft/zenoh/router.json5
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from pft.bus import acl
from pft.bus.errors import BusConfigError
from pft.commands.robot_arg import key_name
from pft.errors import PftError


class AclFileError(PftError):
    """``--check FILE`` or ``-o FILE`` cannot be read or written."""


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Add the arguments of ``pft acl``."""
    parser.add_argument(
        "robots",
        nargs="+",
        metavar="ROBOT",
        help="a robot name, or a robot file FILE.toml (its name): one subject per role of it",
    )
    parser.add_argument(
        "--test-rig",
        action="store_true",
        help="also allow the test rig's keys (disturb, sim, pause); never for a real robot",
    )
    parser.add_argument(
        "--listen", default=acl.LISTEN, help="the router's endpoint (default %(default)s)"
    )
    parser.add_argument(
        "--certs",
        default=acl.CERTS_DIR,
        help="folder of the router's ca.pem, router.pem, router.key (default %(default)s)",
    )
    out = parser.add_mutually_exclusive_group()
    out.add_argument("-o", "--output", type=Path, help="write to this file instead of stdout")
    out.add_argument(
        "--check",
        type=Path,
        metavar="FILE",
        help="write nothing; exit 1 when FILE differs from what would be written",
    )


def first_difference(have: str, want: str) -> str:
    """A one-line description of the first line where ``have`` differs from ``want``."""
    a, b = have.splitlines(), want.splitlines()
    for n, (x, y) in enumerate(zip(a, b, strict=False), start=1):
        if x != y:
            return f"line {n} is {x.strip()!r}, expected {y.strip()!r}"
    if len(a) < len(b):
        return f"ends at line {len(a)}, expected {len(b)} lines"
    if len(a) > len(b):
        return f"has {len(a)} lines, expected {len(b)}"
    return "differs in its line endings"


def run(args: argparse.Namespace) -> int:
    """Print, write or check the router configuration; returns the exit status."""
    robots = [key_name(r) for r in args.robots]
    if not args.listen.startswith("tls/") or len(args.listen) == len("tls/"):
        raise BusConfigError(
            "--listen", f"endpoint {args.listen!r}: the secured router listens on tls/ADDRESS only"
        )
    text = acl.render_router(robots, test_rig=args.test_rig, listen=args.listen, certs=args.certs)
    if args.check is not None:
        try:
            have = args.check.read_text()
        except OSError as exc:
            raise AclFileError(f"{args.check}: cannot read: {exc.strerror}") from exc
        if have == text:
            return 0
        flag = " --test-rig" if args.test_rig else ""
        print(
            f"pft acl: {args.check} differs from `pft acl{flag} {' '.join(robots)}`: "
            f"{first_difference(have, text)}",
            file=sys.stderr,
        )
        return 1
    if args.output is None:
        sys.stdout.write(text)
        return 0
    try:
        args.output.write_text(text)
    except OSError as exc:
        raise AclFileError(f"{args.output}: cannot write: {exc.strerror}") from exc
    return 0
