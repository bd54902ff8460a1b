"""The processes of a system test: started by name, waited for, always stopped.

Imported by the tests (pytest puts ``tests/`` on ``sys.path``); ``tests/system/conftest.py`` makes a
:class:`LoopbackSystem` the ``system`` fixture, and a plain :class:`Processes` the ``procs``
fixture (for tests that bring their own bus: a ``pft router`` process, network namespaces).

- :func:`pft`, :func:`client_args`: the command line of a ``pft`` command with this
  interpreter, and the bus flags of a client of a router on loopback (multicast scouting off,
  one explicit endpoint).
- :class:`Processes`: a named set of subprocesses. Each one's stdout and stderr go to
  ``LOGS/NAME.log``; :meth:`Processes.wait_for` waits for a condition and fails at once, with
  the processes' output, when a process exits under it (:meth:`Processes.wait_exit` waits for
  one that is to end by itself); when the set is closed (the ``with`` block or the fixture
  ends, also after a failure) every process still running gets SIGTERM, and SIGKILL (its whole
  process group) after :data:`KILL_AFTER` seconds.
- :class:`LoopbackSystem`: the same, with this test process as the Zenoh router on a free
  port of 127.0.0.1; the processes join it as clients.
- :class:`Samples`: the payloads the processes put on a key, as they arrive.

When something fails, the tail of every process's output is in the message: the helper's own
errors (:class:`ProcessError`) carry it, and :func:`annotate` adds it as a note to any other
exception (the ``with`` block does this, and the fixture's report hook for failures in a test).
"""

from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, NamedTuple, TypeVar

import pytest
import zenoh

from pft import bus

T = TypeVar("T")

ROBOT = "athlete"
STOP_TIMEOUT = 10.0
"""How long :meth:`Processes.stop` waits for a process to exit after SIGTERM [s]."""
KILL_AFTER = 5.0
"""How long closing the set waits after SIGTERM before SIGKILL [s]."""
SHUTDOWN_LIMIT = 2.0
"""A ``pft`` process must exit within this after SIGTERM [s] (as ``pft demo`` demands)."""
TAIL_CHARS = 2000
"""How much of each process's output a failure message shows [characters]."""


def pft(*args: str) -> list[str]:
    """The command line of ``pft ARGS`` with this interpreter."""
    return [sys.executable, "-m", "pft", *args]


def client_args(port: int, connect_timeout: float = 10.0, config: Path | None = None) -> list[str]:
    """Bus flags of a client of the router on ``tcp/127.0.0.1:<port>``, scouting off.

    Args:
        port: the router's TCP port on 127.0.0.1.
        connect_timeout: how long the client keeps trying to reach the router [s].
        config: a Zenoh JSON5 configuration file read first (the flags override it), or None.
    """
    flags = [
        "--mode", "client", "--connect", f"tcp/127.0.0.1:{int(port)}", "--no-multicast",
        "--connect-timeout", f"{connect_timeout:g}",
    ]  # fmt: skip
    return flags if config is None else ["--config", str(config), *flags]


class ProcessError(AssertionError):
    """A process did not do what the test needs; the message has every process's output tail."""


class Stopped(NamedTuple):
    """How a process ended (unpacks as ``code, seconds``).

    Attributes:
        code: exit status (negative: killed by that signal).
        seconds: from SIGTERM to its exit [s] (0 when it had already exited).
    """

    code: int
    seconds: float


@dataclasses.dataclass
class _Proc:
    name: str
    popen: subprocess.Popen[bytes]
    log: IO[bytes]
    exit_expected: bool = False


