"""The report of ``pft demo`` and its figures, from what the demo recorded on the bus.

:class:`Recording` is what the demo's subscribers collect (statuses, states, tubes, simulator
facts) and :class:`PushTimeline` the push's timeline; once the run is over,
:func:`build_report` makes the JSON report (schema :data:`REPORT_SCHEMA`), :func:`write_figures`
the three PNG figures, and :func:`summary_lines` the summary printed on stdout.
"""

from __future__ import annotations

import collections
import math
import threading
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Final

import numpy as np
import zenoh

from pft import codec
from pft.demo_settings import DemoSettings
from pft.launcher import SHUTDOWN_LIMIT, Stopped

REPORT_SCHEMA: Final = "pft.demo/1"
"""Schema of ``OUT/report.json``."""

FIGURES: Final = ("tube_path.png", "mahalanobis.png", "joints.png")
"""The figures :func:`write_figures` writes to the output folder."""


@dataclass
class Recording:
    """What the demo's subscribers collected, with arrival times (callbacks only append).

    Attributes:
        statuses: (``time.monotonic()`` [s], payload) of every ``pft/<robot>/status``.
        states: (``time.monotonic()`` [s], payload) of every ``pft/<robot>/state``.
        tubes: every ``pft/<robot>/tube`` payload.
        sim: every ``pft/<robot>/sim`` payload.
        lock: held by the callbacks while they append.
    """

    statuses: list[tuple[float, bytes]] = field(default_factory=list)
    states: list[tuple[float, bytes]] = field(default_factory=list)
    tubes: list[bytes] = field(default_factory=list)
    sim: list[bytes] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_status(self, sample: zenoh.Sample) -> None:
        """Subscriber callback of ``pft/<robot>/status``."""
        with self.lock:
            self.statuses.append((time.monotonic(), sample.payload.to_bytes()))

    def on_state(self, sample: zenoh.Sample) -> None:
        """Subscriber callback of ``pft/<robot>/state``."""
        with self.lock:
            self.states.append((time.monotonic(), sample.payload.to_bytes()))

    def on_tube(self, sample: zenoh.Sample) -> None:
        """Subscriber callback of ``pft/<robot>/tube``."""
        with self.lock:
            self.tubes.append(sample.payload.to_bytes())

    def on_sim(self, sample: zenoh.Sample) -> None:
        """Subscriber callback of ``pft/<robot>/sim``."""
        with self.lock:
            self.sim.append(sample.payload.to_bytes())

    def newest_status(self) -> bytes | None:
        """The payload of the newest status, or None before the first."""
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None


