"""The bus: payload codecs, the executor daemon's round trip, tube delivery, the control rate.

Four measurements, each on this machine's loopback (Zenoh sessions in separate processes, a
router session in this one):

1. **Codecs.** Encode and decode of a 36-joint ATHLETE state (nq 43, nv 42) and command as the
   binary layouts of :mod:`pft.codec`, side by side with the same content as JSON (what
   the binary layout replaced): time per call and bytes.
2. **State-to-command round trip through the executor daemon.** This process closes the loop
   with an in-process plant: it puts a state, waits for the command answering it (same stamp),
   steps the plant with it, and repeats. The time from the put to the command's arrival is
   the round trip: Zenoh both ways, the daemon's decode, step and encode. Measured *with the
   solve* (the MPC executor following a tube) and *without* (the same daemon with a controller
   that holds position and solves nothing), so the difference is the controller. Halfway
   through, a second tube of the same scene (another demonstration set) is put: the daemon
   switches to it at run time (parsed and checked on its tube worker, then handed to the
   controller as :class:`executor.tube.TubeData`), and the time from that put to the
   first status naming the new tube is reported.
3. **Tube delivery.** A 200-step 3D tube (``learner.construction.make_pft(..., length=200)``) put
   from this process; another process receives it, validates it
   (:func:`learner.io.tube_file.tube_from_json`, schema and content) and puts a 16-byte
   acknowledgement.
   Reported: put to acknowledgement, and the same echo with a 16-byte payload instead of the tube
   (the bus alone).
4. **Control rate held.** The real system for one minute: the simulated ATHLETE in real time at
   50 Hz and the executor daemon following the tube; this process counts the commands in every
   1-s window and the gaps between consecutive commands.
"""

from __future__ import annotations

import json
import math
import os
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import numpy as np
import zenoh

from benchmarks.common import print_table, summary_ms, time_calls, write_json
from executor.state import Command, RobotState, Status
from executor.tube import TubeData
from pft import bus, codec
from pft.launcher import LoopbackSystem

ROUND_TRIPS = 600
TUBE_DELIVERIES = 100
RATE_SECONDS = float(os.environ.get("PFT_BENCH_RATE_SECONDS", "60"))
ROOT = Path(__file__).resolve().parents[1]


class HoldController:
    """A controller that solves nothing: it commands the measured joint positions.

    The round trip "without the solve" runs the daemon with this controller, so what remains
    is the bus, the codecs and the daemon's own work.
    """

    def __init__(self, robot: Any, tube: TubeData) -> None:
        self.sq = robot.joint_slice_q
        self.n = int(robot.n_joints)
        self.tube_id = tube.id

    def step(self, state: RobotState) -> tuple[Command, Status]:
        """Hold the measured joint positions at zero velocity."""
        command = Command(state.stamp, state.q[self.sq], np.zeros(self.n), gripper_closed=False)
        status = Status(
            stamp=state.stamp,
            mode="tracking",
            tube_id=self.tube_id,
            progress=0.0,
            step=0.0,
            mahalanobis=0.0,
            inside=True,
            slack=0.0,
            solve_time_ms=0.0,
            iterations=0,
            last_error=None,
        )
        return command, status

    def set_tube(self, tube: TubeData) -> None:
        """Keep holding; note the id of the tube the daemon switched to (checked data)."""
        self.tube_id = tube.id


def hold_factory(robot: Any, tube: TubeData) -> HoldController:
    """Controller factory of the daemon for the round trip without the solve."""
    return HoldController(robot, tube)


# ------------------------------------------------------------------------------ 1. codecs