class Processes:
    """A named set of subprocesses; all of them stopped when the set is closed.

    Use it as a context manager (``with Processes(logs) as procs:``) or through a fixture that
    calls :meth:`close`. A name may be started again once its process has exited.

    Args:
        logs: folder of the processes' output (``NAME.log``: stdout and stderr as written).
    """

    def __init__(self, logs: Path) -> None:
        self.logs = Path(logs)
        self.logs.mkdir(parents=True, exist_ok=True)
        self._by_name: dict[str, _Proc] = {}
        self._all: list[_Proc] = []

    def __enter__(self) -> Processes:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        if exc is not None:
            annotate(exc, self)
        self.close()

    def _get(self, name: str) -> _Proc:
        if name not in self._by_name:
            raise KeyError(f"no process named {name!r}; started: {sorted(self._by_name)}")
        return self._by_name[name]

    def start(self, name: str, argv: Sequence[str]) -> None:
        """Start ``argv`` as process ``name``, in a process group of its own.

        Args:
            name: the process's name in this set (also its log's name).
            argv: the command line.

        Raises:
            RuntimeError: a process of that name is still running.
        """
        if name in self._by_name and self._by_name[name].popen.poll() is None:
            raise RuntimeError(f"process {name!r} is still running")
        log = open(self.logs / f"{name}.log", "ab")  # appended to when started again
        try:
            popen = subprocess.Popen(
                list(argv),
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                env=dict(os.environ, PYTHONUNBUFFERED="1"),
                start_new_session=True,
            )
        except OSError:
            log.close()
            raise
        proc = _Proc(name, popen, log)
        self._by_name[name] = proc
        self._all.append(proc)

    def running(self, name: str) -> bool:
        """Whether process ``name`` is running."""
        return self._get(name).popen.poll() is None

    def output(self, name: str) -> str:
        """Everything process ``name`` wrote so far (stdout and stderr, every start of it)."""
        self._get(name)
        return (self.logs / f"{name}.log").read_text(encoding="utf-8", errors="replace")

    def tails(self, chars: int = TAIL_CHARS) -> str:
        """The last ``chars`` characters of every process's output, each under a heading."""
        parts = []
        for name, proc in self._by_name.items():
            code = proc.popen.poll()
            state = "running" if code is None else f"exited with code {code}"
            text = self.output(name)
            cut = f"last {chars} of {len(text)} characters" if len(text) > chars else "output"
            parts.append(f"----- {name} (pid {proc.popen.pid}, {state}), {cut} -----\n")
            parts.append(text[-chars:].rstrip("\n") + "\n" if text else "(no output)\n")
        return "".join(parts) if parts else "(no process was started)\n"

    def fail(self, message: str) -> ProcessError:
        """A :class:`ProcessError` of ``message`` followed by every process's output tail."""
        return ProcessError(f"{message}\n{self.tails()}")

    def wait_for(
        self,
        condition: Callable[[], T],
        timeout: float,
        what: str | Callable[[], str],
        interval: float = 0.05,
        watch: Iterable[str] | None = None,
    ) -> T:
        """Poll ``condition`` until it returns a true value, and return that value.

        Args:
            condition: called every ``interval`` [s]; what it returns is tested for truth.
            timeout: how long to wait [s].
            what: what is awaited, for the failure message (or a function that says it then).
            interval: time between calls [s].
            watch: processes that must keep running meanwhile; None: every process of the set
                that was not stopped, killed or awaited (:meth:`wait_exit`) through it.

        Raises:
            ProcessError: a watched process exited, or ``timeout`` passed; the message names it.
        """
        __tracebackhide__ = True  # pytest shows the test's line, not this one
        names = [p.name for p in self._all if not p.exit_expected] if watch is None else watch
        watched = [self._get(name) for name in names]
        deadline = time.monotonic() + timeout
        while True:
            value = condition()
            if value:
                return value
            for proc in watched:
                code = proc.popen.poll()
                if code is not None:
                    text = what() if callable(what) else what
                    raise self.fail(f"{proc.name} exited with code {code} while awaiting {text}")
            if time.monotonic() >= deadline:
                text = what() if callable(what) else what
                raise self.fail(f"{text}: not within {timeout:g} s")
            time.sleep(interval)

    def wait_exit(self, name: str, timeout: float, watch: Iterable[str] | None = None) -> int:
        """Wait until process ``name`` exits by itself (a helper that ends its run, a probe).

        Its exit is then expected: later waits do not watch it.

        Args:
            name: the process.
            timeout: how long to wait [s].
            watch: processes that must keep running meanwhile; None: every other process of
                the set that was not stopped, killed or awaited through it.

        Returns:
            Its exit status (negative: killed by that signal).

        Raises:
            ProcessError: it still runs after ``timeout``, or a watched process exited first.
        """
        __tracebackhide__ = True
        proc = self._get(name)
        if watch is None:
            watch = [p.name for p in self._all if not p.exit_expected and p.name != name]

        def exited() -> bool:
            return proc.popen.poll() is not None

        self.wait_for(exited, timeout, f"{name} to exit", watch=watch)
        proc.exit_expected = True
        return proc.popen.wait()

    def wait_for_output(self, name: str, text: str, timeout: float) -> None:
        """Wait until process ``name`` has written ``text`` (stdout or stderr).

        Raises:
            ProcessError: not within ``timeout`` [s], or a watched process exited first.
        """
        __tracebackhide__ = True
        what = f"{text!r} in the output of {name}"
        self.wait_for(lambda: text in self.output(name), timeout, what, interval=0.01)

    def wait_alive(
        self,
        roles: Iterable[str],
        timeout: float,
        session: zenoh.Session | None = None,
        robot: str = ROBOT,
    ) -> None:
        """Wait until every role of ``roles`` has its liveliness token on the bus.

        Args:
            roles: e.g. ``["robot", "executor"]``.
            timeout: how long to wait [s].
            session: an open session on the bus; None: the set's own (:meth:`bus_session`).
            robot: the robot name of the tokens ``pft/alive/<robot>/<role>``.

        Raises:
            ProcessError: a role is still missing after ``timeout``, or a process exited.
        """
        __tracebackhide__ = True
        asked = session if session is not None else self.bus_session()
        wanted = set(roles)
        missing = set(wanted)

        def all_alive() -> bool:
            nonlocal missing
            missing = wanted - bus.alive_roles(asked, robot, timeout=0.5)
            return not missing

        def what() -> str:
            return f"the liveliness of {sorted(wanted)} (missing: {sorted(missing)})"

        self.wait_for(all_alive, timeout, what, interval=0.1)

    def bus_session(self) -> zenoh.Session:
        """The session this set asks the bus on when none is given.

        Raises:
            RuntimeError: a plain set has none; pass the session.
        """
        raise RuntimeError("these processes have no bus session of their own: pass `session`")

    def stop(self, name: str, timeout: float = STOP_TIMEOUT) -> Stopped:
        """SIGTERM process ``name`` and wait for it to exit.

        Args:
            name: the process.
            timeout: how long to wait for its exit [s].

        Returns:
            Its exit status and how long it took to exit.

        Raises:
            ProcessError: it did not exit within ``timeout`` (it is then killed).
        """
        __tracebackhide__ = True
        proc = self._get(name)
        proc.exit_expected = True
        t0 = time.monotonic()
        if proc.popen.poll() is None:
            proc.popen.send_signal(signal.SIGTERM)
        try:
            code = proc.popen.wait(timeout=timeout)
        except subprocess.TimeoutExpired:
            _kill_group(proc.popen)
            raise self.fail(f"{name} did not exit within {timeout:g} s of SIGTERM") from None
        return Stopped(code, time.monotonic() - t0)

    def stop_cleanly(self, name: str, within: float = SHUTDOWN_LIMIT) -> Stopped:
        """SIGTERM process ``name``; it must exit with status 0 in less than ``within`` [s].

        Raises:
            ProcessError: another exit status, or it took longer.
        """
        __tracebackhide__ = True
        stopped = self.stop(name)
        if stopped.code != 0 or stopped.seconds >= within:
            raise self.fail(
                f"{name} exited with code {stopped.code} {stopped.seconds:.2f} s after SIGTERM; "
                f"expected code 0 in less than {within:g} s"
            )
        return stopped

    def kill(self, name: str) -> None:
        """SIGKILL process ``name`` and its process group (a crash: no clean-up of its own)."""
        proc = self._get(name)
        proc.exit_expected = True
        _kill_group(proc.popen)

    def close(self) -> None:
        """SIGTERM every running process, SIGKILL what is left after :data:`KILL_AFTER` s."""
        for proc in self._all:
            if proc.popen.poll() is None:
                proc.exit_expected = True
                proc.popen.send_signal(signal.SIGTERM)
        deadline = time.monotonic() + KILL_AFTER
        for proc in self._all:
            try:
                proc.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
            except subprocess.TimeoutExpired:
                _kill_group(proc.popen)
            proc.log.close()


