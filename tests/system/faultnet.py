"""Fault injection for the tests of the running system (``tests/system/test_faults*.py``,
``tests/system/test_garbage.py``) and what they share.

Imported by the tests (pytest puts ``tests/system/`` on ``sys.path``), whose processes run in
the ``system`` fixture or a :class:`pft.launcher.Processes` set:

- :func:`sim_argv`, :func:`executor_argv`, :func:`helper`: the command lines of the simulated
  robot, the executor daemon and this file's helpers, as clients of the test's router.
- :class:`Recorder`: statuses, commands and states seen on the bus, with arrival times, decoded
  in the test's thread (the Zenoh callbacks only append bytes).
- :func:`write_scene`: demonstrations, environment and tube of the box-to-platform task.
- :func:`check_commands`: every command within the joint limits, and between consecutive
  commands no velocity change beyond ``a_max * dt``.

Run as its own process (``python tests/system/faultnet.py NAME ...``), so that a fault does not
share the test's interpreter, GIL or scheduling:

- ``relay``: the link between the simulated robot and the executor, with faults. The robot runs
  in the Zenoh namespace ``raw`` (its keys are ``raw/pft/athlete/...``); the relay republishes
  its states on ``pft/athlete/state`` and forwards the executor's commands back, unchanged.
  Once told to start (a put on ``faultnet/control``), for ``--duration`` seconds it drops each
  state with probability ``--loss``, delays each by a uniform jitter of ``--jitter-ms`` (which
  reorders them: the period is 20 ms), now and then re-sends a state from up to a second ago
  (``--replay``: a stamp from the past), and at each ``--stall-at`` offset holds every state
  for ``--stall-ms`` then releases them in one burst.
- ``flood``: puts payload files on a key at a fixed rate, round-robin.
- ``garbage``: puts malformed payloads of every kind on the daemon's inputs at a fixed rate.
- ``daemon``: the executor daemon with the real MPC executor, whose solver is made to fail
  (OSQP capped at one iteration), to run out of time (a deadline of 1 us), to raise, or to
  take 0.3 s (Python work, holding the interpreter between its switches), on every tick of
  given windows (offsets from the first tick in mode ``tracking``).

Each command-line helper writes a JSON report of what it did when it stops (``--report``).
"""

from __future__ import annotations

import argparse
import collections
import dataclasses
import heapq
import itertools
import json
import math
import random
import struct
import sys
import threading
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from executor.state import Command, RobotState, Status
from pft import bus, codec, launcher

HERE = Path(__file__).resolve()
ROBOT = launcher.ROBOT
KEYS = bus.Keys(ROBOT)
RAW = "raw"
"""Zenoh namespace of the simulated robot behind the relay."""
CONTROL_KEY = "faultnet/control"
"""Key on which a test tells a helper process to start its faults."""
DT = 0.02
"""Control period of the daemon and state period of the simulated robot [s]."""
CONNECT_TIMEOUT = 20.0
"""How long the simulated robot and the executor keep trying to reach the router [s]."""

# ------------------------------------------------------------------------------- processes


def helper(*args: str) -> list[str]:
    """The command line of ``python tests/system/faultnet.py ARGS``."""
    return [sys.executable, str(HERE), *args]


def namespace_config(folder: Path, namespace: str = RAW) -> Path:
    """A Zenoh JSON5 configuration file putting a session in ``namespace``."""
    path = folder / f"namespace-{namespace}.json5"
    path.write_text(json.dumps({"namespace": namespace}) + "\n", encoding="utf-8")
    return path


# ------------------------------------------------------------------------------- recording


@dataclass(frozen=True)
class Seen:
    """A payload and when it arrived (``time.monotonic()`` [s], the same clock in every process)."""

    arrival: float
    data: bytes


