"""Soak: the executor daemon at its control rate for ten minutes, the demo task repeated.

What runs, all on this machine's loopback (scouting off):

- this process: the Zenoh router and the operator (it puts the tubes and watches the bus);
- one executor daemon (``pft executor``, the MPC executor, 50 Hz) for the whole soak;
- per repetition, a fresh simulated ATHLETE (``pft sim``, real time, 50 Hz, the scene's box and
  platform) and the tube of the box-to-platform task, put on ``pft/<robot>/tube`` as the learner
  sends it once the daemon answers the new robot. Two tubes of the same scene, learned from two
  demonstration sets, alternate, so every repetition after the first is a tube switch the
  daemon makes at run time. A repetition ends when the executor reports ``done`` with the
  gripper open (or after :data:`REPETITION_LIMIT`); the robot process is stopped and the next
  one starts, until the duration is over.

Sampled: the daemon's resident memory (``VmRSS`` of ``/proc/PID/status``) every
:data:`SAMPLE_PERIOD`, and at the end the part of it that is Zenoh shared memory (mappings of
``/dev/shm`` in ``/proc/PID/smaps``); from every status the controller's tick time
(``tick_time_ms``: linearise, update, solve, check) and the daemon's time from a state's
arrival to its command being encoded (``extra.daemon_ms``); the arrival time of every command.

Figures: tick and daemon time p50/p99/max per minute and overall; commands per second (1-s
windows while a robot runs, the first two seconds of each repetition left out); resident memory
at one minute, at the end and its largest value after the first minute. The memory must not
grow by more than :data:`GROWTH_LIMIT` after the first minute; the growth from ten seconds
after the first tube switch (the start of the second repetition, past the first minute) is
reported too.

The first minute holds the daemon's start, the first tube and the first repetition of the
task; the first tube switch comes after it, past the baseline, so whatever a switch costs
counts as growth. Why that matters (what a switch cost with Zenoh's shared memory on):
``docs/bus.md``.

The processes are started and stopped by :mod:`pft.launcher` (logs in a temporary folder).

    python -m benchmarks bench_soak                        # ten minutes (make bench)
    PFT_SOAK_SECONDS=120 python -m benchmarks bench_soak   # a quick look
    python -m benchmarks.bench_soak --seconds 120 --out bench_out
"""

from __future__ import annotations

import math
import os
import tempfile
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import zenoh

from benchmarks.common import print_table, run_timed, write_json
from pft import bus, codec
from pft.launcher import STOP_TIMEOUT, LoopbackSystem

DEFAULT_SECONDS: Final = 600.0
"""Duration of the soak [s] (``PFT_SOAK_SECONDS`` overrides it)."""
SAMPLE_PERIOD: Final = 2.0
"""Period of the resident-memory samples [s]."""
BASELINE_AT: Final = 60.0
"""Memory growth is measured from the sample at this time into the soak [s]."""
GROWTH_LIMIT: Final = 0.05
"""Largest accepted growth of the resident memory after the first minute (fraction)."""
REPETITION_LIMIT: Final = 150.0
"""Longest one repetition of the task may take [s] (the task takes about 65 s)."""
ROBOT: Final = "athlete"


@dataclass
class _Watch:
    """What the subscribers saw; callbacks only append."""

    statuses: list[tuple[float, bytes]] = field(default_factory=list)
    commands: list[float] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_status(self, sample: zenoh.Sample) -> None:
        item = (time.monotonic(), sample.payload.to_bytes())
        with self.lock:
            self.statuses.append(item)

    def on_command(self, sample: zenoh.Sample) -> None:
        now = time.monotonic()
        with self.lock:
            self.commands.append(now)

    def newest(self) -> tuple[float, bytes] | None:
        with self.lock:
            return self.statuses[-1] if self.statuses else None


