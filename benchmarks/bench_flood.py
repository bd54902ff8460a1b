"""The largest tube the caps allow, put every 0.5 s while the executor runs: does control starve?

The tube is the task's own, resampled to :data:`learner.tube.MAX_STEPS` (10,000) steps, with
an orientation per step (a quaternion and its 3 x 3 covariance: the largest members the
format has), and padded with spaces to just under the tube payload cap (16 MiB): the most
work a valid tube can cost a reader. Two such tubes (1 mm apart, so each put is a real switch)
alternate.

Two parts:

1. **The choice** (in this process, no bus): a 50 Hz loop of a small numpy tick, its lateness
   measured while the largest tube is prepared (parsed, checked, its id computed,
   precomputed) by a thread of the same process, then by :class:`pft.tubes.TubePreparer` (a
   process of its own). The parser holds Python's interpreter lock, so only the second leaves
   the loop alone; that is why the daemon uses it.
2. **The system**, on this machine's loopback (scouting off): ``pft sim`` (ATHLETE, real time,
   50 Hz, the box-to-platform scene) and ``pft executor`` (the MPC daemon), following the
   task's tube. For ``seconds`` without the flood, then for ``seconds`` with a put every 0.5 s
   (from a process of its own), then for ``seconds`` with the same puts on a key no process
   subscribes to (the machine's cost of moving the payloads, without the executor's):
   the largest gap between the commands this process receives (and between the robot's
   states: when the loaded machine holds the simulated robot back there is nothing to
   answer), commands per 1-s window, the
   controller's tick time (status ``tick_time_ms``) and the daemon's state-to-command time
   (``extra.daemon_ms``), median / p99 / max, tubes switched to, and the machine's load.

The issue's bars: the largest gap between commands under 2 periods (40 ms), the tick p99
under 5 ms. The load average is in the table: on a shared 2-core machine other work moves the
tick figures as much as anything measured here.

    python -m benchmarks bench_flood                        # 20 s per phase
    PFT_FLOOD_SECONDS=10 python -m benchmarks bench_flood   # a quick look
    PFT_FLOOD_NICE=-10 python -m benchmarks bench_flood     # ahead of the machine's other work

``PFT_FLOOD_NICE`` changes the benchmark's priority (``os.nice``; its processes inherit it,
the tube preparer stays 19 below it): on a machine shared with other work, a negative value
measures what the flood costs rather than what the other work does (the JSON says which).
"""

from __future__ import annotations

import itertools
import json
import os
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path
from typing import Any, Final

import numpy as np

from benchmarks.common import print_table, run_timed, write_json
from pft import bus, codec
from pft.launcher import LoopbackSystem

DEFAULT_SECONDS: Final = 20.0
ROBOT: Final = "athlete"
PUT_PERIOD: Final = 0.5
"""A tube is put every this many seconds during the flood [s]."""
OTHER_KEY: Final = "pft/elsewhere/tube"
"""The key of the control phase: the same puts where no process subscribes (what moving the
payloads costs the machine, the executor not taking them)."""
DT: Final = 0.02

PUTTER: Final = """
import sys, time
from pathlib import Path
from pft import bus
port, key, period, seconds, *files = sys.argv[1:]
payloads = [Path(f).read_bytes() for f in files]
with bus.open_session(bus.loopback(int(port))) as session:
    pub = session.declare_publisher(key)  # congestion control DROP, as the learner puts
    time.sleep(1.0)
    t0, puts = time.monotonic(), 0
    while time.monotonic() - t0 < float(seconds):
        pub.put(payloads[puts % len(payloads)])
        puts += 1
        time.sleep(max(0.0, t0 + puts * float(period) - time.monotonic()))
    print(puts, flush=True)
"""
"""The flood's putter, a process of its own: a put of 16 MiB holds its process's interpreter
for tens of milliseconds, which in this process would delay the measurement, not the
executor. Congestion control DROP (Zenoh's default), as the learner puts its tubes."""


# ------------------------------------------------------------------------------ the tube


def _scene(folder: Path) -> tuple[Path, Any]:
    """The task's environment file and its tube (learned here, as the learner would)."""
    from learner.construction import learn_pft
    from learner.io.environment_file import write_environment
    from pft.sim import box_task

    env = box_task.random_environment(np.random.default_rng(5), ROBOT)
    write_environment(folder / "env.json", env)
    return folder / "env.json", learn_pft(box_task.generate(5, 1, ROBOT), env)