def _kill_group(popen: subprocess.Popen[bytes]) -> None:
    """SIGKILL the process group of ``popen`` (its id is the process's) and reap the process."""
    if popen.poll() is None:  # not reaped yet: the group id is still this process's
        try:
            os.killpg(popen.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    popen.wait(timeout=STOP_TIMEOUT)


def annotate(exc: BaseException, procs: Processes) -> None:
    """Add every process's output tail to ``exc`` as a note.

    Not to a :class:`ProcessError` (its message has it already), nor to a KeyboardInterrupt,
    a skip or an exit; to ``pytest.fail`` and pytest-timeout's failure, yes.
    """
    if isinstance(exc, Exception | pytest.fail.Exception) and not isinstance(exc, ProcessError):
        exc.add_note(f"output of the test's processes:\n{procs.tails()}")


class LoopbackSystem(Processes):
    """This test process as the Zenoh router on a free port of 127.0.0.1, and its clients.

    Entering opens the router session (:func:`pft.bus.loopback`: listening on
    ``tcp/127.0.0.1:<port>``, multicast scouting off, no scouting delay); closing stops the
    processes first, then closes the session.

    Args:
        logs: folder of the processes' output.
        connect_timeout: how long each client keeps trying to reach the router [s].
        config_file: a Zenoh JSON5 configuration file the router's session reads first (the
            loopback options override it), or None.

    Attributes:
        port: the router's TCP port.
        session: the router's session (valid inside the ``with`` block).
    """

    def __init__(
        self, logs: Path, connect_timeout: float = 10.0, config_file: Path | None = None
    ) -> None:
        super().__init__(logs)
        self.connect_timeout = connect_timeout
        self.config_file = config_file
        self.port = bus.free_tcp_port()
        self._session: zenoh.Session | None = None

    @property
    def session(self) -> zenoh.Session:
        """The router's session.

        Raises:
            RuntimeError: the system is not open.
        """
        if self._session is None:
            raise RuntimeError("the loopback system is not open: use it in a `with` block")
        return self._session

    def __enter__(self) -> LoopbackSystem:
        options = bus.loopback(self.port, mode="router", listen=True)
        self._session = bus.open_session(dataclasses.replace(options, config_file=self.config_file))
        return self

    def client(self, command: str, *args: str) -> list[str]:
        """The command line of ``pft COMMAND ARGS`` as a client of this router."""
        return pft(command, *args, *client_args(self.port, self.connect_timeout))

    def bus_session(self) -> zenoh.Session:
        """The router's session (:attr:`session`)."""
        return self.session

    def close(self) -> None:
        """Stop the processes (:meth:`Processes.close`), then close the router's session."""
        try:
            super().close()
        finally:
            if self._session is not None:
                self._session.close()
                self._session = None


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