def _rss_kib(pid: int) -> int:
    """Resident memory of a process [KiB] (``VmRSS``)."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        for line in f:
            if line.startswith("VmRSS:"):
                return int(line.split()[1])
    raise RuntimeError(f"no VmRSS for process {pid}")


def _scene(folder: Path) -> tuple[Path, list[tuple[str, bytes]]]:
    """The environment file and two tubes (id, payload) of the box-to-platform scene."""
    from learner.construction import learn_pft
    from learner.io.environment_file import write_environment
    from learner.io.tube_file import tube_to_json
    from pft.sim import box_task

    env = box_task.random_environment(np.random.default_rng(5))
    env_path = folder / "environment.json"
    write_environment(env_path, env)
    tubes = []
    for seed in (1, 2):
        tube = learn_pft(box_task.generate(5, seed), env)
        tubes.append((tube.id(), tube_to_json(tube)))
    return env_path, tubes


class _Sampler:
    """Samples the daemon's memory every :data:`SAMPLE_PERIOD` while the soak waits."""

    def __init__(self, pid: int, t0: float) -> None:
        self.pid = pid
        self.t0 = t0
        self.samples: list[tuple[float, int]] = []
        self.next = t0

    def poll(self) -> None:
        now = time.monotonic()
        if now >= self.next:
            self.samples.append((now - self.t0, _rss_kib(self.pid)))
            self.next += SAMPLE_PERIOD

    def wait_until(self, done: Callable[[], bool], deadline: float) -> bool:
        """Sample while waiting for ``done()``; False when ``deadline`` passed first."""
        while time.monotonic() < deadline:
            self.poll()
            if done():
                return True
            time.sleep(0.05)
        return False


def _status_after(
    watch: _Watch, since: float, predicate: Callable[[Any], bool]
) -> Callable[[], bool]:
    """A test that the newest status arrived after ``since`` satisfies ``predicate``."""

    def check() -> bool:
        newest = watch.newest()
        if newest is None or newest[0] < since:
            return False
        try:
            msg = codec.decode_status(newest[1])
        except codec.CodecError:
            return False
        return bool(predicate(msg))

    return check


def _soak(seconds: float, folder: Path) -> dict[str, Any]:
    env_path, tubes = _scene(folder)
    keys = bus.Keys(ROBOT)
    watch = _Watch()
    repetitions: list[dict[str, Any]] = []
    quiet = ("--log-level", "WARNING")

    with LoopbackSystem(folder, connect_timeout=20.0) as system:
        session = system.session
        subs = [
            session.declare_subscriber(keys.status, watch.on_status),
            session.declare_subscriber(keys.command, watch.on_command),
        ]
        system.start("executor", system.client("executor", *quiet))
        system.wait_alive(["executor"], timeout=60.0, robot=ROBOT)
        t0 = time.monotonic()
        sampler = _Sampler(system.pid("executor"), t0)
        end = t0 + seconds
        k = 0
        while time.monotonic() < end:
            tube_id, payload = tubes[k % 2]
            start = time.monotonic()
            system.start("sim", system.client("sim", "--environment", str(env_path), *quiet))
            # the daemon answers the new robot (its clock starts again at 0) ...
            fresh = _status_after(
                watch, start, lambda m: m.status.mode != "decelerating" and m.status.stamp < 2.0
            )
            if not sampler.wait_until(fresh, min(end, start + 60.0)):
                break
            session.put(keys.tube, payload)  # ... then the tube, as the learner sends it
            begun = time.monotonic()

            def is_done(m: codec.StatusMessage, i: str = tube_id) -> bool:
                s = m.status
                return s.tube_id == i and s.mode == "done" and not s.gripper_closed

            done = _status_after(watch, begun, is_done)
            completed = sampler.wait_until(done, min(end, begun + REPETITION_LIMIT))
            finished = time.monotonic()
            newest = watch.newest()
            sim_time = codec.decode_status(newest[1]).status.stamp if newest else 0.0
            system.stop("sim", check=False)
            repetitions.append(
                {
                    "tube": tube_id,
                    "start_s": begun - t0,
                    "end_s": finished - t0,
                    "completed": completed,
                    "sim_time_s": sim_time,
                }
            )
            k += 1
        sampler.poll()
        shm_kib = bus.shared_memory_kib(system.pid("executor"))
        elapsed = time.monotonic() - t0
        for sub in subs:
            sub.undeclare()
        stopped = system.stop_all(timeout=STOP_TIMEOUT)
    exit_code = stopped["executor"].code
    result = _figures(watch, sampler.samples, repetitions, t0, elapsed, exit_code)
    result["memory"]["shared_memory_kib"] = shm_kib
    return result