class Recorder:
    """Statuses, commands and (optionally) states on the bus; callbacks only append bytes.

    Args:
        session: an open session.
        states: also record ``pft/<robot>/state``.
        robot: the key expressions' robot name.
    """

    def __init__(self, session: zenoh.Session, states: bool = False, robot: str = ROBOT) -> None:
        keys = bus.Keys(robot)
        self.lock = threading.Lock()
        self.statuses: list[Seen] = []
        self.commands: list[Seen] = []
        self.states: list[Seen] = []
        self._decoded: list[tuple[float, codec.StatusMessage]] = []
        self.subs = [
            session.declare_subscriber(keys.status, self._on(self.statuses)),
            session.declare_subscriber(keys.command, self._on(self.commands)),
        ]
        if states:
            self.subs.append(session.declare_subscriber(keys.state, self._on(self.states)))

    def _on(self, sink: list[Seen]) -> Callable[[zenoh.Sample], None]:
        def callback(sample: zenoh.Sample) -> None:
            item = Seen(time.monotonic(), sample.payload.to_bytes())
            with self.lock:
                sink.append(item)

        return callback

    def close(self) -> None:
        """Undeclare the subscribers."""
        for sub in self.subs:
            sub.undeclare()
        self.subs = []

    def status_messages(self, since: float = -math.inf) -> list[tuple[float, codec.StatusMessage]]:
        """Every status arrived at or after ``since`` [s], decoded: (arrival, message)."""
        with self.lock:
            raw = self.statuses[len(self._decoded) :]
        self._decoded.extend((s.arrival, codec.decode_status(s.data)) for s in raw)
        return [(t, m) for t, m in self._decoded if t >= since]

    def command_list(self, since: float = -math.inf, until: float = math.inf) -> list[Command]:
        """Every command arrived in ``[since, until)`` [s], decoded, in arrival order."""
        with self.lock:
            raw = [s for s in self.commands if since <= s.arrival < until]
        return [codec.decode_command(s.data) for s in raw]

    def command_times(self, since: float = -math.inf, until: float = math.inf) -> list[float]:
        """Arrival times of the commands arrived in ``[since, until)`` [s]."""
        with self.lock:
            return [s.arrival for s in self.commands if since <= s.arrival < until]

    def state_list(self) -> list[RobotState]:
        """Every recorded state, decoded."""
        with self.lock:
            raw = list(self.states)
        return [codec.decode_state(s.data) for s in raw]

    def newest_status(self) -> codec.StatusMessage | None:
        """The newest status, or None."""
        messages = self.status_messages()
        return messages[-1][1] if messages else None

    def wait_status(
        self,
        predicate: Callable[[codec.StatusMessage], bool],
        timeout: float,
        since: float = -math.inf,
        what: str = "a matching status",
    ) -> tuple[float, codec.StatusMessage]:
        """The first status (arrived at or after ``since``) that satisfies ``predicate``.

        Raises:
            AssertionError: none within ``timeout`` [s]; names the newest status.
        """
        deadline = time.monotonic() + timeout
        checked = 0
        while True:
            messages = self.status_messages(since)
            for arrival, msg in messages[checked:]:
                if predicate(msg):
                    return arrival, msg
            checked = len(messages)
            if time.monotonic() >= deadline:
                newest = self.newest_status()
                raise AssertionError(f"{what} not seen within {timeout} s; newest: {newest}")
            time.sleep(0.02)


def tracking(msg: codec.StatusMessage) -> bool:
    """The executor is inside the tube with its clock running."""
    return msg.status.mode == "tracking"


# ------------------------------------------------------------------------------- the scene


@dataclass(frozen=True)
class Scene:
    """The box-to-platform task, written to a folder.

    Attributes:
        root: the folder.
        demos: the demonstration-set root ``DEMOS/`` (for ``pft learner --demos``).
        env_path: the environment file (for ``pft sim --environment``).
        env: the environment.
        tube: the tube learned from the demonstrations for ``env``.
        tube_bytes: its ``pft.tube/1`` payload.
    """

    root: Path
    demos: Path
    env_path: Path
    env: Any
    tube: Any
    tube_bytes: bytes


def write_scene(root: Path, seed: int = 1, env_seed: int = 5) -> Scene:
    """Five demonstrations (seed ``seed``), a scene within reach, and their tube, in ``root``."""
    from learner.construction import learn_pft
    from learner.io.environment_file import write_environment
    from learner.io.tube_file import tube_to_json
    from pft.sim import box_task

    root.mkdir(parents=True, exist_ok=True)
    box_task.write_set(root / "demos", 5, seed)
    env = box_task.random_environment(np.random.default_rng(env_seed))
    write_environment(root / "environment.json", env)
    tube = learn_pft(box_task.generate(5, seed), env)
    return Scene(root, root / "demos", root / "environment.json", env, tube, tube_to_json(tube))


