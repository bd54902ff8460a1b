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

import dataclasses
import json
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
from pathlib import Path
from typing import IO, Any, Final

import zenoh

from executor.errors import ExecutorError
from executor.tube import TubeData, TubeSpec, check_tube
from learner.errors import LearnerError
from learner.tube import Tube
from pft import bus
from pft.errors import PftError

log = logging.getLogger("pft.tubes")

_FRAME: Final = struct.Struct("<Q")
"""A message on the preparer's pipes: its length, then the bytes (pickle of a tuple)."""

_CHILD: Final = "import sys; from pft.tubes import main; raise SystemExit(main(sys.argv[1:]))"
"""The preparer process's program (``python -c``; as ``-m pft.tubes`` its classes would be
``__main__``'s, which the daemon cannot unpickle)."""

PREPARER_DUTY: Final = 0.25
"""The most of its time the preparer process spends preparing: after a preparation that took
T it waits at least ``T (1 - duty) / duty`` before the next (3 T), besides
``min_interval``. Its priority keeps it from taking the processor from the control loop, not
from slowing it (caches and memory bandwidth are shared, and a virtual machine's processors
may be hyperthreads of one core): the duty cycle bounds what a flood of the largest tubes
costs. With it, ``benchmarks/bench_flood.py`` measured the flood's cost to the executor's
tick within the run-to-run spread of the loaded test machine; without it, tick p99 rose
from 13 to 19 ms in one run (it is not certain which of these causes it was)."""

PREPARER_NICE: Final = 19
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


@dataclass(frozen=True)
class TubeSource:
    """Where the preparer process takes tube payloads from by itself: the bus.

    Attributes:
        options: how to join the bus (the daemon's own options; the preparer's session
            listens on nothing).
        key: the tube key, ``pft/<robot>/tube``.
        query_timeout: the preparer asks ``key`` (the learner's queryable) at its start and
            again every this many seconds until it has prepared a valid tube [s].
        record: also hand back every payload taken, for a recording.
    """

    options: bus.BusOptions
    key: str
    query_timeout: float = 1.0
    record: bool = False

    def to_json(self) -> dict[str, Any]:
        """The JSON the preparer process is started with."""
        o = self.options
        return {
            "options": {
                "config_file": None if o.config_file is None else str(o.config_file),
                "mode": o.mode,
                "connect": list(o.connect),
                "multicast": o.multicast,
                "connect_timeout": o.connect_timeout,
                "scouting_delay": o.scouting_delay,
            },
            "key": self.key,
            "query_timeout": self.query_timeout,
            "record": self.record,
        }


def open_listenless_session(options: bus.BusOptions) -> zenoh.Session:
    """A session of ``options`` that listens on nothing.

    The ``listen`` endpoints, also a configuration file's, stay another session's: this one
    is a second link of the same process (or of its preparer) to the bus.

    Raises:
        BusConfigError: as :func:`pft.bus.open_session`.
    """
    config = bus.make_config(dataclasses.replace(options, listen=()))
    try:
        config.insert_json5("listen/endpoints", "[]")
        return zenoh.open(config)
    except zenoh.ZError as exc:
        where = str(options.config_file) if options.config_file else "zenoh session (tubes)"
        raise bus.BusConfigError(where, f"cannot open the session: {exc}") from exc


def _write(stream: IO[bytes], *parts: bytes) -> None:
    """One framed message made of ``parts`` (written one after the other, not joined)."""
    stream.write(_FRAME.pack(sum(len(p) for p in parts)))
    for part in parts:
        stream.write(part)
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


class _Newest:
    """The newest payload waiting (older ones are dropped unread), and when one came."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._item: tuple[Any, str] | None = None
        self.event = threading.Event()
        self.closed = False

    def put(self, payload: Any, source: str) -> None:
        with self._lock:
            self._item = (payload, source)
        self.event.set()

    def take(self) -> tuple[Any, str] | None:
        with self._lock:
            item, self._item = self._item, None
        return item

    def close(self) -> None:
        self.closed = True
        self.event.set()


def _prepare_any(payload: Any, source: str) -> PreparedTube:
    """:func:`prepare_tube` of ``bytes`` or a Zenoh payload, with the bus's size cap first."""
    data: bytes = payload if isinstance(payload, bytes) else payload.to_bytes()
    try:
        bus.check_payload_size("tube", len(data))
    except bus.PayloadTooLarge as exc:
        return PreparedTube(source, None, 0, 0.0, str(exc), 0.0)
    try:
        return prepare_tube(data, source)
    except Exception as exc:  # a bug here must not kill the preparer
        return PreparedTube(source, None, 0, 0.0, f"tube preparer failed: {exc!r}", 0.0)