def _percentiles(values: list[float]) -> dict[str, float | int | None]:
    if not values:
        return {"p50": None, "p99": None, "max": None, "n": 0}
    a = np.asarray(values)
    return {
        "p50": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(np.max(a)),
        "n": int(a.size),
    }


def _figures(
    watch: _Watch,
    samples: list[tuple[float, int]],
    repetitions: list[dict[str, Any]],
    t0: float,
    elapsed: float,
    exit_code: int | None,
) -> dict[str, Any]:
    ticks: list[tuple[float, float, float]] = []  # (time into soak, tick ms, daemon ms)
    modes: dict[str, int] = {}
    for arrival, raw in watch.statuses:
        try:
            msg = codec.decode_status(raw)
        except codec.CodecError:
            continue
        modes[msg.status.mode] = modes.get(msg.status.mode, 0) + 1
        if "daemon_ms" in msg.extra and msg.status.mode != "decelerating":
            ticks.append((arrival - t0, msg.status.tick_time_ms, float(msg.extra["daemon_ms"])))
    minutes = []
    for m in range(max(1, math.ceil(elapsed / 60.0))):
        sel = [t for t in ticks if 60.0 * m <= t[0] < 60.0 * (m + 1)]
        minutes.append(
            {
                "minute": m + 1,
                "tick_ms": _percentiles([t[1] for t in sel]),
                "daemon_ms": _percentiles([t[2] for t in sel]),
            }
        )
    cmd = np.asarray(watch.commands) - t0
    windows: list[int] = []
    for rep in repetitions:
        for a in np.arange(rep["start_s"] + 2.0, rep["end_s"] - 1.0, 1.0):
            windows.append(int(np.count_nonzero((cmd >= a) & (cmd < a + 1.0))))
    times = np.array([s[0] for s in samples])
    rss = np.array([s[1] for s in samples], dtype=float)
    base_at = min(BASELINE_AT, 0.5 * elapsed)
    k0 = int(np.searchsorted(times, base_at)) if times.size else 0
    k0 = min(k0, max(times.size - 1, 0))
    baseline = float(rss[k0]) if rss.size else math.nan
    after = rss[k0:] if rss.size else np.array([math.nan])
    growth = (float(np.max(after)) - baseline) / baseline if rss.size else math.nan
    # the same from 10 s into the second repetition (after the first tube switch at run time)
    steady: dict[str, float | None] = {"from_s": None, "kib": None, "growth": None}
    if len(repetitions) > 1 and rss.size:
        k1 = int(np.searchsorted(times, repetitions[1]["start_s"] + 10.0))
        if k1 < rss.size:
            steady = {
                "from_s": float(times[k1]),
                "kib": float(rss[k1]),
                "growth": (float(np.max(rss[k1:])) - float(rss[k1])) / float(rss[k1]),
            }
    return {
        "seconds": elapsed,
        "repetitions": repetitions,
        "repetitions_completed": sum(bool(r["completed"]) for r in repetitions),
        "tick_ms": _percentiles([t[1] for t in ticks]),
        "daemon_ms": _percentiles([t[2] for t in ticks]),
        "per_minute": minutes,
        "rate_hz": {
            "min_1s": min(windows) if windows else None,
            "median_1s": float(np.median(windows)) if windows else None,
            "windows": len(windows),
        },
        "status_modes": modes,
        "memory": {
            "sample_period_s": SAMPLE_PERIOD,
            "baseline_at_s": float(times[k0]) if times.size else None,
            "baseline_kib": baseline,
            "first_kib": float(rss[0]) if rss.size else None,
            "end_kib": float(rss[-1]) if rss.size else None,
            "max_after_baseline_kib": float(np.max(after)),
            "growth_after_baseline": growth,
            "limit": GROWTH_LIMIT,
            "held": bool(growth <= GROWTH_LIMIT),
            "after_first_switch": steady,
            "samples": [[float(t), int(r)] for t, r in samples],
        },
        "daemon_exit_code": exit_code,
        "load_average": list(os.getloadavg()),
    }


