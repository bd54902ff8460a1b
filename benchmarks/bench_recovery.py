"""The disturbance-recovery harness at scale: the box-to-platform task, pushed, on every robot.

Runs :func:`pft.recovery.run` (the same code as ``pft recovery``) for ``--trials`` trials
(default 200, the run the harness's targets are set for) on ``--jobs`` worker processes
(default: all cores), on one robot (``--robot NAME_OR_FILE``) or on every shipped robot
(``--robot all``, the default), one after the other. Per robot it prints one row per push size
class and the targets (:data:`pft.recovery.TARGETS`); at the end one row per robot (the table
of the README); everything goes to ``bench_out/bench_recovery.json`` (one harness report per
robot, :func:`pft.recovery.report`).

    python -m benchmarks bench_recovery                          # 200 trials on every robot
    python -m benchmarks.bench_recovery --robot ur5 --trials 50  # one robot, a quicker look
    python -m benchmarks.bench_recovery --robot my_arm.toml      # a robot file

``python -m benchmarks`` passes no options: the environment variables ``PFT_RECOVERY_TRIALS``,
``PFT_RECOVERY_JOBS`` and ``PFT_RECOVERY_ROBOT`` set the defaults.
"""

from __future__ import annotations

import argparse
import os
import time
from pathlib import Path
from typing import Any

import robot_models
from benchmarks.common import print_table, write_json
from pft import recovery as harness

ALL = "all"
"""The ``--robot`` value that runs every shipped robot (:func:`robot_models.available`)."""

ROBOT_HEADER = (
    "robot",
    "joints",
    "base",
    "reach [m]",
    "trials",
    "<=2s",
    "t_rec max [s]",
    "limit excess",
    "drift [mm]",
    "box placed",
    "outside undist.",
    "unhandled",
    "targets",
    "wall [s]",
)
"""Columns of the one-row-per-robot table."""


def run_robot(robot: str, trials: int, jobs: int, seed: int = 0) -> dict[str, Any]:
    """The harness on one robot: its tables printed, its report returned."""
    config = harness.RecoveryConfig(robot=robot, trials=trials, seed=seed, jobs=jobs)
    model = robot_models.load(robot)
    t0 = time.perf_counter()
    results = harness.run(config)
    wall = time.perf_counter() - t0
    summary = harness.summarize(results)
    print_table(
        f"recovery harness: {model.name}, {trials} trials, {jobs} jobs, {wall:.0f} s wall",
        harness.TABLE_HEADER,
        harness.table_rows(summary),
    )
    print_table(
        f"{model.name} by push kind",
        harness.TABLE_HEADER,
        harness.table_rows(harness.summarize(results, "kind")),
    )
    met = harness.check_targets(summary)
    print_table(
        f"{model.name} targets",
        ("target", "goal", "met"),
        [(k, str(harness.TARGETS.get(k, 0)), "yes" if ok else "NO") for k, ok in met.items()],
    )
    per_trial = sorted(r.wall_time for r in results)
    print(
        f"trial wall time: median {per_trial[len(per_trial) // 2]:.1f} s, "
        f"max {per_trial[-1]:.1f} s; simulated {sum(r.sim_time for r in results):.0f} s"
    )
    payload = harness.report(config, results, wall)
    payload["robot"] = {
        "name": model.name,
        "joints": model.n_joints,
        "base": "floating" if model.floating_base else "fixed",
        "tool_frame": model.tool_frame,
    }
    return payload


def robot_row(payload: dict[str, Any]) -> list[object]:
    """One row of :data:`ROBOT_HEADER` from a :func:`run_robot` report."""
    a = payload["summary"]["all"]
    met = payload["targets_met"]
    t_max = a["recovery_time_max"]
    missed = [k for k, v in met.items() if not v]
    return [
        payload["robot"]["name"],
        payload["robot"]["joints"],
        payload["robot"]["base"],
        f"{payload['scene']['reach']:.3g}",
        a["trials"],
        f"{100 * a['recovered_within_2s']:.1f} %",
        "-" if t_max is None else f"{t_max:.2f}",
        f"{a['max_limit_excess']:.1e}",
        f"{1e3 * a['max_wheel_drift']:.2f}",
        f"{100 * a['box_on_platform']:.1f} %",
        a["undisturbed_outside"],
        a["unhandled_failures"],
        "MISSED: " + ", ".join(missed) if missed else "all met",
        f"{payload['wall_time_s']:.0f}",
    ]


def main(
    out_dir: Path,
    robot: str | None = None,
    trials: int | None = None,
    jobs: int | None = None,
) -> dict[str, Any]:
    """Run the harness on ``robot`` (or every shipped robot) and write the reports.

    Args:
        out_dir: where ``bench_recovery.json`` goes.
        robot: a robot name or file, or ``"all"``; None reads ``PFT_RECOVERY_ROBOT`` (default
            ``"all"``).
        trials: trials per robot; None reads ``PFT_RECOVERY_TRIALS`` (default 200).
        jobs: worker processes; None reads ``PFT_RECOVERY_JOBS`` (default: all cores).

    Returns:
        ``{"trials", "jobs", "robots": {name: report}, "table": rows}``.
    """
    robot = robot or os.environ.get("PFT_RECOVERY_ROBOT", ALL)
    trials = trials or int(os.environ.get("PFT_RECOVERY_TRIALS", "200"))
    jobs = jobs or int(os.environ.get("PFT_RECOVERY_JOBS", str(os.cpu_count() or 1)))
    robots = robot_models.available() if robot == ALL else [robot]
    reports: dict[str, Any] = {}
    rows = []
    for name in robots:
        payload = run_robot(name, trials, jobs)
        reports[payload["robot"]["name"]] = payload
        rows.append(robot_row(payload))
    print_table(f"recovery harness, {trials} trials per robot", ROBOT_HEADER, rows)
    result = {"trials": trials, "jobs": jobs, "robots": reports, "table": rows}
    write_json(out_dir, "bench_recovery", result)
    return result


if __name__ == "__main__":
    parser = argparse.ArgumentParser(prog="python -m benchmarks.bench_recovery")
    parser.add_argument(
        "--robot", default=None, help=f"a robot name or file, or {ALL!r} (default: {ALL})"
    )
    parser.add_argument("--trials", type=int, default=None, help="trials per robot (200)")
    parser.add_argument("--jobs", type=int, default=None, help="worker processes (all cores)")
    parser.add_argument("--out", type=Path, default=Path("bench_out"))
    args = parser.parse_args()
    main(args.out, args.robot, args.trials, args.jobs)
