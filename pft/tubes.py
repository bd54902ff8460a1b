"""The learned tube as the executor receives it: the one conversion between the two libraries.

:mod:`learner` makes :class:`learner.tube.Tube`; :mod:`executor` runs
:class:`executor.tube.TubeSpec`. Neither knows the other, so every place in the system that
hands a learned tube to the executor (the daemon, the recovery harness, tests and benchmarks)
goes through :func:`tube_spec`.

A tube payload from the bus becomes executable in :func:`prepare_tube`: parsed and checked
(:func:`learner.io.tube_file.tube_from_json`), its id computed once, checked for execution
(:func:`executor.tube.check_tube`) and everything the executor derives from the tube alone
precomputed (:meth:`executor.tube.TubeData.precompute`). For the largest tube the format
allows that takes about a second and holds Python's interpreter lock for most of it (the JSON
parser alone holds it for over 100 ms), so the executor daemon does it in another process:
:class:`TubePreparer` runs a Python process of its own at a lower priority and hands it one payload
at a time over a pipe; the daemon's control thread only receives the prepared
:class:`~executor.tube.TubeData` (``docs/bus.md``, The control loop).
"""

from __future__ import annotations

import logging
import math
import os
import pickle
import struct
import subprocess
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import IO, Final

from executor.errors import ExecutorError
from executor.tube import TubeData, TubeSpec, check_tube
from learner.errors import LearnerError
from learner.tube import Tube
from pft.errors import PftError

log = logging.getLogger("pft.tubes")

_FRAME: Final = struct.Struct("<Q")
"""A message on the preparer's pipes: its length, then the bytes (pickle of a tuple)."""

_CHILD: Final = "import sys; from pft.tubes import main; raise SystemExit(main(sys.argv[1:]))"
"""The preparer process's program (``python -c``; as ``-m pft.tubes`` its classes would be
``__main__``'s, which the daemon cannot unpickle)."""

PREPARER_NICE: Final = 10
"""How much the preparer process lowers its priority (``os.nice``), so that on a busy machine
the control loop gets the processor first."""


def tube_spec(tube: Tube, tube_id: str | None = None) -> TubeSpec:
    """The executor's view of a learned tube (arrays shared, not copied: both are read-only).

    Args:
        tube: the learned tube.
        tube_id: its id when already computed (:meth:`learner.tube.Tube.id` hashes the whole
            tube: a second of work for the largest), or None to compute it.

    Returns:
        Its id, label, step time, frame, mean, covariance, contact schedule and environment
        points, unchecked: :func:`executor.tube.check_tube` (called by the executor) checks
        them.
    """
    return TubeSpec(
        id=tube.id() if tube_id is None else tube_id,
        label=tube.label,
        dt=tube.dt,
        frame=tube.frame,
        mean=tube.mean,
        covariance=tube.covariance,
        contact=tube.contact,
        environment=dict(tube.environment.positions),
    )


def data_spec(data: TubeData) -> TubeSpec:
    """A :class:`~executor.tube.TubeSpec` of checked tube data (to build an executor from)."""
    return TubeSpec(
        id=data.id,
        label=data.label,
        dt=data.dt,
        frame="world",
        mean=data.mean,
        covariance=data.covariance,
        contact=data.contact,
        environment=dict(data.environment),
    )


@dataclass(frozen=True)
class PreparedTube:
    """A tube payload made executable, or why it is not.

    Attributes:
        source: where the payload came from (for messages).
        data: the checked tube with its precomputed values, or None when rejected.
        n_steps: its number of steps (0 when rejected).
        duration: its duration [s] (0 when rejected).
        error: why it was rejected (the checker's message naming the field or step), or None.
        prepare_ms: time the preparation took [ms] (wall clock, in the preparing process).
    """

    source: str
    data: TubeData | None
    n_steps: int
    duration: float
    error: str | None
    prepare_ms: float

    @property
    def tube_id(self) -> str:
        """The tube's id ("" when rejected)."""
        return self.data.id if self.data is not None else ""


