"""The ``pft`` command line: the entry point of the running system, one module per subcommand.

Installed as the ``pft`` script (``pft.cli:main``) and run by ``python -m pft`` (which is how
:mod:`pft.launcher` starts the services). Every subcommand lives in its own module of
:mod:`pft.commands` exposing ``add_arguments(parser)`` and ``run(args) -> int``; modules are
imported only when their subcommand runs, so ``pft --help`` stays fast and a subcommand's heavy
imports (Pinocchio, CasADi, Zenoh) cost nothing elsewhere.

An error under one of the project's four roots (:class:`learner.errors.LearnerError`,
:class:`executor.errors.ExecutorError`, :class:`robot_models.errors.RobotModelError`,
:class:`pft.errors.PftError`) is printed as one line, ``pft COMMAND: error: MESSAGE``, and
gives exit status 2; an interrupt (Ctrl-C) gives 130, and output cut short by its reader
(a closed pipe) 141, the shell's status for SIGPIPE. ``pft --version`` prints the installed
version.
"""

from __future__ import annotations

import argparse
import importlib
import importlib.util
import os
import sys
from collections.abc import Sequence
from typing import Protocol, cast

from pft.parent import die_with_launcher

# subcommand -> (module, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "import-lasa": ("pft.commands.import_lasa", "convert LASA .mat files to demo CSVs"),
    "vars": ("pft.commands.vars", "identify the motion variables of a demonstration set"),
    "learn": ("pft.commands.learn", "make the tube of a motion for a new environment"),
    "recognize": ("pft.commands.recognize", "recognise demonstrations by tube likelihood"),
    "experiment": ("pft.commands.experiment", "run the paper's experiments and LASA"),
    "robots": ("pft.commands.robots", "list the shipped robots, or describe a robot file"),
    "show-robot": ("pft.commands.show_robot", "draw a robot model to a PNG"),
    "show-tube": ("pft.commands.show_tube", "draw a tube (and its demonstrations) to a PNG"),
    "recovery": ("pft.commands.recovery", "run the disturbance-recovery harness"),
    "router": ("pft.commands.router", "run a Zenoh router (a session in router mode)"),
    "acl": ("pft.commands.acl", "make the secured router's configuration for a list of robots"),
    "learner": ("pft.commands.learner", "run the learner service on Zenoh"),
    "executor": ("pft.commands.executor", "run the executor daemon on Zenoh"),
    "sim": ("pft.commands.sim", "run the simulated robot on Zenoh"),
    "demo": ("pft.commands.demo", "run the whole system on the box-to-platform task"),
    "view": ("pft.commands.view", "serve the live 3D web view of a running system"),
    "status": ("pft.commands.status", "print the executor's status and who is alive"),
    "send": ("pft.commands.send", "send a tube, an environment, a push or a pause on the bus"),
    "replay": ("pft.commands.replay", "draw a recorded run again, or put it back on the bus"),
    "record-demo": ("pft.commands.record_demo", "record demonstrations from the bus, take by take"),
    "import-bag": ("pft.commands.import_bag", "make demonstrations from a rosbag2 or MCAP file"),
}


class _Command(Protocol):
    def add_arguments(self, parser: argparse.ArgumentParser) -> None: ...

    def run(self, args: argparse.Namespace) -> int: ...


PROJECT_ERRORS: tuple[tuple[str, str], ...] = (
    ("learner.errors", "LearnerError"),
    ("executor.errors", "ExecutorError"),
    ("robot_models.errors", "RobotModelError"),
    ("pft.errors", "PftError"),
)
"""(module, class) of the root exception of each of the project's four packages."""


def _project_errors() -> tuple[type[BaseException], ...]:
    """The root exceptions of :data:`PROJECT_ERRORS`, imported when an error is to be caught.

    Importing ``learner`` or ``executor`` costs a noticeable fraction of a second, so the
    ``except`` clause calls this only once an exception propagates; a package that fails to
    import is left out rather than masking the error being handled.
    """
    errors: list[type[BaseException]] = []
    for module, name in PROJECT_ERRORS:
        try:
            errors.append(getattr(importlib.import_module(module), name))
        except (ImportError, AttributeError):
            continue
    return tuple(errors)


def _available() -> dict[str, tuple[str, str]]:
    """Subcommands whose module exists in this installation."""
    found = {}
    for name, (module, text) in COMMANDS.items():
        if importlib.util.find_spec(module.rsplit(".", 1)[0]) is None:
            continue
        try:
            if importlib.util.find_spec(module) is not None:
                found[name] = (module, text)
        except ModuleNotFoundError:
            continue
    return found


def version() -> str:
    """The installed version of the ``pft`` distribution (``pft --version``).

    From the package metadata (``pyproject.toml``'s ``version``); ``"unknown"`` when ``pft`` is
    run from a source tree that was never installed.
    """
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as installed

    try:
        return installed("pft")
    except PackageNotFoundError:
        return "unknown"


def main(argv: Sequence[str] | None = None) -> int:
    """Run ``pft``; returns the process exit status (0 success, 2 user error)."""
    argv = list(sys.argv[1:] if argv is None else argv)
    die_with_launcher()
    available = _available()
    parser = argparse.ArgumentParser(
        prog="pft", description="Probabilistic flow tubes: learn, adapt, execute."
    )
    parser.add_argument("--version", action="version", version=f"pft {version()}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    chosen = argv[0] if argv and argv[0] in available else None
    for name, (module, text) in available.items():
        p = sub.add_parser(name, help=text, description=text)
        if name == chosen:
            cast(_Command, importlib.import_module(module)).add_arguments(p)
    args = parser.parse_args(argv)
    if args.command is None:
        parser.print_help()
        return 2
    command = cast(_Command, importlib.import_module(available[args.command][0]))
    try:
        return int(command.run(args))
    except _project_errors() as exc:
        print(f"pft {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:  # the reader went away (``pft robots | head``): no traceback
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141


if __name__ == "__main__":
    raise SystemExit(main())
