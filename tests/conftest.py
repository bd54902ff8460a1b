"""Fixtures of the system tests: the ``system`` of :mod:`processes`, and its failure report."""

from collections.abc import Iterator
from pathlib import Path

import pytest
from processes import LoopbackSystem, annotate

_SYSTEM = pytest.StashKey[LoopbackSystem]()


@pytest.fixture
def system(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[LoopbackSystem]:
    """This test as the Zenoh router on loopback; its processes are stopped at the end.

    Logs go to ``<tmp_path>/logs/NAME.log``; when the test fails, its message ends with the
    tail of every process's output.
    """
    with LoopbackSystem(tmp_path / "logs") as opened:
        request.node.stash[_SYSTEM] = opened
        yield opened


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> None:
    """Before the report of a failed phase is made, add the processes' output to its error."""
    system = item.stash.get(_SYSTEM, None)
    if system is not None and call.excinfo is not None:
        annotate(call.excinfo.value, system)