def prepare_tube(payload: bytes, source: str) -> PreparedTube:
    """Parse, check and precompute a ``pft.tube/1`` payload, in any process.

    Args:
        payload: the payload (the caller has checked it against the bus's size cap).
        source: names the payload in messages (a key, "query pft/<robot>/tube").

    Returns:
        The prepared tube; a payload the learner's or the executor's checks refuse gives a
        :class:`PreparedTube` with ``error`` set (never an exception).
    """
    from learner.io.tube_file import tube_from_json

    t0 = time.perf_counter()
    try:
        tube = tube_from_json(payload, source)
        data = check_tube(tube_spec(tube, tube.id())).precompute()
    except (LearnerError, ExecutorError, PftError) as exc:
        return PreparedTube(source, None, 0, 0.0, str(exc), 1e3 * (time.perf_counter() - t0))
    ms = 1e3 * (time.perf_counter() - t0)
    return PreparedTube(source, data, tube.n_steps, tube.duration, None, ms)


class PreparerError(PftError):
    """The tube preparer process failed (it died, or answered what it should not)."""


def _write(stream: IO[bytes], data: bytes) -> None:
    stream.write(_FRAME.pack(len(data)))
    stream.write(data)
    stream.flush()


def _read(stream: IO[bytes]) -> bytes | None:
    """One framed message, or None at the end of the stream."""
    head = stream.read(_FRAME.size)
    if len(head) < _FRAME.size:
        return None
    (size,) = _FRAME.unpack(head)
    data = stream.read(size)
    if len(data) < size:
        return None
    return data


def serve(stdin: IO[bytes], stdout: IO[bytes]) -> int:
    """The preparer process's loop: (payload, source) in, a pickled :class:`PreparedTube` out.

    Returns 0 when its input ends (the daemon closed it).
    """
    while True:
        message = _read(stdin)
        if message is None:
            return 0
        source_len = struct.unpack_from("<I", message)[0]
        source = message[4 : 4 + source_len].decode("utf-8", "replace")
        payload = message[4 + source_len :]
        try:
            prepared = prepare_tube(payload, source)
        except Exception as exc:  # a bug here must not kill the preparer
            prepared = PreparedTube(source, None, 0, 0.0, f"tube preparer failed: {exc!r}", 0.0)
        _write(stdout, pickle.dumps(prepared, protocol=pickle.HIGHEST_PROTOCOL))