def largest_tube(tube: Any, offset: float = 0.0) -> bytes:
    """``tube`` resampled to the most steps allowed, with orientations, padded to the cap.

    Args:
        tube: a learned tube (3-D).
        offset: shift of the mean along x [m] (to make a second, different tube).

    Returns:
        The ``pft.tube/1`` payload, at most the tube cap long.
    """
    from learner.io.tube_file import tube_to_json
    from learner.tube import MAX_STEPS, Tube

    n = MAX_STEPS
    u = np.linspace(0.0, tube.n_steps - 1.0, n)
    i0 = np.minimum(u.astype(np.int64), tube.n_steps - 2)
    f = u - i0
    mean = (1 - f)[:, None] * tube.mean[i0] + f[:, None] * tube.mean[i0 + 1]
    mean[:, 0] += offset
    cov = (1 - f)[:, None, None] * tube.covariance[i0] + f[:, None, None] * tube.covariance[i0 + 1]
    contact = tube.contact[np.rint(u).astype(np.int64)]
    keys = [0, *[k for k in range(1, n) if contact[k] != contact[k - 1]], n - 1]
    keys = sorted(set(keys))
    angle = np.linspace(0.0, 0.5, n)
    quat = np.stack([np.cos(angle / 2), np.zeros(n), np.zeros(n), np.sin(angle / 2)], axis=1)
    big = Tube(
        label=tube.label,
        dt=tube.duration / (n - 1),
        frame=tube.frame,
        mean=mean,
        covariance=cov,
        contact=contact,
        key_steps=keys,
        variables=[],
        environment=tube.environment,
        n_demonstrations=tube.n_demonstrations,
        created=tube.created,
        orientation={
            "kind": "quaternion",
            "mean": quat.tolist(),
            "covariance": np.repeat((1e-3 * np.eye(3))[None], n, axis=0).tolist(),
        },
    )
    payload = tube_to_json(big)
    cap = bus.PAYLOAD_CAPS["tube"]
    pad = cap - len(payload) - 1024
    if pad > 0:  # JSON allows whitespace after the value: the most bytes a reader must take
        payload = payload + b" " * pad
    return payload


# ------------------------------------------------------------------------------ 1. the choice


def _late_ticks(work: Any, seconds: float) -> dict[str, float]:
    """Lateness of a 50 Hz loop of a small numpy tick while ``work()`` runs [ms]."""
    late: list[float] = []
    a = np.random.default_rng(0).normal(size=(40, 40))
    done = threading.Event()

    def run() -> None:
        work()
        done.set()

    thread = threading.Thread(target=run, daemon=True)
    t0 = time.perf_counter()
    thread.start()
    k = 0
    while time.perf_counter() - t0 < seconds or not done.is_set():
        k += 1
        due = t0 + k * DT
        delay = due - time.perf_counter()
        if delay > 0:
            time.sleep(delay)
        late.append(1e3 * (time.perf_counter() - due))
        np.linalg.solve(a @ a.T + np.eye(40), a[0])
    thread.join()
    arr = np.asarray(late)
    return {
        "late_p50_ms": float(np.median(arr)),
        "late_p99_ms": float(np.percentile(arr, 99)),
        "late_max_ms": float(arr.max()),
        "ticks": int(arr.size),
    }


def _choice(payload: bytes, seconds: float) -> list[dict[str, Any]]:
    from pft.tubes import TubePreparer, prepare_tube

    rows: list[dict[str, Any]] = []
    rows.append({"preparation": "none", **_late_ticks(lambda: None, seconds)})
    spent: list[float] = []

    def in_thread() -> None:
        for _ in range(3):
            prepared = prepare_tube(payload, "bench")
            assert prepared.error is None, prepared.error
            spent.append(prepared.prepare_ms)

    rows.append({"preparation": "thread", **_late_ticks(in_thread, seconds)})
    rows[-1]["prepare_ms"] = float(np.median(spent))
    ready = threading.Event()
    results: list[Any] = []

    def on_ready(prepared: Any) -> None:
        results.append(prepared)
        ready.set()

    with TubePreparer(on_ready) as preparer:
        preparer.submit(b"{}", "warm-up")  # the process's start, not measured
        ready.wait(120.0)
        ready.clear()

        def in_process() -> None:
            for _ in range(3):
                preparer.submit(payload, "bench")
                ready.wait(120.0)
                ready.clear()

        rows.append({"preparation": "process", **_late_ticks(in_process, seconds)})
    rows[-1]["prepare_ms"] = float(np.median([r.prepare_ms for r in results[1:]]))
    return rows


# ------------------------------------------------------------------------------ 2. the system


