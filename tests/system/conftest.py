"""Fixtures of the system tests: the processes of :mod:`pft.launcher`, and their failure report."""

from collections.abc import Iterator
from pathlib import Path

import pytest
from demo_run import DemoRun, run_demo
from processes import annotate

from pft.launcher import LoopbackSystem, Processes

_PROCESSES = pytest.StashKey[Processes]()


@pytest.fixture
def system(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[LoopbackSystem]:
    """This test as the Zenoh router on loopback; its processes are stopped at the end.

    Logs go to ``<tmp_path>/logs/NAME.log``; when the test fails, its message ends with the
    tail of every process's output.
    """
    with LoopbackSystem(tmp_path / "logs") as opened:
        request.node.stash[_PROCESSES] = opened
        yield opened


@pytest.fixture
def procs(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[Processes]:
    """A named set of processes with no router of its own (the test brings the bus).

    Stopped at the end; logs and the failure report as for :func:`system`.
    """
    with Processes(tmp_path / "logs") as opened:
        request.node.stash[_PROCESSES] = opened
        yield opened


@pytest.fixture(scope="session")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> DemoRun:
    """One ``pft demo --ros2`` run (:mod:`demo_run`), shared by the tests that read it."""
    return run_demo(tmp_path_factory.mktemp("demo_run") / "demo_out")


@pytest.hookimpl(tryfirst=True)
def pytest_runtest_makereport(item: pytest.Item, call: pytest.CallInfo[None]) -> None:
    """Before the report of a failed phase is made, add the processes' output to its error."""
    opened = item.stash.get(_PROCESSES, None)
    if opened is not None and call.excinfo is not None:
        annotate(call.excinfo.value, opened)
