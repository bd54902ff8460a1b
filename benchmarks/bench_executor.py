"""One control tick of the executor on ATHLETE (and the Panda), against CasADi/IPOPT.

An undisturbed closed-loop run on the simulated plant (:mod:`pft.sim.plant`): the tool follows
a 3-D tube of standard deviation 2 cm (ATHLETE; 1 cm for the Panda) along a 0.35 m path, with
the horizon N = 10. Every tick (validate the state, forward kinematics, linearise around the
shifted plan, update and solve the OSQP problem, check the command) is timed around
:meth:`executor.Executor.step`; the plant's own step is not. Every 25th tick the same horizon
problem is also solved by the exact program (:class:`executor.reference.ReferenceProgram`,
IPOPT, warm-started from the QP's plan), timed the same way, in the same process.
"""

from __future__ import annotations

import time
from pathlib import Path
from typing import Any

import numpy as np

from benchmarks.common import print_table, summary_ms, write_json

TICKS = 1250
REFERENCE_EVERY = 25


def _tube(robot: Any, start: np.ndarray, sigma: float, seconds: float) -> Any:
    from learner.demonstration import Environment
    from learner.tube import Tube

    n = int(seconds / 0.1) + 1
    s = np.linspace(0.0, 1.0, n)[:, None]
    path = np.array([-0.1, 0.3, 0.15])
    # a smooth (minimum-jerk) progress along the path, as a demonstrated stroke has
    progress = 10 * s**3 - 15 * s**4 + 6 * s**5
    return Tube(
        label="bench",
        dt=0.1,
        frame="world",
        mean=start[None, :] + np.array([0.01, 0.0, -0.01]) + progress * path[None, :],
        covariance=np.repeat((sigma**2 * np.eye(3))[None], n, axis=0),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=5,
        created="2025-01-01T00:00:00.000Z",
    )


def _run(name: str, configuration: str, sigma: float) -> dict[str, Any]:
    import robot_models
    from executor import Executor, ExecutorConfig
    from executor.reference import ReferenceProgram
    from pft.sim.plant import Plant, PlantConfig
    from pft.tubes import tube_spec

    robot = robot_models.load(name)
    q0 = robot.configuration(configuration)
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    cfg = ExecutorConfig()
    dt = cfg.dt
    tube = _tube(robot, kin.position(robot.tool_frame), sigma, TICKS * dt + 2.0)
    ex = Executor(robot, tube_spec(tube), cfg)
    plant = Plant(robot, q0, PlantConfig())
    reference = ReferenceProgram(robot, cfg)
    tick_s, solve_s, iters, ref_s, ref_iters, qp_at_ref = [], [], [], [], [], []
    outside = decelerating = 0
    state = plant.state
    for k in range(TICKS):
        t0 = time.perf_counter()
        command, status = ex.step(state)
        tick_s.append(time.perf_counter() - t0)
        solve_s.append(status.solve_time_ms * 1e-3)
        iters.append(status.iterations)
        outside += status.mode in ("tracking", "recovering", "done") and not status.inside
        decelerating += status.mode == "decelerating"
        problem = ex.mpc.last_problem
        if k % REFERENCE_EVERY == REFERENCE_EVERY - 1 and problem is not None:
            plan = ex.mpc.plan
            t1 = time.perf_counter()
            sol = reference.solve(problem, x0=plan)
            ref_s.append(time.perf_counter() - t1)
            ref_iters.append(sol.iterations)
            qp_at_ref.append(tick_s[-1])
        state = plant.step(command, dt)
    ticks = np.array(tick_s[1:])  # the first tick sets OSQP up
    ref = np.array(ref_s)
    tick = summary_ms(ticks)
    out = {
        "robot": name,
        "horizon": cfg.horizon,
        "qp_variables": ex.mpc.layout.n,
        "qp_rows": ex.mpc.qp.m,
        "tick": tick,
        "solve": summary_ms(np.array(solve_s[1:])),
        "iterations_median": float(np.median(iters[1:])),
        "iterations_p99": float(np.percentile(iters[1:], 99)),
        "reference": summary_ms(ref),
        "reference_iterations_median": float(np.median(ref_iters)),
        "ratio_reference_over_tick": float(np.median(ref) / np.median(ticks)),
        "ticks_outside_tube": int(outside),
        "ticks_decelerating": int(decelerating),
        "meets_budget": bool(tick["median_ms"] <= 1.5 and tick["p99_ms"] <= 5.0),
    }
    return out


def main(out_dir: Path) -> dict[str, Any]:
    results = [_run("athlete", "manipulate", 0.02), _run("panda", "ready", 0.01)]
    rows = []
    for r in results:
        rows.append(
            [
                r["robot"],
                f"{r['qp_variables']}x{r['qp_rows']}",
                r["tick"]["median_ms"],
                r["tick"]["p99_ms"],
                r["solve"]["median_ms"],
                r["iterations_median"],
                r["reference"]["median_ms"],
                r["ratio_reference_over_tick"],
                r["ticks_outside_tube"],
                r["ticks_decelerating"],
            ]
        )
    print_table(
        f"executor tick, N = 10, {TICKS} ticks (reference: every {REFERENCE_EVERY}th tick)",
        [
            "robot",
            "QP n x m",
            "tick med [ms]",
            "tick p99 [ms]",
            "OSQP med [ms]",
            "OSQP it med",
            "IPOPT med [ms]",
            "IPOPT / tick",
            "outside",
            "braking",
        ],
        rows,
    )
    result = {"runs": results}
    write_json(out_dir, "bench_executor", result)
    return result
