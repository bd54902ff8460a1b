"""Progress bars only on a terminal: the ``--no-progress`` flag and its default.

Every command that draws a progress bar (``pft demo``, ``pft learner``, ``pft recovery``,
``pft experiment``) takes ``--no-progress`` (:func:`add_progress_argument`), and draws its bar
only when :func:`show_progress` says so: not with ``--no-progress``, and not when stderr is not a
terminal (a log file, a pipe, a service's journal), where a redrawn bar would write every
redraw (``make demo > log 2>&1`` wrote hundreds of KB of them).
"""

from __future__ import annotations

import argparse
import sys
from typing import TextIO


def add_progress_argument(parser: argparse.ArgumentParser, *aliases: str) -> None:
    """Add ``--no-progress`` (and ``aliases``, e.g. ``--quiet``) to ``parser``."""
    parser.add_argument(
        "--no-progress",
        *aliases,
        dest="no_progress",
        action="store_true",
        help="no progress bar (there is none anyway when stderr is not a terminal)",
    )


def show_progress(args: argparse.Namespace, stream: TextIO | None = None) -> bool:
    """Whether to draw a progress bar: no ``--no-progress`` and ``stream`` is a terminal.

    Args:
        args: the parsed arguments (``no_progress`` missing counts as False).
        stream: where the bar would go (default: ``sys.stderr``).
    """
    if getattr(args, "no_progress", False):
        return False
    out = sys.stderr if stream is None else stream
    try:
        return bool(out.isatty())
    except (AttributeError, ValueError):  # no isatty, or a closed stream
        return False