def sim_argv(port: int, scene: Scene, *extra: str, config: Path | None = None) -> list[str]:
    """``pft sim`` of the scene, a client of the router on ``port`` (``config`` read first)."""
    return launcher.pft_command(
        "sim", "--environment", str(scene.env_path), "--log-level", "WARNING", *extra,
        *launcher.client_args(port, CONNECT_TIMEOUT, config),
    )  # fmt: skip


def executor_argv(port: int, *extra: str) -> list[str]:
    """``pft executor``, a client of the router on ``port``."""
    return launcher.pft_command("executor", *extra, *launcher.client_args(port, CONNECT_TIMEOUT))


def serve_tube(session: zenoh.Session, payload: bytes) -> zenoh.Queryable[Any]:
    """Answer ``get pft/<robot>/tube`` with ``payload`` (as the learner does)."""

    def on_query(query: zenoh.Query) -> None:
        query.reply(KEYS.tube, payload)
        query.drop()

    return session.declare_queryable(KEYS.tube, on_query)


def sim_facts(session: zenoh.Session, key: str = KEYS.sim) -> dict[str, Any]:
    """The simulated robot's facts ``pft.sim/1`` (a query on ``key``)."""
    for reply in session.get(key, timeout=5.0):
        if reply.ok is not None:
            facts: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
            return facts
    raise AssertionError(f"no facts on {key}")


# ------------------------------------------------------------------------------- checks


@dataclass(frozen=True)
class CommandCheck:
    """What :func:`check_commands` found.

    Attributes:
        n: commands checked.
        position_excess: largest distance of a position target beyond its limits [rad].
        velocity_ratio: largest ``|v_target| / v_max``.
        accel_ratio: largest ``|v_k - v_{k-1}| / (a_max dt)`` between consecutive commands.
        max_step: largest ``|q_k - q_{k-1}|`` of a joint between consecutive commands [rad].
        stamps_backwards: consecutive commands whose stamp is older than the previous (a
            braking command repeats the stamp of the last state, which is not counted).
        worst: a sentence naming the worst acceleration: command index, joint, values.
    """

    n: int
    position_excess: float
    velocity_ratio: float
    accel_ratio: float
    max_step: float
    stamps_backwards: int
    worst: str

    def within_limits(self, tol: float = 1e-9) -> bool:
        """Positions and velocities within limits, acceleration within ``a_max`` (+ round-off)."""
        return (
            self.position_excess <= tol
            and self.velocity_ratio <= 1.0 + 1e-9
            and self.accel_ratio <= 1.0 + 1e-6
        )


def check_commands(commands: Sequence[Command], limits: Any, dt: float = DT) -> CommandCheck:
    """Check a sequence of commands against the joint limits of ``limits`` (robot.limits)."""
    if not commands:
        return CommandCheck(0, 0.0, 0.0, 0.0, 0.0, 0, "no commands")
    q = np.array([c.q_target for c in commands])
    v = np.array([c.v_target for c in commands])
    stamps = np.array([c.stamp for c in commands])
    q_min, q_max = np.asarray(limits.q_min), np.asarray(limits.q_max)
    v_max, a_max = np.asarray(limits.v_max), np.asarray(limits.a_max)
    excess = float(np.max(np.maximum(q - q_max, q_min - q)).clip(min=0.0))
    v_ratio = float(np.max(np.abs(v) / v_max))
    worst = "one command"
    a_ratio = 0.0
    step = 0.0
    if len(commands) > 1:
        ratios = np.abs(np.diff(v, axis=0)) / (a_max * dt)
        k, j = np.unravel_index(int(np.argmax(ratios)), ratios.shape)
        a_ratio = float(ratios[k, j])
        step = float(np.max(np.abs(np.diff(q, axis=0))))
        worst = (
            f"commands {k} -> {k + 1} (stamps {stamps[k]:.3f} -> {stamps[k + 1]:.3f} s), "
            f"joint {limits.names[j]}: v {v[k, j]:+.4f} -> {v[k + 1, j]:+.4f} rad/s, "
            f"{a_ratio:.2f} x a_max dt"
        )
    backwards = int(np.count_nonzero(np.diff(stamps) < 0.0))
    return CommandCheck(len(commands), excess, v_ratio, a_ratio, step, backwards, worst)


def rate_windows(times: Sequence[float], start: float, end: float) -> list[int]:
    """Number of events in each whole 1-s window of ``[start, end)``."""
    t = np.asarray(times)
    edges = np.arange(start, end - 1.0 + 1e-9, 1.0)
    return [int(np.count_nonzero((t >= a) & (t < a + 1.0))) for a in edges]