@dataclass
class PushTimeline:
    """The push's timeline, in simulated time [s] (status stamps); the demo fills it in.

    Attributes:
        started: when the push began, or None.
        ended: when it ended (distance reached or time up), or None.
        back_inside: when the tool was back inside the tube after leaving it, or None.
        left_tube: whether the tool left the tube during the push or its recovery window.
        peak: the largest Mahalanobis distance seen then.
        slices: how many push messages were put.
        next_slice: when the next push message is due.
        closed: the recovery window passed without the tool coming back.
        message: the push message as a dict (the report's record of it), or None.
    """

    started: float | None = None
    ended: float | None = None
    back_inside: float | None = None
    left_tube: bool = False
    peak: float = 0.0
    slices: int = 0
    next_slice: float = 0.0
    closed: bool = False
    message: dict[str, Any] | None = None

    @property
    def recovery_time(self) -> float | None:
        """From the push's end until back inside [s] (0 if never out), or None if not back."""
        if self.ended is None:
            return None
        if not self.left_tube:
            return 0.0
        if self.back_inside is None:
            return None
        return self.back_inside - self.ended


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def build_report(
    settings: DemoSettings,
    record: Recording,
    push: PushTimeline,
    sim_facts: dict[str, Any] | None,
    stopped: Mapping[str, Stopped],
    finished: bool,
    timed_out: bool,
    wall: float,
) -> dict[str, Any]:
    """The JSON report (schema :data:`REPORT_SCHEMA`).

    Outcome and checks, settings, push, containment, limits, solve and tick times, and how
    each process stopped.

    Args:
        settings: what ran.
        record: what the subscribers collected.
        push: the push's timeline.
        sim_facts: the simulated robot's last facts (``pft.sim/1``), or None.
        stopped: how each started process ended, by role, in start order (empty when the demo
            started none).
        finished: the executor reported ``done`` with the gripper open.
        timed_out: the wall-clock limit passed first.
        wall: wall time of the run [s].

    Returns:
        The report, JSON-ready.
    """
    from scipy.stats import chi2

    import robot_models

    statuses = []
    for _, raw in record.statuses:
        try:
            statuses.append(codec.decode_status(raw))
        except codec.CodecError:
            continue
    tracking = [m.status for m in statuses if m.status.mode in ("tracking", "recovering", "done")]
    undisturbed = [
        s
        for s in tracking
        if push.started is None
        or s.stamp < push.started
        or (push.back_inside is not None and s.stamp >= push.back_inside)
    ]
    solve = np.array([s.solve_time_ms for s in tracking if s.iterations > 0], dtype=float)
    tick = np.array([m.status.tick_time_ms for m in statuses], dtype=float)
    daemon_ms = np.array(
        [float(m.extra["daemon_ms"]) for m in statuses if "daemon_ms" in m.extra], dtype=float
    )

    robot = robot_models.load(settings.robot)
    lim = robot.limits
    q_min, q_max = np.asarray(lim.q_min), np.asarray(lim.q_max)
    sq = robot.joint_slice_q
    worst = 0.0
    worst_joint = None
    margin = math.inf
    for _, raw in record.states:
        try:
            q = codec.decode_state(raw).q[sq]
        except codec.CodecError:
            continue
        excess = np.maximum(q - q_max, q_min - q)
        k = int(np.argmax(excess))
        if excess[k] > worst:
            worst, worst_joint = float(excess[k]), lim.names[k]
        margin = min(margin, float(np.min(np.minimum(q - q_min, q_max - q))))
    metrics = (sim_facts or {}).get("metrics", {})
    plant_excess = max(
        float(metrics.get("max_position_excess", 0.0)),
        float(metrics.get("max_command_excess", 0.0)),
    )
    box_state = metrics.get("box_state")
    recovery_time = push.recovery_time
    recovered = (
        push.ended is not None
        and recovery_time is not None
        and recovery_time <= settings.recover_within
    )
    clean = all(s.code == 0 and s.seconds <= SHUTDOWN_LIMIT for s in stopped.values())
    limits_ok = worst <= 1e-6 and plant_excess <= 1e-6
    box_ok = box_state == "platform"
    success = bool(finished and recovered and limits_ok and box_ok and clean)
    boundary = math.sqrt(float(chi2.ppf(0.95, 3)))
    tube_info = None
    if record.tubes:
        from learner.io.tube_file import tube_from_json

        tube = tube_from_json(record.tubes[-1], "pft tube")
        tube_info = {
            "id": tube.id(),
            "label": tube.label,
            "n_steps": tube.n_steps,
            "dt": tube.dt,
            "duration_s": tube.duration,
            "n_demonstrations": tube.n_demonstrations,
            "environment": {k: v.tolist() for k, v in tube.environment.positions.items()},
        }
    sim_time = statuses[-1].status.stamp if statuses else 0.0
    return {
        "schema": REPORT_SCHEMA,
        "success": success,
        "checks": {
            "task_completed": finished,
            "push_recovered": recovered,
            "within_limits": limits_ok,
            "box_on_platform": box_ok,
            "clean_shutdown": clean,
        },
        "settings": {k: str(v) if isinstance(v, Path) else v for k, v in asdict(settings).items()},
        "timed_out": timed_out,
        "wall_time_s": wall,
        "sim_time_s": sim_time,
        "final_mode": statuses[-1].status.mode if statuses else None,
        "tube": tube_info,
        "push": {
            "message": push.message,
            "slices": push.slices,
            "start_s": push.started,
            "end_s": push.ended,
            "peak_mahalanobis": push.peak,
            "left_tube": push.left_tube,
            "back_inside_s": push.back_inside,
            "recovery_time_s": recovery_time,
        },
        "containment": {
            "boundary": boundary,
            "ticks_tracking": len(tracking),
            "ticks_undisturbed": len(undisturbed),
            "inside_undisturbed": (
                sum(s.inside for s in undisturbed) / len(undisturbed) if undisturbed else None
            ),
            "inside_all": sum(s.inside for s in tracking) / len(tracking) if tracking else None,
            "max_mahalanobis_undisturbed": _finite(
                max((s.mahalanobis for s in undisturbed if math.isfinite(s.mahalanobis)), default=0)
            ),
        },
        "limits": {
            "max_state_excess_rad": worst,
            "worst_joint": worst_joint,
            "min_margin_rad": _finite(margin),
            "plant_max_excess_rad": plant_excess,
            "max_wheel_drift_m": metrics.get("max_wheel_drift"),
        },
        "solve_ms": _stats(solve),
        "tick_ms": _stats(tick),
        "daemon_ms": _stats(daemon_ms),
        "statuses": len(statuses),
        "states": len(record.states),
        "decelerating_ticks": sum(m.status.mode == "decelerating" for m in statuses),
        "modes": dict(collections.Counter(m.status.mode for m in statuses)),
        "errors": [
            {"error": e, "ticks": n}
            for e, n in collections.Counter(
                m.status.last_error for m in statuses if m.status.last_error
            ).most_common(5)
        ],
        "box_state": box_state,
        "sim": sim_facts,
        "processes": [
            {"role": role, "exit_code": s.code, "stop_time_s": _finite(s.seconds)}
            for role, s in stopped.items()
        ],
    }