def main(out_dir: Path, seconds: float | None = None) -> dict[str, Any]:
    if seconds is None:
        seconds = float(os.environ.get("PFT_SOAK_SECONDS", str(DEFAULT_SECONDS)))
    if not (math.isfinite(seconds) and seconds > 0):
        raise ValueError(f"soak duration must be a positive number of seconds, got {seconds}")
    with tempfile.TemporaryDirectory(prefix="pft-soak-") as tmp:
        result = _soak(seconds, Path(tmp))
    mem = result["memory"]
    reps = result["repetitions"]
    print_table(
        f"soak: executor daemon, {result['seconds']:.0f} s, {len(reps)} repetitions of the demo "
        f"task ({result['repetitions_completed']} completed)",
        ["minute", "tick p50 [ms]", "tick p99 [ms]", "daemon p99 [ms]", "ticks"],
        [
            [
                m["minute"],
                m["tick_ms"]["p50"] if m["tick_ms"]["p50"] is not None else "-",
                m["tick_ms"]["p99"] if m["tick_ms"]["p99"] is not None else "-",
                m["daemon_ms"]["p99"] if m["daemon_ms"]["p99"] is not None else "-",
                m["tick_ms"]["n"],
            ]
            for m in result["per_minute"]
        ],
    )
    tick, dms, rate = result["tick_ms"], result["daemon_ms"], result["rate_hz"]
    print_table(
        "soak: whole run",
        [
            "tick p50 [ms]",
            "tick p99 [ms]",
            "tick max [ms]",
            "daemon p99 [ms]",
            "rate min 1-s [Hz]",
            "rate median 1-s [Hz]",
        ],
        [[tick["p50"], tick["p99"], tick["max"], dms["p99"], rate["min_1s"], rate["median_1s"]]],
    )
    print_table(
        f"soak: daemon resident memory (every {SAMPLE_PERIOD:.0f} s)",
        [
            "first [MiB]",
            "at 1 min [MiB]",
            "max after [MiB]",
            "end [MiB]",
            "of it /dev/shm [MiB]",
            "growth [%]",
            "held",
        ],
        [
            [
                mem["first_kib"] / 1024,
                mem["baseline_kib"] / 1024,
                mem["max_after_baseline_kib"] / 1024,
                mem["end_kib"] / 1024,
                mem["shared_memory_kib"] / 1024,
                100.0 * mem["growth_after_baseline"],
                f"{'yes' if mem['held'] else 'NO'} (limit {100 * GROWTH_LIMIT:.0f} %)",
            ]
        ],
    )
    steady = mem["after_first_switch"]
    if steady["growth"] is not None:
        print(
            f"from {steady['from_s']:.0f} s (10 s after the first tube switch at run time): "
            f"{steady['kib'] / 1024:.1f} MiB, growth {100 * steady['growth']:.2f} %"
        )
    write_json(out_dir, "bench_soak", result)
    return result


if __name__ == "__main__":
    run_timed("bench_soak", main, f"default {DEFAULT_SECONDS:g} s")