def gaps(times: Sequence[float]) -> list[float]:
    """Intervals between consecutive times [s]."""
    return [float(b - a) for a, b in itertools.pairwise(times)]


# ------------------------------------------------------------------------------- helpers' run


class _Control:
    """The helper processes' start signal (a put on :data:`CONTROL_KEY`), set by a callback."""

    def __init__(self) -> None:
        self.started = threading.Event()
        self.when = math.nan

    def on_sample(self, sample: zenoh.Sample) -> None:
        if not self.started.is_set():
            self.when = time.monotonic()
            self.started.set()

    def wait(self, flag: bus.StopFlag) -> None:
        """Return once the start signal has come, or at once when ``flag`` asks to stop."""
        while not self.started.wait(0.05) and not flag.is_set():
            pass


def _stamp(data: bytes) -> float:
    if len(data) < codec.HEADER_SIZE:
        return math.nan
    return float(struct.unpack_from("<d", data, 8)[0])


def _write_report(path: str | None, report: dict[str, Any]) -> None:
    if path:
        tmp = Path(path + ".tmp")
        tmp.write_text(json.dumps(report, indent=1, allow_nan=True) + "\n", encoding="utf-8")
        tmp.replace(path)


@dataclass
class _Stall:
    """One stall of the relay: when (offset from the start [s]) and what it held."""

    offset: float
    held: int = 0
    first_stamp: float | None = None
    last_stamp: float | None = None
    released: float | None = None


def run_relay(args: argparse.Namespace) -> int:
    """The faulty link between the robot (in namespace ``raw``) and the executor."""
    flag = bus.StopFlag().install()
    rng = random.Random(args.seed)
    inbox: collections.deque[tuple[str, float, bytes]] = collections.deque()
    wake = threading.Event()
    control = _Control()
    stalls = (
        sorted(float(x) for x in args.stall_at.split(",") if x.strip()) if args.stall_at else []
    )
    stall_len = args.stall_ms / 1e3
    report: dict[str, Any] = {
        "forwarded": 0,
        "faulted": 0,
        "dropped": 0,
        "delayed": 0,
        "replayed": 0,
        "published_out_of_order": 0,
        "commands": 0,
        "stalls": [],
        "start": None,
    }
    stall_log = [_Stall(offset) for offset in stalls]

    def on(kind: str) -> Callable[[zenoh.Sample], None]:
        def callback(sample: zenoh.Sample) -> None:
            inbox.append((kind, time.monotonic(), sample.payload.to_bytes()))
            wake.set()

        return callback

    heap: list[tuple[float, int, bytes]] = []
    history: collections.deque[bytes] = collections.deque(maxlen=50)
    seq = 0
    newest_sent = -math.inf
    with bus.open_session(bus.loopback(args.port)) as session:
        subs = [
            session.declare_subscriber(f"{RAW}/{KEYS.state}", on("state")),
            session.declare_subscriber(KEYS.command, on("command")),
            session.declare_subscriber(CONTROL_KEY, control.on_sample),
        ]
        state_pub = bus.declare_stream_publisher(session, KEYS.state, codec.STATE_ENCODING)
        command_pub = bus.declare_stream_publisher(
            session, f"{RAW}/{KEYS.command}", codec.COMMAND_ENCODING
        )
        token = session.liveliness().declare_token(KEYS.alive("robot"))
        try:
            while not flag.is_set():
                timeout = 0.02
                if heap:
                    timeout = max(0.0, min(timeout, heap[0][0] - time.monotonic()))
                wake.wait(timeout)
                wake.clear()
                while inbox:
                    kind, arrival, data = inbox.popleft()
                    if kind == "command":
                        command_pub.put(data)
                        report["commands"] += 1
                        continue
                    start = control.when if control.started.is_set() else math.nan
                    report["start"] = start if math.isfinite(start) else None
                    offset = arrival - start  # NaN before the start: no fault
                    seq += 1
                    if not 0.0 <= offset < args.duration:
                        heapq.heappush(heap, (arrival, seq, data))
                        history.append(data)
                        continue
                    report["faulted"] += 1
                    held = next(
                        (s for s in stall_log if s.offset <= offset < s.offset + stall_len), None
                    )
                    if held is not None:
                        stamp = _stamp(data)
                        held.held += 1
                        held.first_stamp = stamp if held.first_stamp is None else held.first_stamp
                        held.last_stamp = stamp
                        held.released = start + held.offset + stall_len
                        heapq.heappush(heap, (held.released, seq, data))
                    elif rng.random() < args.loss:
                        report["dropped"] += 1
                    else:
                        delay = rng.uniform(0.0, args.jitter_ms / 1e3)
                        report["delayed"] += delay > 0.0
                        heapq.heappush(heap, (arrival + delay, seq, data))
                    if held is None and len(history) >= 10 and rng.random() < args.replay:
                        old = history[rng.randrange(0, len(history) - 5)]
                        seq += 1
                        heapq.heappush(heap, (arrival, seq, old))
                        report["replayed"] += 1
                    history.append(data)
                now = time.monotonic()
                while heap and heap[0][0] <= now:
                    _, _, data = heapq.heappop(heap)
                    stamp = _stamp(data)
                    if stamp <= newest_sent:
                        report["published_out_of_order"] += 1
                    newest_sent = max(newest_sent, stamp)
                    state_pub.put(data)
                    report["forwarded"] += 1
        finally:
            token.undeclare()
            for sub in subs:
                sub.undeclare()
    report["stalls"] = [dataclasses.asdict(s) for s in stall_log]
    _write_report(args.report, report)
    return 0