def serve(stdin: IO[bytes], stdout: IO[bytes]) -> int:
    """The preparer process: payloads in (its input, and the bus), prepared tubes out.

    Its first input message is the JSON of its settings (``min_interval``, and ``source``: a
    :meth:`TubeSource.to_json` or null); every later one a payload (a 4-byte source name
    length, the name, the payload). Each output message is a pickled ``("ready", None)`` once
    it takes payloads (subscribed, with a source), then ``("tube", PreparedTube)`` or, when
    recording, ``("record", payload bytes)``. The newest payload
    waiting is prepared, at most one per ``min_interval`` and within the duty cycle
    :data:`PREPARER_DUTY`. Returns 0 when its input ends.
    """
    first = _read(stdin)
    if first is None:
        return 0
    settings = json.loads(first)
    min_interval = float(settings.get("min_interval", 0.0))
    source = settings.get("source")
    inbox = _Newest()
    out_lock = threading.Lock()

    def send(kind: str, obj: object) -> None:
        with out_lock:
            _write(stdout, pickle.dumps((kind, obj), protocol=pickle.HIGHEST_PROTOCOL))

    def read_input() -> None:
        while True:
            message = _read(stdin)
            if message is None:
                inbox.close()
                return
            length = struct.unpack_from("<I", message)[0]
            name = message[4 : 4 + length].decode("utf-8", "replace")
            inbox.put(message[4 + length :], name)

    threading.Thread(target=read_input, name="pft-tube-input", daemon=True).start()
    session = None
    key = ""
    if source is not None:
        o = source["options"]
        options = bus.BusOptions(
            config_file=None if o["config_file"] is None else Path(o["config_file"]),
            mode=o["mode"],
            connect=tuple(o["connect"]),
            multicast=o["multicast"],
            connect_timeout=o["connect_timeout"],
            scouting_delay=o["scouting_delay"],
        )
        key = str(source["key"])
        session = open_listenless_session(options)
        session.declare_subscriber(key, lambda sample: inbox.put(sample.payload, "pft tube"))
    send("ready", None)

    def on_reply(reply: zenoh.Reply) -> None:
        if reply.ok is not None:
            inbox.put(reply.ok.payload, f"query {key}")

    have_tube = False
    next_ask = -math.inf
    next_at = -math.inf
    try:
        while not inbox.closed:
            now = time.monotonic()
            if session is not None and not have_tube and now >= next_ask:
                timeout = float(source["query_timeout"])
                session.get(key, handler=on_reply, timeout=timeout)
                next_ask = now + timeout
            inbox.event.wait(0.1)
            if inbox.closed:
                break
            delay = next_at - time.monotonic()
            if delay > 0:
                time.sleep(min(delay, 0.1))
                continue
            inbox.event.clear()
            item = inbox.take()
            if item is None:
                continue
            payload, name = item
            data: bytes = payload if isinstance(payload, bytes) else payload.to_bytes()
            if source is not None and source.get("record"):
                send("record", data)
            started = time.monotonic()
            prepared = _prepare_any(data, name)
            have_tube = have_tube or prepared.data is not None
            send("tube", prepared)
            spent = time.monotonic() - started
            rest = spent * (1.0 - PREPARER_DUTY) / PREPARER_DUTY
            next_at = time.monotonic() + max(min_interval, rest)
    finally:
        if session is not None:
            session.close()
    return 0