def _stats(values: np.ndarray) -> dict[str, float | int | None]:
    if values.size == 0:
        return {"median": None, "p99": None, "max": None, "n": 0}
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "max": float(np.max(values)),
        "n": int(values.size),
    }


def write_figures(
    settings: DemoSettings, record: Recording, push: PushTimeline, report: dict[str, Any]
) -> None:
    """Write the three PNG figures of :data:`FIGURES` to ``settings.out`` (Agg backend).

    ``tube_path.png``: the tube (95 % ellipsoid sections) and the executed tool path in 3D;
    ``mahalanobis.png``: the tool's distance to the tube over time, the push marked;
    ``joints.png``: the joint positions against their limits, one panel per limb.
    """
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    import robot_models
    from robot_models.kinematics import Kinematics

    out = Path(settings.out)
    robot = robot_models.load(settings.robot)
    kin = Kinematics(robot)
    t0 = record.states[0][0] if record.states else 0.0
    stamps, tool, joints = [], [], []
    for _, raw in record.states:
        try:
            state = codec.decode_state(raw, nq=robot.nq, nv=robot.nv)
        except codec.CodecError:
            continue
        kin.update(state.q)
        stamps.append(state.stamp)
        tool.append(kin.position(robot.tool_frame))
        joints.append(np.asarray(state.q[robot.joint_slice_q]))
    del t0
    tool_arr = np.array(tool).reshape(-1, 3)

    # 1. tube and tool path in 3D
    fig = plt.figure(figsize=(8, 7))
    ax = fig.add_subplot(projection="3d")
    if record.tubes:
        from learner.io.tube_file import tube_from_json

        tube = tube_from_json(record.tubes[-1], "pft tube")
        mu = tube.mean
        ax.plot(mu[:, 0], mu[:, 1], mu[:, 2], color="tab:blue", lw=1.5, label="tube centre")
        boundary = float(report["containment"]["boundary"])
        u = np.linspace(0, 2 * np.pi, 24)
        for k in np.linspace(0, tube.n_steps - 1, 14).astype(int):
            w, v = np.linalg.eigh(tube.covariance[k])
            for i in range(3):  # the ellipsoid's three principal sections
                a, b = [j for j in range(3) if j != i]
                ring = (
                    np.outer(np.cos(u), v[:, a] * math.sqrt(w[a]))
                    + np.outer(np.sin(u), v[:, b] * math.sqrt(w[b]))
                ) * boundary + mu[k]
                ax.plot(ring[:, 0], ring[:, 1], ring[:, 2], color="tab:blue", lw=0.4, alpha=0.5)
        for name, p in tube.environment.positions.items():
            ax.scatter(*p, s=60, marker="s", label=name)
    if tool_arr.size:
        ax.plot(
            tool_arr[:, 0],
            tool_arr[:, 1],
            tool_arr[:, 2],
            color="tab:red",
            lw=1.0,
            label="executed tool path",
        )
        if push.started is not None:
            k = int(np.searchsorted(stamps, push.started))
            k = min(k, len(tool_arr) - 1)
            ax.scatter(*tool_arr[k], color="black", s=40, marker="x", label="push")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.set_title("Tube (95 % ellipsoid sections) and executed tool path")
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "tube_path.png", dpi=110)
    plt.close(fig)

    # 2. Mahalanobis distance over time
    statuses = []
    for _, raw in record.statuses:
        try:
            statuses.append(codec.decode_status(raw).status)
        except codec.CodecError:
            continue
    fig, ax2 = plt.subplots(figsize=(9, 4))
    ts = [s.stamp for s in statuses if math.isfinite(s.mahalanobis)]
    ds = [s.mahalanobis for s in statuses if math.isfinite(s.mahalanobis)]
    ax2.plot(ts, ds, color="tab:red", lw=1.0, label="tool's Mahalanobis distance")
    ax2.axhline(
        report["containment"]["boundary"],
        color="tab:blue",
        ls="--",
        label="tube boundary sqrt(chi2_3(0.95))",
    )
    if push.started is not None:
        end = push.ended if push.ended is not None else push.started
        ax2.axvspan(push.started, end, color="orange", alpha=0.4, label="push")
    if push.back_inside is not None:
        ax2.axvline(push.back_inside, color="tab:green", ls=":", label="back inside")
    ax2.set_xlabel("time [s] (simulated)")
    ax2.set_ylabel("distance [-]")
    ax2.set_title("Distance to the tube at its clock")
    ax2.legend(fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "mahalanobis.png", dpi=110)
    plt.close(fig)

    # 3. joint positions against their limits, one panel per limb
    lim = robot.limits
    q_min, q_max = np.asarray(lim.q_min), np.asarray(lim.q_max)
    n = robot.n_joints
    per = 6 if n % 6 == 0 else n
    panels = n // per
    cols = 3 if panels >= 3 else panels
    rows = math.ceil(panels / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4 * cols, 2.8 * rows), squeeze=False)
    q_arr = np.array(joints).reshape(-1, n)
    for panel in range(panels):
        ax3 = axes[panel // cols][panel % cols]
        for j in range(panel * per, (panel + 1) * per):
            span = q_max[j] - q_min[j]
            if q_arr.size:
                ax3.plot(stamps, (q_arr[:, j] - q_min[j]) / span, lw=0.9, label=lim.names[j])
        ax3.axhline(0.0, color="black", lw=0.8)
        ax3.axhline(1.0, color="black", lw=0.8)
        ax3.set_ylim(-0.05, 1.05)
        ax3.set_title(f"joints {panel * per + 1}-{(panel + 1) * per}", fontsize=9)
        ax3.set_ylabel("(q - q_min) / (q_max - q_min)", fontsize=7)
        ax3.set_xlabel("time [s] (simulated)", fontsize=7)
        ax3.legend(fontsize=6, loc="best")
    for panel in range(panels, rows * cols):
        axes[panel // cols][panel % cols].axis("off")
    fig.suptitle("Joint positions against their limits (0 and 1)")
    fig.tight_layout()
    fig.savefig(out / "joints.png", dpi=100)
    plt.close(fig)


def summary_lines(report: dict[str, Any]) -> list[str]:
    """The human summary of a report, one line each."""

    def num(x: Any, fmt: str = ".2f") -> str:
        return "-" if x is None else format(x, fmt)

    push = report["push"]
    cont = report["containment"]
    lim = report["limits"]
    solve = report["solve_ms"]
    lines = [
        f"result: {'SUCCESS' if report['success'] else 'FAILED'}  "
        + ", ".join(f"{k}={'yes' if v else 'NO'}" for k, v in report["checks"].items()),
        f"time: {num(report['wall_time_s'], '.1f')} s wall, {num(report['sim_time_s'], '.1f')} s "
        f"simulated; final mode {report['final_mode']}, box {report['box_state']}",
        f"push: {push['slices']} slices from t={num(push['start_s'])} s to {num(push['end_s'])} s,"
        f" peak distance {num(push['peak_mahalanobis'])}; back inside after "
        f"{num(push['recovery_time_s'])} s",
        f"tube containment: {num(100 * (cont['inside_undisturbed'] or 0), '.1f')} % of "
        f"{cont['ticks_undisturbed']} undisturbed ticks inside (boundary {cont['boundary']:.2f})",
        f"limits: worst excess {lim['max_state_excess_rad']:.2e} rad, smallest margin "
        f"{num(lim['min_margin_rad'], '.3f')} rad, wheel drift "
        f"{num(lim['max_wheel_drift_m'], '.4f')} m",
        f"solve: median {num(solve['median'])} ms, p99 {num(solve['p99'])} ms, max "
        f"{num(solve['max'])} ms over {solve['n']} solves",
    ]
    for e in report["errors"][:3]:
        lines.append(f"status error ({e['ticks']} ticks): {e['error']}")
    for p in report["processes"]:
        lines.append(
            f"process {p['role']}: exit {p['exit_code']}, stopped in {num(p['stop_time_s'])} s"
        )
    return lines
