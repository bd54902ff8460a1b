"""Where one executor tick's time goes, phase by phase.

The scene of :mod:`benchmarks.bench_executor` (an undisturbed closed loop on the simulated
plant, N = 10, ATHLETE and the Panda). For the run the phases' functions are wrapped with
timers (the wrapping is undone after), and each phase gets its *own* time: a phase's time less
that of the phases it calls (``QP.assemble`` less the terms it computes, for example). What is
in :meth:`executor.Executor.step` but in none of the phases is "the rest of the tick". The
timers cost a little each (about 0.3 us a call here); the phases' sum is therefore a bit above
the plain tick median, which the table also gives (ticks timed without the wrappers, in the
same process).

    python -m benchmarks bench_tick_profile
    python -m benchmarks.bench_tick_profile --ticks 500 --robot panda

The table is the one ``docs/tick_profile.md`` quotes.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.bench_executor import _tube
from benchmarks.common import print_table, write_json

TICKS = 1000
WARMUP = 50
ROBOTS = (("athlete", "manipulate", 0.02), ("panda", "ready", 0.01))


class PhaseClock:
    """Own time of each phase, per tick: a stack of the phases being run."""

    def __init__(self) -> None:
        self._stack: list[list[float]] = []  # [start, time of the phases called inside]
        self.tick: dict[str, float] = {}
        self.calls: dict[str, int] = {}

    def wrap(self, phase: str, fn: Callable[..., Any]) -> Callable[..., Any]:
        """``fn`` timed as part of ``phase``."""
        stack, perf = self._stack, time.perf_counter

        def timed(*args: Any, **kwargs: Any) -> Any:
            frame = [perf(), 0.0]
            stack.append(frame)
            try:
                return fn(*args, **kwargs)
            finally:
                stack.pop()
                elapsed = perf() - frame[0]
                self.tick[phase] = self.tick.get(phase, 0.0) + elapsed - frame[1]
                self.calls[phase] = self.calls.get(phase, 0) + 1
                if stack:
                    stack[-1][1] += elapsed

        return timed


def _targets() -> list[tuple[str, Any, str]]:
    """(phase, owner, attribute) of every function timed: classes and modules of the tick."""
    import osqp

    import executor.controller as controller
    from executor.constraints import joint_limits, stance
    from executor.constraints import tube as tube_rows
    from executor.feed_forward import FeedForward
    from executor.mpc import TubeMPC
    from executor.objectives import braking, posture, slack, smoothness, tracking
    from executor.qp import QP

    out: list[tuple[str, Any, str]] = [
        ("state check", controller, "check_state"),
        ("observe: FK, Jacobians", TubeMPC, "observe"),
        ("observe: FK, Jacobians", TubeMPC, "tool_jacobian"),
        ("observe: feed-forward", FeedForward, "observe"),
        ("tick plan: modes, clock", controller.Executor, "_begin_tick"),
        ("tick plan: modes, clock", controller.Executor, "_advance"),
        ("tick plan: horizon problem", controller.Executor, "_problem"),
        ("shift", TubeMPC, "shifted_plan"),
        ("linearise at the nodes", TubeMPC, "linearize"),
        ("stacking (assemble)", QP, "assemble"),
        ("OSQP update", osqp.OSQP, "update"),
        ("OSQP warm start", osqp.OSQP, "warm_start"),
        ("OSQP solve", osqp.OSQP, "solve"),
        ("targets", TubeMPC, "joint_targets"),
        ("targets, safety", controller.Executor, "_targets"),
        ("status", controller.Executor, "_report"),
    ]
    for kind, modules in (
        ("constraint", (joint_limits, stance, tube_rows)),
        ("objective", (tracking, braking, posture, smoothness, slack)),
    ):
        for module in modules:
            for value in vars(module).values():
                if isinstance(value, type) and "compute" in vars(value):
                    term = getattr(value, "name", value.__name__)
                    out.append((f"{kind}: {term}", value, "compute"))
    return out


@contextmanager
def timed_phases(clock: PhaseClock) -> Iterator[None]:
    """Wrap every target for the ``with`` block; put the originals back after."""
    saved = []
    for phase, owner, attr in _targets():
        original = vars(owner)[attr] if isinstance(owner, type) else getattr(owner, attr)
        saved.append((owner, attr, original))
        setattr(owner, attr, clock.wrap(phase, original))
    try:
        yield
    finally:
        for owner, attr, original in reversed(saved):
            setattr(owner, attr, original)


def profile(name: str, configuration: str, sigma: float, ticks: int) -> dict[str, Any]:
    """Run the scene twice in one process (plain, then with the phase timers): the figures."""
    import robot_models
    from executor import Executor, ExecutorConfig
    from pft.sim.plant import Plant, PlantConfig
    from pft.tubes import tube_spec

    robot = robot_models.load(name)
    q0 = robot.configuration(configuration)
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    cfg = ExecutorConfig()
    tube = _tube(robot, kin.position(robot.tool_frame), sigma, (ticks + WARMUP) * cfg.dt + 2.0)

    def run(clock: PhaseClock | None) -> tuple[list[float], list[dict[str, float]], int]:
        ex = Executor(robot, tube_spec(tube), cfg)
        plant = Plant(robot, q0, PlantConfig())
        state = plant.state
        tick_s: list[float] = []
        per_tick: list[dict[str, float]] = []
        iterations = 0
        for k in range(ticks + WARMUP):
            if clock is not None:
                clock.tick = {}
            t0 = time.perf_counter()
            command, status = ex.step(state)
            elapsed = time.perf_counter() - t0
            if k >= WARMUP:
                tick_s.append(elapsed)
                iterations += status.iterations
                if clock is not None:
                    per_tick.append(dict(clock.tick, total=elapsed))
            state = plant.step(command, cfg.dt)
        return tick_s, per_tick, iterations

    plain, _, iterations = run(None)
    clock = PhaseClock()
    with timed_phases(clock):
        timed, per_tick, _ = run(clock)
    phases = sorted({p for t in per_tick for p in t} - {"total"})
    rows: dict[str, float] = {}
    for p in phases:
        rows[p] = float(np.median([t.get(p, 0.0) for t in per_tick])) * 1e6
    rest = [t["total"] - sum(v for k, v in t.items() if k != "total") for t in per_tick]
    rows["the rest of the tick"] = float(np.median(rest)) * 1e6
    return {
        "robot": name,
        "ticks": ticks,
        "tick_median_us": float(np.median(plain)) * 1e6,
        "tick_p99_us": float(np.percentile(plain, 99)) * 1e6,
        "timed_tick_median_us": float(np.median(timed)) * 1e6,
        "osqp_iterations_mean": iterations / ticks,
        "calls_per_tick": {p: n / (ticks + WARMUP) for p, n in clock.calls.items()},
        "phases_us": rows,
    }


def main(out_dir: Path, ticks: int = TICKS, robots: tuple[str, ...] | None = None) -> dict:
    """Profile each robot's tick; print one table per robot and write the JSON."""
    results = []
    for name, configuration, sigma in ROBOTS:
        if robots is not None and name not in robots:
            continue
        r = profile(name, configuration, sigma, ticks)
        results.append(r)
        total = sum(r["phases_us"].values())
        print_table(
            f"bench_tick_profile: {name}, N = 10, {ticks} ticks: median own time of each phase "
            f"(plain tick median {r['tick_median_us']:.0f} us, p99 {r['tick_p99_us']:.0f} us; "
            f"with the timers {r['timed_tick_median_us']:.0f} us; "
            f"OSQP {r['osqp_iterations_mean']:.1f} iterations a tick)",
            ["phase", "us", "share", "calls/tick"],
            [
                [p, f"{us:.1f}", f"{100 * us / total:.0f} %",
                 f"{r['calls_per_tick'].get(p, 0):.1f}" if p in r["calls_per_tick"] else "-"]
                for p, us in sorted(r["phases_us"].items(), key=lambda kv: -kv[1])
            ],
        )  # fmt: skip
    result = {"results": results}
    write_json(out_dir, "bench_tick_profile", result)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_tick_profile")
    parser.add_argument("--ticks", type=int, default=TICKS)
    parser.add_argument("--robot", action="append", default=None, help="athlete or panda")
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    args = parser.parse_args()
    main(args.out, args.ticks, None if args.robot is None else tuple(args.robot))
