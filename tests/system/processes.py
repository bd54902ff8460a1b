"""What the system tests add to the launcher (:mod:`pft.launcher`): a pytest-aware failure
note, and a collector of the payloads put on a key.

Imported by the tests (pytest puts ``tests/system/`` on ``sys.path``); ``conftest.py`` makes a
:class:`pft.launcher.LoopbackSystem` the ``system`` fixture and a plain
:class:`pft.launcher.Processes` the ``procs`` fixture (for tests that bring their own bus: a
``pft router`` process, network namespaces), and adds :func:`annotate`'s note to a failed test.

- :func:`annotate`: every process's output tail as a note of a test's failure.
- :class:`Samples`: the payloads the processes put on a key, as they arrive.
- :func:`query`: every reply to a query, ``("ok", bytes)`` or ``("err", text)``.
"""

from __future__ import annotations

import threading

import pytest
import zenoh

from pft.launcher import LaunchError, Processes


def annotate(exc: BaseException, procs: Processes) -> None:
    """Add every process's output tail to ``exc`` as a note.

    Not to a :class:`pft.launcher.LaunchError` (its message has it already), nor to a
    KeyboardInterrupt, a skip or an exit; to ``pytest.fail`` and pytest-timeout's failure, yes.
    """
    if isinstance(exc, Exception | pytest.fail.Exception) and not isinstance(exc, LaunchError):
        procs.annotate(exc, "output of the test's processes")


class Samples:
    """Every payload put on a key expression, in arrival order; the callback only appends.

    Args:
        session: an open session.
        key: the key expression, e.g. ``"pft/athlete/state"``.

    Attributes:
        items: the payloads so far (appended to by Zenoh's thread: read, never change it).
    """

    def __init__(self, session: zenoh.Session, key: str) -> None:
        self.key = key
        self.items: list[bytes] = []
        self._arrived = threading.Condition()
        self._sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        with self._arrived:
            self.items.append(sample.payload.to_bytes())
            self._arrived.notify_all()

    def wait(self, n: int, timeout: float) -> list[bytes]:
        """The payloads once at least ``n`` have arrived.

        Raises:
            AssertionError: fewer within ``timeout`` [s]; says how many came.
        """
        __tracebackhide__ = True
        with self._arrived:
            if not self._arrived.wait_for(lambda: len(self.items) >= n, timeout):
                raise AssertionError(
                    f"{n} samples on {self.key} expected within {timeout:g} s, "
                    f"got {len(self.items)}"
                )
            return list(self.items)


def query(
    session: zenoh.Session, selector: str, payload: bytes | None = None
) -> list[tuple[str, object]]:
    """Every reply to ``session.get(selector, payload)``: ``("ok", bytes)`` or ``("err", text)``."""
    out: list[tuple[str, object]] = []
    for reply in session.get(selector, payload=payload, timeout=10.0):
        if reply.ok is not None:
            out.append(("ok", reply.ok.payload.to_bytes()))
        else:
            out.append(("err", reply.err.payload.to_string()))
    return out
