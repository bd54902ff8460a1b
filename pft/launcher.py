"""The processes of the running system: ``pft`` subcommands started by name, always stopped.

One launcher for everything that starts ``pft`` processes: the demo (:mod:`pft.demo`), the
system tests (``tests/system/``) and the soak (``benchmarks/bench_soak.py``).

- :func:`pft_command`, :func:`client_args`: the command line of a ``pft`` subcommand with this
  interpreter, and the bus flags of a client of a router on loopback (multicast scouting off,
  one explicit endpoint).
- :class:`Processes`: a named set of subprocesses, each in a process group of its own, each
  one's stdout and stderr in ``LOGS/NAME.log``. :meth:`Processes.wait_for` waits for a
  condition and fails at once, with the processes' output, when a process exits under it
  (:meth:`Processes.wait_exit` waits for one that is to end by itself). When the set is closed
  (the ``with`` block ends, also after a failure) every process still running gets SIGTERM,
  and SIGKILL (its whole process group) after :data:`KILL_AFTER` seconds.
- :class:`LoopbackSystem`: the same, with this process as the Zenoh router on a free port of
  127.0.0.1; the processes join it as clients.

When something fails, the tail of every process's output is in the message: the launcher's own
errors (:class:`LaunchError`) carry it, and the ``with`` block adds it as a note to any other
exception but an interruption or an exit. The waits set ``__tracebackhide__``, so that under
pytest a failure points at the test's line rather than the launcher's.
"""

from __future__ import annotations

import dataclasses
import math
import os
import signal
import subprocess
import sys
import time
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path
from types import TracebackType
from typing import IO, Final, NamedTuple, TypeVar

import zenoh

from pft import bus
from pft.errors import PftError
from pft.parent import LAUNCHER_PID

T = TypeVar("T")

ROBOT = "athlete"
"""The robot name of the liveliness tokens awaited when none is given."""
STOP_TIMEOUT = 10.0
"""How long :meth:`Processes.stop` waits for a process to exit after SIGTERM [s]."""
KILL_AFTER = 5.0
"""How long closing the set waits after SIGTERM before SIGKILL [s]."""
SHUTDOWN_LIMIT = 2.0
"""A ``pft`` process must exit within this after SIGTERM [s] (``pft demo`` demands it)."""
TAIL_CHARS = 2000
"""How much of each process's output a failure message shows [characters]."""


def pft_command(*args: str) -> list[str]:
    """The command line of ``pft ARGS`` with this interpreter (``python -m pft ARGS``)."""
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


class LaunchError(PftError):
    """A process did not do what was awaited; the message has every process's output tail."""


_NOT_NOTED: Final = (LaunchError, KeyboardInterrupt, SystemExit, GeneratorExit)
"""What the ``with`` block adds no output note to: its own errors (their message has it), and
an interruption or an exit (not a failure)."""


