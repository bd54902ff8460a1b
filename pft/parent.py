"""A process started by :mod:`pft.launcher` ends when the launcher does.

:class:`pft.launcher.Processes` starts every process with ``PFT_LAUNCHER_PID`` set to its own
process id. :func:`die_with_launcher`, the first thing ``pft`` does, asks Linux to send this
process SIGTERM when the launcher dies (``prctl(PR_SET_PDEATHSIG)``), however it dies: a
``pft demo`` killed by SIGKILL no longer leaves its learner, simulator and executor running.
SIGTERM is the signal every service already stops cleanly on. When the launcher is gone
before the request is made, the process stops at once. Elsewhere (not Linux, no variable)
nothing happens.
"""

from __future__ import annotations

import ctypes
import os
import signal
import sys
from typing import Final

LAUNCHER_PID: Final = "PFT_LAUNCHER_PID"
"""The environment variable naming the launcher's process id."""

_PR_SET_PDEATHSIG: Final = 1


def die_with_launcher() -> bool:
    """Have SIGTERM sent to this process when its launcher dies; True when requested.

    The variable is removed from this process's environment, so the processes it starts
    itself do not inherit it.
    """
    value = os.environ.pop(LAUNCHER_PID, None)
    if value is None or not sys.platform.startswith("linux"):
        return False
    try:
        launcher = int(value)
        libc = ctypes.CDLL(None, use_errno=True)
        if libc.prctl(_PR_SET_PDEATHSIG, int(signal.SIGTERM), 0, 0, 0) != 0:
            return False
    except (ValueError, OSError, AttributeError):
        return False
    if os.getppid() != launcher:  # the launcher died before the request was made
        os.kill(os.getpid(), signal.SIGTERM)
    return True