class _Watch:
    """Statuses and command arrival times on the bus; callbacks only append."""

    def __init__(self, session: Any) -> None:
        self.lock = threading.Lock()
        self.statuses: list[tuple[float, bytes]] = []
        self.commands: list[float] = []
        self.states: list[float] = []
        self.subs = [
            session.declare_subscriber(f"pft/{ROBOT}/status", self._status),
            session.declare_subscriber(f"pft/{ROBOT}/command", self._command),
            session.declare_subscriber(f"pft/{ROBOT}/state", self._state),
        ]

    def _status(self, sample: Any) -> None:
        item = (time.monotonic(), sample.payload.to_bytes())
        with self.lock:
            self.statuses.append(item)

    def _command(self, sample: Any) -> None:
        t = time.monotonic()
        with self.lock:
            self.commands.append(t)

    def _state(self, sample: Any) -> None:
        t = time.monotonic()
        with self.lock:
            self.states.append(t)

    def window(self, t0: float, t1: float) -> tuple[list[codec.StatusMessage], np.ndarray]:
        with self.lock:
            raw = [s for t, s in self.statuses if t0 <= t < t1]
            times = np.array([t for t in self.commands if t0 <= t < t1])
        return [codec.decode_status(s) for s in raw], times

    def state_gap(self, t0: float, t1: float) -> float:
        """The largest gap between the robot's states arriving here in [t0, t1) [s]."""
        with self.lock:
            times = np.array([t for t in self.states if t0 <= t < t1])
        return float(np.diff(times).max()) if times.size > 1 else float("nan")

    def close(self) -> None:
        for sub in self.subs:
            sub.undeclare()