def run_flood(args: argparse.Namespace) -> int:
    """Put the payload files on a key at a fixed rate, round-robin, once started."""
    flag = bus.StopFlag().install()
    payloads = [Path(p).read_bytes() for p in args.files]
    control = _Control()
    puts = 0
    late = 0
    with bus.open_session(bus.loopback(args.port)) as session:
        sub = session.declare_subscriber(CONTROL_KEY, control.on_sample)
        congestion = zenoh.CongestionControl.BLOCK if args.block else zenoh.CongestionControl.DROP
        pub = session.declare_publisher(args.key, congestion_control=congestion)
        token = session.liveliness().declare_token(bus.Keys(ROBOT).alive("operator"))
        try:
            control.wait(flag)
            t0 = time.monotonic()
            period = 1.0 / args.rate
            while not flag.is_set() and puts < args.rate * args.seconds:
                pub.put(payloads[puts % len(payloads)])
                puts += 1
                delay = t0 + puts * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
                else:
                    late += 1
            t1 = time.monotonic()
        finally:
            token.undeclare()
            sub.undeclare()
    _write_report(
        args.report,
        {"puts": puts, "start": t0, "end": t1, "late": late, "rate_hz": puts / max(t1 - t0, 1e-9)},
    )
    return 0


# ------------------------------------------------------------------------------- garbage


@dataclass(frozen=True)
class Garbage:
    """One malformed payload.

    Attributes:
        name: what is wrong with it.
        payload: the bytes.
        reason: a piece of the reason the daemon must give for rejecting it.
    """

    name: str
    payload: bytes
    reason: str


def _state_bytes(stamp: float, q: np.ndarray, v: np.ndarray) -> bytes:
    return codec.encode_state(RobotState(stamp, q, v))


def _replace_f64(data: bytes, offset: int, value: float) -> bytes:
    return data[:offset] + struct.pack("<d", value) + data[offset + 8 :]


def garbage_states(rng: np.random.Generator, nq: int = 43, nv: int = 42) -> list[Garbage]:
    """One malformed ``pft.state/1`` payload of each kind; every one must be rejected."""
    q = np.zeros(nq)
    q[6] = 1.0
    good = _state_bytes(1.0, q, np.zeros(nv))
    head = good[: codec.HEADER_SIZE]
    noise = rng.bytes(int(rng.integers(30, 2000)))
    cap = bus.PAYLOAD_CAPS["state"]
    return [
        Garbage("empty", b"", "length: 0 bytes"),
        Garbage("random bytes", b"\x00" + noise, "magic"),
        Garbage("truncated header", good[:10], "length: 10 bytes"),
        Garbage("truncated arrays", good[:-8], f"length: {len(good) - 8} bytes"),
        Garbage("one byte too many", good + b"\x00", f"length: {len(good) + 1} bytes"),
        Garbage("wrong magic", b"PFTx" + good[4:], "magic"),
        Garbage("unknown version", good[:4] + struct.pack("<H", 2) + good[6:], "version: 2"),
        Garbage("NaN stamp", head[:8] + struct.pack("<d", math.nan) + good[16:], "stamp"),
        Garbage("NaN in q", _replace_f64(good, codec.HEADER_SIZE + 80, math.nan), "q: NaN"),
        Garbage(
            "infinity in v",
            _replace_f64(good, codec.HEADER_SIZE + 8 * (nq + 3), math.inf),
            "v: NaN or infinite",
        ),
        Garbage("wrong nq", _state_bytes(1.0, np.zeros(nq - 1), np.zeros(nv)), f"nq is {nq}"),
        Garbage("wrong nv", _state_bytes(1.0, q, np.zeros(nv + 6)), f"nv is {nv}"),
        Garbage("sizes lie", head[:16] + struct.pack("<HH", 60000, 60000) + good[20:], "60000"),
        Garbage("oversized", good[:4] + bytes(cap + 1), f"exceeds the cap of {cap} bytes"),
        Garbage(
            "a command",
            codec.encode_command(Command(1.0, np.zeros(36), np.zeros(36), False)),
            "magic",
        ),
        Garbage("a tube", b'{"schema": "pft.tube/1"}', "magic"),
    ]