class Stopped(NamedTuple):
    """How a process ended (unpacks as ``code, seconds``).

    Attributes:
        code: exit status (negative: killed by that signal).
        seconds: from SIGTERM to its exit [s] (0 when it had already exited; ``inf`` when it
            had to be killed).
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

    Use it as a context manager (``with Processes(logs) as procs:``) or call :meth:`close`. A
    name may be started again once its process has exited; its log is then appended to (a
    name's first start in the set replaces the log of an earlier set).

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
        if exc is not None and not isinstance(exc, _NOT_NOTED):
            self.annotate(exc)
        self.close()

    def _get(self, name: str) -> _Proc:
        if name not in self._by_name:
            raise KeyError(f"no process named {name!r}; started: {sorted(self._by_name)}")
        return self._by_name[name]

    def start(self, name: str, argv: Sequence[str], cwd: Path | None = None) -> None:
        """Start ``argv`` as process ``name``, in a process group of its own.

        Args:
            name: the process's name in this set (also its log's name).
            argv: the command line, e.g. ``pft_command("sim", ...)``.
            cwd: its working directory (None: this process's).

        Raises:
            RuntimeError: a process of that name is still running.
        """
        if name in self._by_name and self._by_name[name].popen.poll() is None:
            raise RuntimeError(f"process {name!r} is still running")
        log = open(self.logs / f"{name}.log", "ab" if name in self._by_name else "wb")
        try:
            popen = subprocess.Popen(
                list(argv),
                stdout=log,
                stderr=subprocess.STDOUT,
                stdin=subprocess.DEVNULL,
                # the process ends when this one does, however it ends (pft.parent)
                env=dict(os.environ, PYTHONUNBUFFERED="1", **{LAUNCHER_PID: str(os.getpid())}),
                cwd=cwd,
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

    def pid(self, name: str) -> int:
        """The process id of process ``name`` (its latest start)."""
        return self._get(name).popen.pid

    def exited(self) -> list[str]:
        """The processes that exited though nobody stopped, killed or awaited them."""
        return [p.name for p in self._all if not p.exit_expected and p.popen.poll() is not None]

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

    def fail(self, message: str) -> LaunchError:
        """A :class:`LaunchError` of ``message`` followed by every process's output tail."""
        return LaunchError(f"{message}\n{self.tails()}")

    def annotate(self, exc: BaseException, heading: str = "output of the processes") -> None:
        """Add every process's output tail to ``exc`` as a note, under ``heading``."""
        exc.add_note(f"{heading}:\n{self.tails()}")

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
            LaunchError: a watched process exited, or ``timeout`` passed; the message names it.
        """
        __tracebackhide__ = True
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
            LaunchError: it still runs after ``timeout``, or a watched process exited first.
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
            LaunchError: not within ``timeout`` [s], or a watched process exited first.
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
            LaunchError: a role is still missing after ``timeout``, or a process exited.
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

    def stop(self, name: str, timeout: float = STOP_TIMEOUT, check: bool = True) -> Stopped:
        """SIGTERM process ``name`` and wait for it to exit; kill its group if it does not.

        Args:
            name: the process.
            timeout: how long to wait for its exit [s].
            check: raise when it had to be killed (else return ``seconds`` = ``inf``).

        Returns:
            Its exit status and how long it took to exit.

        Raises:
            LaunchError: with ``check``, it did not exit within ``timeout`` (it is then killed).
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
            if check:
                raise self.fail(f"{name} did not exit within {timeout:g} s of SIGTERM") from None
            return Stopped(proc.popen.wait(), math.inf)
        return Stopped(code, time.monotonic() - t0)

    def stop_cleanly(self, name: str, within: float = SHUTDOWN_LIMIT) -> Stopped:
        """SIGTERM process ``name``; it must exit with status 0 in less than ``within`` [s].

        Raises:
            LaunchError: another exit status, or it took longer.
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

    def stop_all(self, timeout: float = KILL_AFTER) -> dict[str, Stopped]:
        """SIGTERM every running process at once; SIGKILL the group of any left after ``timeout``.

        Args:
            timeout: how long after the SIGTERMs the processes may take to exit [s].

        Returns:
            By name, in the order of their first start, how each one's latest process ended:
            its exit status and the time from the SIGTERMs until it was seen to exit (the
            processes are awaited in turn), 0 for one that had exited before, ``inf`` for one
            that had to be killed.
        """
        t0 = time.monotonic()
        signalled: set[int] = set()
        for proc in self._all:
            if proc.popen.poll() is None:
                proc.exit_expected = True
                proc.popen.send_signal(signal.SIGTERM)
                signalled.add(id(proc))
        deadline = t0 + timeout
        stopped: dict[str, Stopped] = {}
        for proc in self._all:
            try:
                code = proc.popen.wait(timeout=max(0.1, deadline - time.monotonic()))
                seconds = time.monotonic() - t0 if id(proc) in signalled else 0.0
            except subprocess.TimeoutExpired:
                _kill_group(proc.popen)
                code, seconds = proc.popen.wait(), math.inf
            proc.log.close()
            stopped[proc.name] = Stopped(code, seconds)
        return stopped

    def close(self) -> None:
        """Stop every process (:meth:`stop_all` with :data:`KILL_AFTER`); close their logs."""
        self.stop_all(KILL_AFTER)


def _kill_group(popen: subprocess.Popen[bytes]) -> None:
    """SIGKILL the process group of ``popen`` (its id is the process's) and reap the process."""
    if popen.poll() is None:  # not reaped yet: the group id is still this process's
        try:
            os.killpg(popen.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
    popen.wait(timeout=STOP_TIMEOUT)


class LoopbackSystem(Processes):
    """This process as the Zenoh router on a free port of 127.0.0.1, and its clients.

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
        return pft_command(command, *args, *client_args(self.port, self.connect_timeout))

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