def _stats(values: list[float]) -> dict[str, float]:
    a = np.asarray(values, dtype=float)
    if a.size == 0:
        return {"median_ms": float("nan"), "p99_ms": float("nan"), "max_ms": float("nan"), "n": 0}
    return {
        "median_ms": float(np.median(a)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(np.max(a)),
        "n": int(a.size),
    }


def _phase(
    watch: _Watch, t0: float, t1: float, name: str, puts: int, load: tuple[float, float]
) -> dict[str, Any]:
    messages, times = watch.window(t0, t1)
    gaps = np.diff(times) if times.size > 1 else np.zeros(1)
    edges = np.arange(t0, t1 - 1.0 + 1e-9, 1.0)
    hz = [int(np.count_nonzero((times >= a) & (times < a + 1.0))) for a in edges]
    ticks = [m.status.tick_time_ms for m in messages if m.status.iterations > 0]
    daemon = [float(m.extra["daemon_ms"]) for m in messages if "daemon_ms" in m.extra]
    ids = [m.status.tube_id for m in messages]
    switches = sum(a != b for a, b in itertools.pairwise(ids))
    modes: dict[str, int] = {}
    for m in messages:
        modes[m.status.mode] = modes.get(m.status.mode, 0) + 1
    late = [m for m in messages if (m.status.last_error or "").startswith("late tick")]
    return {
        "phase": name,
        "puts": puts,
        "switches": switches,
        "largest_gap_ms": float(1e3 * gaps.max()),
        "largest_state_gap_ms": 1e3 * watch.state_gap(t0, t1),
        "gap_p99_ms": float(1e3 * np.percentile(gaps, 99)),
        "commands_per_s_min": min(hz) if hz else 0,
        "commands_per_s_max": max(hz) if hz else 0,
        "tick": _stats(ticks),
        "daemon": _stats(daemon),
        "modes": modes,
        "late_ticks": len(late),
        "statuses": len(messages),
        "tubes_rejected": messages[-1].extra.get("tubes_rejected") if messages else None,
        "tube_prepare_ms": messages[-1].extra.get("tube_prepare_ms") if messages else None,
        "load_average_1min": load,
    }


def _system(folder: Path, env: Path, tube_bytes: bytes, big: list[Path], seconds: float) -> Any:
    with LoopbackSystem(folder / "logs") as system:
        session = system.session
        watch = _Watch(session)

        def answer(query: Any) -> None:  # as the learner answers the start-up query
            query.reply(f"pft/{ROBOT}/tube", tube_bytes)
            query.drop()

        queryable = session.declare_queryable(f"pft/{ROBOT}/tube", answer)
        system.start("sim", system.client("sim", "--robot", ROBOT, "--environment", str(env)))
        system.start("executor", system.client("executor", "--robot", ROBOT))
        try:
            system.wait_alive(["robot", "executor"], robot=ROBOT, timeout=120.0)
            deadline = time.monotonic() + 120.0
            while time.monotonic() < deadline:
                messages, _ = watch.window(time.monotonic() - 1.0, time.monotonic())
                if messages and messages[-1].status.mode == "tracking":
                    break
                time.sleep(0.05)
            else:
                raise RuntimeError("the executor did not track within 120 s")
            time.sleep(2.0)
            load0 = os.getloadavg()[0]
            t0 = time.monotonic()
            time.sleep(seconds)
            t1 = time.monotonic()
            quiet = _phase(watch, t0, t1, "no flood", 0, (load0, os.getloadavg()[0]))
            phases = [quiet]
            load = quiet["load_average_1min"][1]
            for name, key in (("flood", f"pft/{ROBOT}/tube"), ("flood elsewhere", OTHER_KEY)):
                argv = [sys.executable, "-c", PUTTER, str(system.port), key]
                argv += [str(PUT_PERIOD), str(seconds), *map(str, big)]
                putter = subprocess.Popen(argv, stdout=subprocess.PIPE, text=True)
                time.sleep(1.0)  # its session opens
                t2 = time.monotonic()
                out, _ = putter.communicate(timeout=seconds + 120.0)
                t3 = time.monotonic()
                puts = int(out.split()[-1])
                now = os.getloadavg()[0]
                phases.append(_phase(watch, t2, t3, name, puts, (load, now)))
                load = now
                time.sleep(2.0)
        finally:
            watch.close()
            queryable.undeclare()
            system.stop("executor")
            system.stop("sim")
        return phases, system.output("executor")


def main(out_dir: Path, seconds: float | None = None) -> dict[str, Any]:
    """Run both parts; print the tables and write ``bench_flood.json``."""
    from learner.io.tube_file import tube_to_json

    if seconds is None:
        seconds = float(os.environ.get("PFT_FLOOD_SECONDS", DEFAULT_SECONDS))
    nice = int(os.environ.get("PFT_FLOOD_NICE", "0"))
    if nice:
        os.nice(nice)
    with tempfile.TemporaryDirectory(prefix="bench_flood_") as tmp:
        folder = Path(tmp)
        env, tube = _scene(folder)
        big = [largest_tube(tube), largest_tube(tube, 0.001)]
        files = []
        for k, payload in enumerate(big):
            files.append(folder / f"largest{k}.json")
            files[-1].write_bytes(payload)
        choice = _choice(big[0], min(seconds, 5.0))
        phases, log = _system(folder, env, tube_to_json(tube), files, seconds)
    print_table(
        "the largest tube prepared beside a 50 Hz loop (this process, no bus)",
        ["preparation", "prepare ms", "late p50 ms", "late p99 ms", "late max ms", "ticks"],
        [
            [
                r["preparation"],
                r.get("prepare_ms", "-"),
                r["late_p50_ms"],
                r["late_p99_ms"],
                r["late_max_ms"],
                r["ticks"],
            ]
            for r in choice
        ],
    )
    print_table(
        f"executor with the largest tube ({len(big[0])} bytes, 10,000 steps) put every "
        f"{PUT_PERIOD:g} s (ATHLETE, 50 Hz, {seconds:g} s per phase, nice {os.nice(0)})",
        [
            "phase",
            "puts",
            "switches",
            "gap max ms",
            "state gap max",
            "gap p99 ms",
            "cmd/s min",
            "tick p50",
            "tick p99",
            "tick max",
            "daemon p99",
            "daemon max",
            "late ticks",
            "load",
        ],
        [
            [
                p["phase"],
                p["puts"],
                p["switches"],
                p["largest_gap_ms"],
                p["largest_state_gap_ms"],
                p["gap_p99_ms"],
                p["commands_per_s_min"],
                p["tick"]["median_ms"],
                p["tick"]["p99_ms"],
                p["tick"]["max_ms"],
                p["daemon"]["p99_ms"],
                p["daemon"]["max_ms"],
                f"{p['late_ticks']}/{p['statuses']}",
                f"{p['load_average_1min'][0]:.1f}-{p['load_average_1min'][1]:.1f}",
            ]
            for p in phases
        ],
    )
    result = {
        "robot": ROBOT,
        "nice": os.nice(0),
        "seconds_per_phase": seconds,
        "tube_bytes": len(big[0]),
        "put_period_s": PUT_PERIOD,
        "choice": choice,
        "phases": phases,
        "executor_log_tail": log[-2000:],
    }
    write_json(out_dir, "bench_flood", json.loads(json.dumps(result, default=float)))
    return result


if __name__ == "__main__":
    run_timed("bench_flood", main, f"{DEFAULT_SECONDS:g} s per phase")