def _codecs() -> tuple[list[list[object]], dict[str, Any]]:
    rng = np.random.default_rng(0)
    state = RobotState(1.0, rng.normal(size=43), rng.normal(size=42))
    command = Command(1.0, rng.normal(size=36), rng.normal(size=36), gripper_closed=True)

    def state_json() -> bytes:
        obj = {"schema": "pft.state/1", "stamp": state.stamp, "q": state.q.tolist()}
        obj["v"] = state.v.tolist()
        return json.dumps(obj).encode()

    def command_json() -> bytes:
        return json.dumps({"schema": "pft.command/2", **command.to_dict()}).encode()

    sj, cj = state_json(), command_json()
    sb, cb = codec.encode_state(state), codec.encode_command(command)

    def state_from_json() -> RobotState:
        o = json.loads(sj)
        return RobotState(o["stamp"], np.array(o["q"]), np.array(o["v"]))

    def command_from_json() -> Command:
        o = json.loads(cj)
        return Command(
            o["stamp"], np.array(o["q_target"]), np.array(o["v_target"]), o["gripper_closed"]
        )

    cases = {
        "state encode, binary": (lambda: codec.encode_state(state), len(sb)),
        "state encode, JSON": (state_json, len(sj)),
        "state decode, binary": (lambda: codec.decode_state(sb, 43, 42), len(sb)),
        "state decode, JSON": (state_from_json, len(sj)),
        "command encode, binary": (lambda: codec.encode_command(command), len(cb)),
        "command encode, JSON": (command_json, len(cj)),
        "command decode, binary": (lambda: codec.decode_command(cb, 36), len(cb)),
        "command decode, JSON": (command_from_json, len(cj)),
    }
    rows: list[list[object]] = []
    out: dict[str, Any] = {}
    for name, (fn, size) in cases.items():
        s = summary_ms(time_calls(fn, repeat=20000, warmup=200))
        out[name] = {"median_us": 1e3 * s["median_ms"], "p99_us": 1e3 * s["p99_ms"], "bytes": size}
        rows.append([name, 1e3 * s["median_ms"], 1e3 * s["p99_ms"], size])
    return rows, out


# ------------------------------------------------------------------------------ helpers


def _start_child(system: LoopbackSystem, name: str, code: str, *args: str) -> None:
    """Start ``python -c CODE ARGS`` as process ``name`` of ``system``, run from the project."""
    system.start(name, [sys.executable, "-c", code, *args], cwd=ROOT)


def _scene(n_steps: int | None = None, seed: int = 1) -> tuple[Any, Any, bytes]:
    """(environment, tube, tube bytes) of the box-to-platform task, demonstrations ``seed``."""
    from learner.construction import learn_pft
    from learner.io.tube_file import tube_to_json
    from pft.sim import box_task

    demos = box_task.generate(5, seed)
    env = box_task.random_environment(np.random.default_rng(5))
    tube = learn_pft(demos, env, length=n_steps)
    return env, tube, tube_to_json(tube)


_DAEMON = """
import sys
from pft.services.executor import DaemonSettings, run_daemon
from pft import bus
factory = None
if sys.argv[2] == "hold":
    from benchmarks.bench_zenoh import hold_factory as factory
run_daemon(bus.loopback(int(sys.argv[1])), DaemonSettings(), factory=factory)
"""