def garbage_tubes(valid: bytes, rng: np.random.Generator) -> list[Garbage]:
    """One malformed tube payload of each kind; every one must be rejected."""
    import re

    obj = json.loads(valid)
    n = len(obj["mean"])

    def edited(edit: Callable[[dict[str, Any]], None]) -> bytes:
        o = json.loads(valid)
        edit(o)
        return json.dumps(o).encode()

    def set_key(key: str, value: Any) -> Callable[[dict[str, Any]], None]:
        return lambda o: o.__setitem__(key, value)

    def nan_mean(o: dict[str, Any]) -> None:
        o["mean"][n // 2][1] = math.nan

    def non_spd(o: dict[str, Any]) -> None:
        o["covariance"][3] = [[1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.0, 0.0, 1.0]]

    def two_d(o: dict[str, Any]) -> None:
        o["mean"] = [row[:2] for row in o["mean"]]
        o["covariance"] = [[r[:2] for r in c[:2]] for c in o["covariance"]]
        o["dimension"] = 2

    def short_cov(o: dict[str, Any]) -> None:
        o["covariance"] = o["covariance"][:-1]

    infinite = re.sub(rb'"dt": *[-+0-9.eE]+', b'"dt": 1e999', valid, count=1)
    cap = bus.PAYLOAD_CAPS["tube"]
    return [
        Garbage("empty", b"", "JSON"),
        Garbage("not UTF-8", b"\xff\xfe" + rng.bytes(64), "UTF-8"),
        Garbage("truncated", valid[: len(valid) // 2], "JSON"),
        Garbage("a JSON array", b"[1, 2, 3]", "JSON object"),
        Garbage("wrong schema", edited(set_key("schema", "pft.state/1")), "'pft.state/1'"),
        Garbage("unknown version", edited(set_key("schema", "pft.tube/2")), "'pft.tube/2'"),
        Garbage("wrong type", edited(set_key("dt", "fast")), "dt"),
        Garbage("negative dt", edited(set_key("dt", -0.1)), "dt"),
        Garbage("NaN in the mean", edited(nan_mean), f"mean[{n // 2}]"),
        Garbage("infinite dt", infinite, "dt"),
        Garbage("non-SPD covariance", edited(non_spd), "covariance[3]"),
        Garbage("2-D tube", edited(two_d), "2-D"),
        Garbage("covariance too short", edited(short_cov), "covariance"),
        Garbage("deeply nested", b"[" * 100_000 + b"]" * 100_000, "nested"),
        Garbage("oversized", b" " * (cap + 1), f"exceeds the cap of {cap} bytes"),
    ]


def run_garbage(args: argparse.Namespace) -> int:
    """Put every kind of garbage on the chosen keys at a fixed rate, once started.

    With ``alive`` among the keys, the learner's liveliness token is also declared and
    undeclared 25 times a second (undeclared at the end).
    """
    flag = bus.StopFlag().install()
    rng = np.random.default_rng(args.seed)
    keys = set(str(args.keys).split(","))
    kinds: list[tuple[str, Garbage]] = []
    if "state" in keys:
        kinds += [(KEYS.state, g) for g in garbage_states(rng)]
    if "tube" in keys:
        valid = Path(args.valid_tube).read_bytes()
        kinds += [(KEYS.tube, g) for g in garbage_tubes(valid, rng)]
    # the oversized ones are rare: 16 MiB a piece
    weights = np.array([0.01 if g.name == "oversized" else 1.0 for _, g in kinds])
    weights /= weights.sum()
    control = _Control()
    counts: dict[str, int] = collections.Counter()
    flap_every = max(1, int(args.rate / 50.0))
    n = 0
    t0 = t1 = math.nan
    with bus.open_session(bus.loopback(args.port)) as session:
        sub = session.declare_subscriber(CONTROL_KEY, control.on_sample)
        pubs = {
            key: session.declare_publisher(key, congestion_control=zenoh.CongestionControl.DROP)
            for key in {k for k, _ in kinds}
        }
        operator = session.liveliness().declare_token(KEYS.alive("operator"))
        learner: zenoh.LivelinessToken | None = None
        try:
            control.wait(flag)
            t0 = time.monotonic()
            period = 1.0 / args.rate
            while not flag.is_set() and n < args.rate * args.seconds:
                key, garbage = kinds[int(rng.choice(len(kinds), p=weights))]
                pubs[key].put(garbage.payload)
                counts[f"{key.rsplit('/', 1)[-1]}: {garbage.name}"] += 1
                n += 1
                if "alive" in keys and n % flap_every == 0:
                    if learner is None:
                        learner = session.liveliness().declare_token(KEYS.alive("learner"))
                    else:
                        learner.undeclare()
                        learner = None
                    counts["alive: learner token flipped"] += 1
                delay = t0 + n * period - time.monotonic()
                if delay > 0:
                    time.sleep(delay)
            t1 = time.monotonic()
        finally:
            if learner is not None:
                learner.undeclare()
            operator.undeclare()
            sub.undeclare()
    _write_report(args.report, {"puts": n, "start": t0, "end": t1, "kinds": dict(counts)})
    return 0


# ------------------------------------------------------------------------------- solver faults


SLOW_TICK = 0.3
"""How long a tick of a ``slow`` fault window computes before the executor's own tick [s]."""


@dataclass(frozen=True)
class SolverFault:
    """A window of ticks on which the solver is made to misbehave.

    Attributes:
        kind: "fail" (OSQP capped at one iteration, its answer refused), "timeout" (a deadline
            of 1 us: every solve is late), "raise" (the controller raises an ExecutorError)
            or "slow" (every tick first spends :data:`SLOW_TICK` seconds computing).
        start: offset of the window from the first ``tracking`` tick [s] of state stamps.
        length: duration of the window [s].
    """

    kind: str
    start: float
    length: float

    @classmethod
    def parse(cls, text: str) -> SolverFault:
        """``KIND:START:LENGTH``, e.g. ``fail:1.0:1.5``."""
        kind, start, length = text.split(":")
        if kind not in ("fail", "timeout", "raise", "slow"):
            raise argparse.ArgumentTypeError(f"fault kind {kind!r}: fail, timeout, raise, slow")
        return cls(kind, float(start), float(length))


class FaultyController:
    """The real MPC executor, whose solver misbehaves on every tick of the fault windows.

    Args:
        executor: an :class:`executor.controller.Executor`.
        faults: the windows.
    """

    def __init__(self, executor: Any, faults: Sequence[SolverFault]) -> None:
        self.executor = executor
        self.faults = list(faults)
        self.config = executor.config
        self.t_tracking: float | None = None
        self.windows: list[dict[str, Any]] = [
            {"kind": f.kind, "first_stamp": None, "last_stamp": None, "ticks": 0} for f in faults
        ]
        self._capped = False

    def _active(self, stamp: float) -> int | None:
        if self.t_tracking is None:
            return None
        for k, f in enumerate(self.faults):
            if f.start <= stamp - self.t_tracking < f.start + f.length:
                return k
        return None

    def _cap_solver(self, on: bool) -> None:
        qp = self.executor.mpc.qp
        if on == self._capped:
            return
        if on:
            self._saved = (qp.accept_residual, int(qp.settings.get("max_iter", 4000)))
            qp.update_settings(max_iter=1)
            qp.accept_residual = -1.0
        else:
            qp.accept_residual, max_iter = self._saved
            qp.update_settings(max_iter=max_iter)
        self._capped = on

    def step(self, state: RobotState) -> tuple[Command, Status]:
        """One tick of the executor, inside or outside a fault window."""
        from executor.errors import ExecutorError

        k = self._active(state.stamp)
        kind = self.faults[k].kind if k is not None else None
        if k is not None:
            w = self.windows[k]
            w["first_stamp"] = w["first_stamp"] if w["first_stamp"] is not None else state.stamp
            w["last_stamp"] = state.stamp
            w["ticks"] += 1
        self._cap_solver(kind == "fail")
        if kind == "raise":
            raise ExecutorError(f"injected fault at stamp {state.stamp:.3f} s")
        if kind == "slow":
            end = time.perf_counter() + SLOW_TICK
            while time.perf_counter() < end:
                sum(range(1000))
        if kind == "timeout":
            self.executor.config = dataclasses.replace(self.config, deadline_ms=1e-3)
        else:
            self.executor.config = self.config
        command, status = self.executor.step(state)
        if self.t_tracking is None and status.mode == "tracking":
            self.t_tracking = state.stamp
        return command, status

    def set_tube(self, tube: Any) -> None:
        """Replace the tube (the executor's own)."""
        self.executor.set_tube(tube)


def run_faulty_daemon(args: argparse.Namespace) -> int:
    """The executor daemon with solver faults (see :class:`FaultyController`)."""
    import logging

    from executor.config import ExecutorConfig
    from executor.controller import Executor
    from pft.services.executor import DaemonSettings, run_daemon
    from pft.tubes import data_spec

    logging.basicConfig(level="INFO", format="%(asctime)s %(name)s %(levelname)s %(message)s")
    config = ExecutorConfig(dt=DT)
    made: list[FaultyController] = []

    def factory(robot: Any, data: Any) -> FaultyController:
        made.append(FaultyController(Executor(robot, data_spec(data), config), args.fault))
        return made[-1]

    flag = bus.StopFlag().install()
    code = run_daemon(
        bus.loopback(args.port), DaemonSettings(dt=DT), exec_config=config, stop=flag,
        factory=factory,
    )  # fmt: skip
    report = {
        "t_tracking": made[0].t_tracking if made else None,
        "windows": made[0].windows if made else [],
    }
    _write_report(args.report, report)
    return code


# ------------------------------------------------------------------------------- main


def main(argv: Sequence[str] | None = None) -> int:
    """``python tests/system/faultnet.py {relay,flood,garbage,daemon} ...``."""
    parser = argparse.ArgumentParser(prog="faultnet", description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)

    relay = sub.add_parser("relay", help="the faulty link between robot and executor")
    relay.add_argument("--loss", type=float, default=0.2)
    relay.add_argument("--jitter-ms", type=float, default=30.0)
    relay.add_argument("--replay", type=float, default=0.03)
    relay.add_argument("--stall-at", default="", help="offsets of the stalls [s], comma-separated")
    relay.add_argument("--stall-ms", type=float, default=200.0)
    relay.add_argument("--duration", type=float, default=10.0, help="faults last this long [s]")
    relay.add_argument("--seed", type=int, default=0)
    relay.set_defaults(run=run_relay)

    flood = sub.add_parser("flood", help="put payload files at a fixed rate")
    flood.add_argument("--key", default=KEYS.tube)
    flood.add_argument("--rate", type=float, default=1000.0)
    flood.add_argument("--seconds", type=float, default=3.0)
    flood.add_argument("--block", action="store_true", help="congestion control BLOCK")
    flood.add_argument("files", nargs="+")
    flood.set_defaults(run=run_flood)

    garbage = sub.add_parser("garbage", help="put malformed payloads at a fixed rate")
    garbage.add_argument("--keys", default="state,tube", help="of state, tube, alive")
    garbage.add_argument("--rate", type=float, default=1000.0)
    garbage.add_argument("--seconds", type=float, default=3.0)
    garbage.add_argument("--valid-tube", default=None)
    garbage.add_argument("--seed", type=int, default=0)
    garbage.set_defaults(run=run_garbage)

    daemon = sub.add_parser("daemon", help="the executor daemon with solver faults")
    daemon.add_argument("--fault", type=SolverFault.parse, action="append", default=[])
    daemon.set_defaults(run=run_faulty_daemon)

    for p in (relay, flood, garbage, daemon):
        p.add_argument("--port", type=int, required=True)
        p.add_argument("--report", default=None, help="JSON report written at exit")
    args = parser.parse_args(argv)
    result: int = args.run(args)
    return result


if __name__ == "__main__":
    raise SystemExit(main())