class TubePreparer:
    """Tube payloads prepared in another process (:func:`prepare_tube`), one at a time.

    With a ``source``, the preparer process joins the bus itself and takes the tube payloads
    from it (subscribing to the key and asking its queryable until it has a tube), so the
    caller's process never receives their bytes; without one, :meth:`submit` hands it
    payloads over a pipe. Either way the newest payload waiting is prepared (older ones are
    dropped unread), at most one per ``min_interval`` seconds, and a thread of this process
    reads the answers (blocked in a read, so without Python's interpreter lock) and calls
    ``on_ready`` with each :class:`PreparedTube`, on that thread. A preparer process that dies
    is restarted, and ``on_ready`` gets a rejection saying so.

    Args:
        on_ready: called with every prepared tube (on the preparer's reading thread).
        min_interval: at most one payload per this interval [s] is prepared.
        nice: the preparer process's ``os.nice`` increment.
        source: the bus to take the payloads from, or None (:meth:`submit`).
        on_record: with ``source.record``, called with every payload taken (bytes).
    """

    def __init__(
        self,
        on_ready: Callable[[PreparedTube], None],
        min_interval: float = 0.0,
        nice: int = PREPARER_NICE,
        source: TubeSource | None = None,
        on_record: Callable[[bytes], None] | None = None,
    ) -> None:
        self.on_ready = on_ready
        self.on_record = on_record
        self.min_interval = float(min_interval)
        self.nice = int(nice)
        self.source = source
        self._lock = threading.Lock()
        self._pending = _Newest()
        self._stop = threading.Event()
        self._proc: subprocess.Popen[bytes] | None = None
        self._submitted = 0
        self._answered = 0
        self._ready = threading.Event()
        self._started_at = 0.0
        self.prepared = 0
        """Tubes prepared so far (valid or not)."""
        self.restarts = 0
        """Times the preparer process was restarted."""
        self._start_process()
        self._reader = threading.Thread(target=self._read_answers, name="pft-tube-answers")
        self._reader.daemon = True
        self._reader.start()
        self._feeder = threading.Thread(target=self._feed, name="pft-tube-feeder", daemon=True)
        self._feeder.start()

    def _start_process(self) -> None:
        proc = subprocess.Popen(
            [sys.executable, "-c", _CHILD, "--nice", str(self.nice)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
        )
        settings = {
            "min_interval": self.min_interval,
            "source": None if self.source is None else self.source.to_json(),
        }
        assert proc.stdin is not None
        _write(proc.stdin, json.dumps(settings).encode())
        self._proc = proc
        self._started_at = time.monotonic()

    @property
    def pid(self) -> int | None:
        """The preparer process's id (None once closed)."""
        return None if self._proc is None else self._proc.pid

    def wait_ready(self, timeout: float) -> bool:
        """Wait until the preparer process takes payloads (with a source: subscribed).

        Returns:
            True when it does, False after ``timeout`` [s].
        """
        return self._ready.wait(timeout)

    @property
    def busy(self) -> bool:
        """A payload submitted has not been answered yet."""
        with self._lock:
            return self._submitted > self._answered

    def submit(self, payload: Any, source: str) -> None:
        """Prepare ``payload`` next (replacing one not yet sent); never blocks.

        Args:
            payload: ``bytes``, or anything with ``to_bytes()`` (Zenoh's ``ZBytes``: copied
                on this object's thread, not the caller's).
            source: names the payload in messages.
        """
        self._pending.put(payload, source)

    def _feed(self) -> None:
        while not self._stop.is_set():
            self._pending.event.wait(0.1)
            self._pending.event.clear()
            item = self._pending.take()
            if item is None:
                continue
            payload, source = item
            data: bytes = payload if isinstance(payload, bytes) else payload.to_bytes()
            name = source.encode("utf-8")
            with self._lock:
                self._submitted += 1
            proc = self._proc
            try:
                if proc is None or proc.stdin is None:
                    raise PreparerError("no preparer process")
                _write(proc.stdin, struct.pack("<I", len(name)) + name, data)
            except (OSError, PreparerError, ValueError):
                pass  # the process died: the reader restarts it and reports it

    def _read_answers(self) -> None:
        while not self._stop.is_set():
            proc = self._proc
            answer = None
            try:
                if proc is not None and proc.stdout is not None:
                    answer = _read(proc.stdout)
            except (OSError, ValueError):
                answer = None
            if self._stop.is_set():
                return
            if answer is None:
                self._restart(proc)
                continue
            try:
                kind, obj = pickle.loads(answer)
            except (pickle.UnpicklingError, AttributeError, EOFError, ValueError, TypeError):
                log.error("tube preparer: an answer that is not one; restarting it")
                self._restart(proc)
                continue
            try:
                if kind == "ready":
                    self._ready.set()
                elif kind == "record" and self.on_record is not None:
                    self.on_record(obj)
                elif kind == "tube" and isinstance(obj, PreparedTube):
                    with self._lock:
                        self._answered = min(self._answered + 1, self._submitted)
                    self.prepared += 1
                    self.on_ready(obj)
            except Exception:  # the caller's callback failing must not end the preparer
                log.exception("tube preparer: the callback failed")

    def _restart(self, proc: subprocess.Popen[bytes] | None) -> None:
        """Start a new preparer process and report the failure of the old one."""
        code = None if proc is None else proc.poll()
        self._kill()
        if self._stop.is_set():
            return
        if time.monotonic() - self._started_at < 1.0:  # it died at once: do not spin
            self._stop.wait(1.0)
            if self._stop.is_set():
                return
        reason = f"the tube preparer process failed (exit status {code}); restarted it"
        log.error(reason)
        self.restarts += 1
        with self._lock:
            lost = self._submitted > self._answered
            self._answered = self._submitted
        self._start_process()
        if lost or self.source is not None:
            self.on_ready(PreparedTube("tube preparer", None, 0, 0.0, reason, 0.0))

    def _kill(self) -> None:
        """End the preparer process at once (it holds nothing worth waiting for)."""
        proc = self._proc
        if proc is None:
            return
        if proc.poll() is None:
            proc.kill()
        for stream in (proc.stdin, proc.stdout):
            if stream is not None:
                try:
                    stream.close()
                except OSError:
                    pass
        try:
            proc.wait(timeout=5.0)
        except subprocess.TimeoutExpired:
            log.error("tube preparer process %d did not end after SIGKILL", proc.pid)

    def close(self) -> None:
        """Stop the threads and the preparer process (killed: a tube in preparation is lost)."""
        self._stop.set()
        self._pending.close()
        self._kill()
        self._reader.join(timeout=1.0)
        self._feeder.join(timeout=1.0)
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
    "TubeSource",
    "data_spec",
    "open_listenless_session",
    "prepare_tube",
    "tube_spec",
]