class _Answers:
    """The newest command per stamp, handed from the callback with an event."""

    def __init__(self) -> None:
        self.lock = threading.Lock()
        self.event = threading.Event()
        self.data: bytes | None = None
        self.arrival = 0.0

    def on_command(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        now = time.perf_counter()
        with self.lock:
            self.data, self.arrival = data, now
        self.event.set()

    def wait_for(self, stamp: float, timeout: float) -> tuple[Command, float] | None:
        deadline = time.perf_counter() + timeout
        while True:
            with self.lock:
                data, arrival = self.data, self.arrival
            if data is not None:
                cmd = codec.decode_command(data)
                if cmd.stamp >= stamp - 1e-9:
                    return cmd, arrival
            remaining = deadline - time.perf_counter()
            if remaining <= 0:
                return None
            self.event.wait(remaining)
            self.event.clear()


# ------------------------------------------------------------------------------ 2. round trip


def _round_trip(
    mode: str, env: Any, tubes: tuple[tuple[str, bytes], tuple[str, bytes]], n: int
) -> dict[str, Any]:
    """``n`` round trips (after 50 to warm up); the second tube is put halfway.

    Args:
        mode: "solve" (the MPC executor) or "hold" (:class:`HoldController`).
        env: the scene's environment.
        tubes: (id, payload) of the first tube and of the one switched to.
        n: round trips measured.
    """
    import robot_models
    from pft.sim import box_task
    from pft.sim.plant import Plant

    robot = robot_models.load("athlete")
    scene = box_task.scene_for("athlete")
    plant = Plant(
        robot,
        robot.configurations[scene.configuration],
        box=env.positions["box"],
        platform=env.positions["platform"],
        box_height=scene.box_height,
    )
    keys = bus.Keys("athlete")
    answers = _Answers()
    samples: list[float] = []
    status_ms: list[float] = []
    late = 0
    (_, tube_bytes), (second_id, second_bytes) = tubes
    switch_at = math.inf
    with tempfile.TemporaryDirectory() as logs, LoopbackSystem(Path(logs)) as system:
        session = system.session
        session.declare_subscriber(keys.command, answers.on_command)
        session.declare_queryable(keys.tube, lambda q: q.reply(keys.tube, tube_bytes))
        statuses: list[tuple[float, bytes]] = []
        session.declare_subscriber(
            keys.status, lambda s: statuses.append((time.perf_counter(), s.payload.to_bytes()))
        )
        pub = session.declare_publisher(
            keys.state, congestion_control=zenoh.CongestionControl.DROP, express=True
        )
        _start_child(system, "daemon", _DAEMON, str(system.port), mode)
        system.wait_alive(["executor"], timeout=30.0, robot="athlete")
        session.put(keys.tube, tube_bytes)
        time.sleep(0.5)
        for k in range(n + 50):
            if k == 50 + n // 2:  # a tube switch at run time
                switch_at = time.perf_counter()
                session.put(keys.tube, second_bytes)
            state = plant.state
            t0 = time.perf_counter()
            pub.put(codec.encode_state(state))
            got = answers.wait_for(state.stamp, timeout=1.0)
            if got is None:
                late += 1
                plant.step(
                    Command(
                        state.stamp,
                        state.q[robot.joint_slice_q],
                        np.zeros(36),
                        gripper_closed=False,
                    ),
                    0.02,
                )
                continue
            command, arrival = got
            if k >= 50:  # the first ticks warm caches and the solver up
                samples.append(arrival - t0)
            plant.step(command, 0.02)
        system.stop_all()  # no status arrives while they are read
        switched = math.nan
        for arrival, raw in statuses:
            try:
                msg = codec.decode_status(raw)
            except codec.CodecError:
                continue
            if "daemon_ms" in msg.extra and msg.status.iterations > 0:
                status_ms.append(float(msg.status.solve_time_ms))
            if arrival >= switch_at and msg.status.tube_id == second_id and math.isnan(switched):
                switched = arrival - switch_at
    if math.isnan(switched):
        raise RuntimeError(f"{mode}: the daemon never reported the second tube {second_id}")
    out = summary_ms(np.array(samples))
    out["timeouts"] = late
    out["switch_ms"] = 1e3 * switched
    if status_ms:
        out["solve_median_ms"] = float(np.median(status_ms))
    return out


# ------------------------------------------------------------------------------ 3. tube delivery

_ECHO = """
import sys, threading, collections
from pft import bus
from learner.io.tube_file import tube_from_json
inbox = collections.deque()
wake = threading.Event()
def on(sample):
    inbox.append(sample.payload.to_bytes()); wake.set()
flag = bus.StopFlag().install()
with bus.open_session(bus.loopback(int(sys.argv[1]))) as s:
    s.declare_subscriber("bench/tube", on)
    token = s.liveliness().declare_token("pft/alive/bench/executor")
    while not flag.is_set():
        wake.wait(0.05); wake.clear()
        while inbox:
            data = inbox.popleft()
            if len(data) > 16:
                tube_from_json(data, "bench")
            s.put("bench/ack", data[:16])
"""


def _tube_delivery(tube_bytes: bytes, n: int) -> dict[str, Any]:
    answers = _Answers()
    results: dict[str, Any] = {}
    with tempfile.TemporaryDirectory() as logs, LoopbackSystem(Path(logs)) as system:
        session = system.session
        session.declare_subscriber("bench/ack", answers.on_command)
        _start_child(system, "echo", _ECHO, str(system.port))
        system.wait_alive(["executor"], timeout=30.0, robot="bench")
        time.sleep(0.3)
        for name, payload in (("16-byte echo", b"x" * 16), ("200-step tube", tube_bytes)):
            samples = []
            for _ in range(n + 5):
                with answers.lock:
                    answers.data = None
                answers.event.clear()
                t0 = time.perf_counter()
                session.put("bench/tube", payload)
                if not answers.event.wait(5.0):
                    raise RuntimeError(f"{name}: no acknowledgement")
                samples.append(answers.arrival - t0)
            results[name] = summary_ms(np.array(samples[5:]))
            results[name]["bytes"] = len(payload)
    return results


# ------------------------------------------------------------------------------ 4. control rate


def _control_rate(env: Any, tube_bytes: bytes, seconds: float) -> dict[str, Any]:
    from learner.io.environment_file import write_environment

    keys = bus.Keys("athlete")
    stamps: list[float] = []
    modes: dict[str, int] = {}
    with tempfile.TemporaryDirectory() as tmp:
        env_path = Path(tmp) / "env.json"
        write_environment(env_path, env)
        with LoopbackSystem(Path(tmp) / "logs") as system:
            session = system.session
            session.declare_subscriber(keys.command, lambda s: stamps.append(time.perf_counter()))

            def on_status(sample: zenoh.Sample) -> None:
                try:
                    mode = codec.decode_status(sample.payload.to_bytes()).status.mode
                except codec.CodecError:
                    return
                modes[mode] = modes.get(mode, 0) + 1

            session.declare_subscriber(keys.status, on_status)
            session.declare_queryable(keys.tube, lambda q: q.reply(keys.tube, tube_bytes))
            quiet = ("--log-level", "WARNING")
            system.start("sim", system.client("sim", "--environment", str(env_path), *quiet))
            system.start("executor", system.client("executor", *quiet))
            system.wait_alive(["executor", "robot"], timeout=30.0, robot="athlete")
            session.put(keys.tube, tube_bytes)
            time.sleep(2.0)
            stamps.clear()
            modes.clear()
            time.sleep(seconds)
            window = list(stamps)
    t = np.array(window)
    edges = np.arange(t[0], t[-1], 1.0) if t.size else np.array([])
    counts = np.array([np.count_nonzero((t >= a) & (t < a + 1.0)) for a in edges[:-1]])
    gaps = np.diff(t) if t.size > 1 else np.array([0.0])
    return {
        "seconds": seconds,
        "commands": int(t.size),
        "rate_hz_mean": float(t.size / seconds),
        "rate_hz_min_1s": int(counts.min()) if counts.size else 0,
        "rate_hz_median_1s": float(np.median(counts)) if counts.size else 0.0,
        "gap_median_ms": float(np.median(gaps) * 1e3),
        "gap_p99_ms": float(np.percentile(gaps, 99) * 1e3),
        "gap_max_ms": float(np.max(gaps) * 1e3),
        "status_modes": modes,
    }


def main(out_dir: Path) -> dict[str, Any]:
    rows, codecs = _codecs()
    print_table(
        "payload codecs (ATHLETE: state nq 43 / nv 42, command 36 joints)",
        ["case", "median [us]", "p99 [us]", "bytes"],
        rows,
    )
    env, tube, tube_bytes = _scene()
    _, second, second_bytes = _scene(seed=2)
    tubes = ((tube.id(), tube_bytes), (second.id(), second_bytes))
    round_trip = {
        "with the solve (MPC executor)": _round_trip("solve", env, tubes, ROUND_TRIPS),
        "without the solve (hold controller)": _round_trip("hold", env, tubes, ROUND_TRIPS),
    }
    print_table(
        "state -> command round trip through the executor daemon (loopback), a tube switch halfway",
        ["daemon", "median [ms]", "p99 [ms]", "max [ms]", "n", "timeouts", "switch [ms]"],
        [
            [k, v["median_ms"], v["p99_ms"], v["max_ms"], v["n"], v["timeouts"], v["switch_ms"]]
            for k, v in round_trip.items()
        ],
    )
    _, tube200, tube200_bytes = _scene(200)
    delivery = _tube_delivery(tube200_bytes, TUBE_DELIVERIES)
    print_table(
        "tube delivery: put -> received and validated in another process -> 16-byte ack",
        ["payload", "bytes", "median [ms]", "p99 [ms]", "max [ms]", "n"],
        [
            [k, v["bytes"], v["median_ms"], v["p99_ms"], v["max_ms"], v["n"]]
            for k, v in delivery.items()
        ],
    )
    rate = _control_rate(env, tube_bytes, RATE_SECONDS)
    print_table(
        f"control rate held over {rate['seconds']:.0f} s (sim at 50 Hz real time, MPC daemon)",
        [
            "commands",
            "mean [Hz]",
            "min 1-s [Hz]",
            "median 1-s [Hz]",
            "gap med [ms]",
            "gap p99 [ms]",
            "gap max [ms]",
        ],
        [
            [
                rate["commands"],
                rate["rate_hz_mean"],
                rate["rate_hz_min_1s"],
                rate["rate_hz_median_1s"],
                rate["gap_median_ms"],
                rate["gap_p99_ms"],
                rate["gap_max_ms"],
            ]
        ],
    )
    print(f"status modes over the window: {rate['status_modes']}")
    result = {
        "codecs": codecs,
        "round_trip": round_trip,
        "tube_delivery": delivery,
        "tube_steps": tube200.n_steps,
        "control_rate": rate,
    }
    write_json(out_dir, "bench_zenoh", result)
    return result