class TubePreparer:
    """Tube payloads prepared in another process (:func:`prepare_tube`), one at a time.

    :meth:`submit` stores the newest payload (an older one not yet sent is dropped unread);
    a thread of this process sends it to the preparer process, at most one per
    ``min_interval`` seconds, waits for the answer (blocked in a read, so without Python's
    interpreter lock) and calls ``on_ready`` with the :class:`PreparedTube`, on that thread. A
    preparer process that dies is restarted; the payload it held is answered with an error.

    Args:
        on_ready: called with every prepared tube (on the preparer's thread).
        min_interval: at most one payload per this interval [s] is prepared.
        nice: the preparer process's ``os.nice`` increment.
    """

    def __init__(
        self,
        on_ready: Callable[[PreparedTube], None],
        min_interval: float = 0.0,
        nice: int = PREPARER_NICE,
    ) -> None:
        self.on_ready = on_ready
        self.min_interval = float(min_interval)
        self.nice = int(nice)
        self._lock = threading.Lock()
        self._pending: tuple[bytes, str] | None = None
        self._wake = threading.Event()
        self._stop = threading.Event()
        self._proc: subprocess.Popen[bytes] | None = None
        self.prepared = 0
        """Payloads prepared so far."""
        self.dropped = 0
        """Payloads replaced by a newer one before they were sent."""
        self.restarts = 0
        """Times the preparer process was restarted."""
        self._start_process()
        self._thread = threading.Thread(target=self._run, name="pft-tube-preparer", daemon=True)
        self._thread.start()

    def _start_process(self) -> None:
        self._proc = subprocess.Popen(
            [sys.executable, "-c", _CHILD, "--nice", str(self.nice)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )

    @property
    def pid(self) -> int | None:
        """The preparer process's id (None once closed)."""
        return None if self._proc is None else self._proc.pid

    def submit(self, payload: bytes, source: str) -> None:
        """Prepare ``payload`` next (replacing a payload not yet sent); never blocks."""
        with self._lock:
            if self._pending is not None:
                self.dropped += 1
            self._pending = (payload, source)
        self._wake.set()

    def _take(self) -> tuple[bytes, str] | None:
        with self._lock:
            pending, self._pending = self._pending, None
        return pending

    def _run(self) -> None:
        next_at = -math.inf
        while not self._stop.is_set():
            self._wake.wait(0.1)
            delay = next_at - time.monotonic()
            if delay > 0:
                self._stop.wait(delay)
                continue
            self._wake.clear()
            pending = self._take()
            if pending is None:
                continue
            prepared = self._ask(*pending)
            if prepared is None:  # closing
                return
            self.prepared += 1
            next_at = time.monotonic() + self.min_interval
            try:
                self.on_ready(prepared)
            except Exception:  # the daemon's callback failing must not end the preparer
                log.exception("tube preparer: the callback failed")

    def _ask(self, payload: bytes, source: str) -> PreparedTube | None:
        """Send one payload and read its answer; restart a dead preparer process."""
        name = source.encode("utf-8")
        message = struct.pack("<I", len(name)) + name + payload
        proc = self._proc
        try:
            if proc is None or proc.stdin is None or proc.stdout is None:
                raise PreparerError("no preparer process")
            _write(proc.stdin, message)
            answer = _read(proc.stdout)
            if answer is None:
                raise PreparerError("its output ended")
            prepared = pickle.loads(answer)
            if not isinstance(prepared, PreparedTube):
                raise PreparerError(f"it answered a {type(prepared).__name__}")
            return prepared
        except (OSError, EOFError, PreparerError, pickle.UnpicklingError, AttributeError) as exc:
            if self._stop.is_set():
                return None
            code = proc.poll() if proc is not None else None
            reason = f"the tube preparer process failed ({exc}; exit status {code})"
            log.error("%s while preparing a tube from %s; restarting it", reason, source)
            self._kill()
            self.restarts += 1
            self._start_process()
            return PreparedTube(source, None, 0, 0.0, reason, 0.0)

    def _kill(self) -> None:
        proc = self._proc
        if proc is None:
            return
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                try:
                    stream.close()
                except OSError:
                    pass
        try:
            proc.wait(timeout=1.0)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait(timeout=5.0)

    def close(self) -> None:
        """Stop the thread and the preparer process (its input closed, then killed)."""
        self._stop.set()
        self._wake.set()
        self._kill()
        self._thread.join(timeout=2.0)
        self._proc = None

    def __enter__(self) -> TubePreparer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def main(argv: list[str] | None = None) -> int:
    """The preparer process (:func:`serve` on stdin/stdout); ``argv`` may be ``--nice N``."""
    args = sys.argv[1:] if argv is None else argv
    if len(args) == 2 and args[0] == "--nice":
        try:
            os.nice(int(args[1]))
        except (OSError, ValueError):
            pass
    # the answers get their own copy of stdout; anything else printed goes to stderr
    answers = os.fdopen(os.dup(sys.stdout.fileno()), "wb")
    os.dup2(sys.stderr.fileno(), sys.stdout.fileno())
    with answers:
        return serve(sys.stdin.buffer, answers)


__all__ = [
    "PreparedTube",
    "PreparerError",
    "TubePreparer",
    "data_spec",
    "prepare_tube",
    "tube_spec",
]
