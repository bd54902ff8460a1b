"""The report of ``pft demo`` and its figures, from what the demo recorded on the bus.

:class:`Recording` is what the demo's subscribers collect (statuses, states, tubes, simulator
facts) and :class:`PushTimeline` the push's timeline; once the run is over,
:func:`build_report` makes the JSON report (schema :data:`REPORT_SCHEMA`), :func:`write_figures`
the three PNG figures (each with a legend, axis units and a caption; :func:`path_figure`,
:func:`distance_figure`, :func:`joints_figure`) and ``tube.json``, the tube the executor
followed, and :func:`summary_lines` the summary printed on stdout.

A status's ``last_error`` is either a normal state (the executor waiting for its tube or its
first state at start-up, an operator's pause: :data:`EXPECTED_NOTES`), which the report lists
under ``startup`` and the summary as "normal states, not errors", or an error, listed under
``errors`` with alike ones (differing only in their numbers) counted together.
"""

from __future__ import annotations

import collections
import math
import re
import threading
import time
from collections.abc import Iterable, Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any, Final

import numpy as np
import zenoh

from pft import codec
from pft.demo_settings import DemoSettings
from pft.errors import PftError
from pft.launcher import SHUTDOWN_LIMIT, Stopped

if TYPE_CHECKING:
    from matplotlib.figure import Figure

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
        "startup": [
            {"note": e, "ticks": n}
            for e, n in collections.Counter(
                m.status.last_error
                for m in statuses
                if m.status.last_error and expected_note(m.status.last_error)
            ).most_common()
        ],
        "errors": _grouped_errors(
            m.status.last_error
            for m in statuses
            if m.status.last_error and not expected_note(m.status.last_error)
        ),
        "box_state": box_state,
        "sim": sim_facts,
        "processes": [
            {"role": role, "exit_code": s.code, "stop_time_s": _finite(s.seconds)}
            for role, s in stopped.items()
        ],
    }


EXPECTED_NOTES: Final = ("waiting for a tube", "waiting for the robot's state", "paused by an")
"""How the ``last_error`` of a normal state begins: the executor's start-up (before the tube and
the first state arrive) and an operator's pause. The report lists them under ``startup``, not
under ``errors``."""


def expected_note(text: str) -> bool:
    """Whether a status's ``last_error`` is a normal state (:data:`EXPECTED_NOTES`), no error."""
    return text.startswith(EXPECTED_NOTES)


def _grouped_errors(errors: Iterable[str], top: int = 5) -> list[dict[str, Any]]:
    """The ``top`` commonest errors, alike ones (differing only in numbers) counted together.

    Each is ``{"error": the first seen, "ticks": how many, "alike": how many distinct texts}``.
    """
    counts: collections.Counter[str] = collections.Counter()
    first: dict[str, str] = {}
    texts: dict[str, set[str]] = collections.defaultdict(set)
    for text in errors:
        shape = re.sub(r"\d+(?:\.\d+)?", "#", text)
        counts[shape] += 1
        first.setdefault(shape, text)
        texts[shape].add(text)
    return [
        {"error": first[k], "ticks": n, "alike": len(texts[k])} for k, n in counts.most_common(top)
    ]


def _stats(values: np.ndarray) -> dict[str, float | int | None]:
    if values.size == 0:
        return {"median": None, "p99": None, "max": None, "n": 0}
    return {
        "median": float(np.median(values)),
        "p99": float(np.percentile(values, 99)),
        "max": float(np.max(values)),
        "n": int(values.size),
    }


TUBE_FILE: Final = "tube.json"
"""The last tube the demo saw on ``pft/<robot>/tube`` (its payload as put), in the output folder."""

PUSH_COLOR: Final = "0.45"
"""The colour of the push's band in the figures over time."""

MODE_COLORS: Final[dict[str, str]] = {
    "idle": "0.85",
    "approach": "0.6",
    "tracking": "tab:green",
    "recovering": "tab:orange",
    "done": "tab:blue",
    "decelerating": "tab:red",
    "unreachable": "black",
}
"""The colour of each executor mode in the strip under ``mahalanobis.png``."""


@dataclass
class RunData:
    """What the figures draw, decoded once from a :class:`Recording` (:func:`decode_run`).

    Attributes:
        stamps: state stamps, simulated time [s], shape (n,).
        tool: tool positions at those states, shape (n, 3) [m].
        joints: joint positions, shape (n, n_joints) [rad or m].
        statuses: the decoded statuses, in arrival order.
        tube: the last tube received, or None.
        events: start, grasp, release, end, push -> tool position (3,) [m].
        times: grasp, release, push -> simulated time [s].
    """

    stamps: np.ndarray
    tool: np.ndarray
    joints: np.ndarray
    statuses: list[Any]
    tube: Any
    events: dict[str, np.ndarray]
    times: dict[str, float]


def decode_run(robot: Any, record: Recording, push: PushTimeline) -> RunData:
    """Decode the states (tool positions by forward kinematics), statuses and tube of a run.

    The grasp and the release are when the executor's gripper command (on its status) first
    closes and then opens again; the push is when :class:`PushTimeline` says it began.
    """
    from robot_models.kinematics import Kinematics

    kin = Kinematics(robot)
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
    statuses = []
    for _, raw in record.statuses:
        try:
            statuses.append(codec.decode_status(raw).status)
        except codec.CodecError:
            continue
    tube = None
    if record.tubes:
        from learner.io.tube_file import tube_from_json

        tube = tube_from_json(record.tubes[-1], "pft tube")
    times: dict[str, float] = {}
    closed = False
    for s in statuses:  # the executor's gripper command: closes at the grasp, opens at release
        if s.gripper_closed and not closed and "grasp" not in times:
            times["grasp"] = s.stamp
        if closed and not s.gripper_closed and "grasp" in times:
            times["release"] = s.stamp
        closed = s.gripper_closed
    if push.started is not None:
        times["push"] = push.started
    t = np.asarray(stamps, dtype=float)
    path = np.asarray(tool, dtype=float).reshape(-1, 3)
    events: dict[str, np.ndarray] = {}
    if path.size:
        events["start"] = path[0]
        for name in ("grasp", "release"):
            if name in times:
                events[name] = _at(t, path, times[name])
        events["end"] = path[-1]
        if "push" in times:
            events["push"] = _at(t, path, times["push"])
    return RunData(
        stamps=t,
        tool=path,
        joints=np.asarray(joints, dtype=float).reshape(-1, robot.n_joints),
        statuses=statuses,
        tube=tube,
        events=events,
        times=times,
    )


def _at(stamps: np.ndarray, path: np.ndarray, when: float) -> np.ndarray:
    """The path's point at the first stamp at or after ``when`` (the last if none)."""
    k = min(int(np.searchsorted(stamps, when)), len(path) - 1)
    return np.asarray(path[k])


def write_figures(
    settings: DemoSettings, record: Recording, push: PushTimeline, report: dict[str, Any]
) -> None:
    """Write the figures of :data:`FIGURES` and the tube :data:`TUBE_FILE` to ``settings.out``.

    ``tube_path.png``: the tube and the executed tool path, in 3D and from above, with the
    start, grasp, release, end and push marked and the box and the platform drawn;
    ``mahalanobis.png``: the tool's distance to the tube over time, the push, grasp and release
    marked, and the executor's mode in a strip under it; ``joints.png``: the joint positions
    against their limits, one panel per limb. Each has a legend, axis units and a caption.
    ``tube.json``: the last tube received, as put on the bus (``pft show-tube`` draws it, ``pft
    send tube`` sends it again); removed when no tube came.
    """
    import matplotlib

    matplotlib.use("Agg")

    import robot_models

    out = Path(settings.out)
    robot = robot_models.load(settings.robot)
    run = decode_run(robot, record, push)
    tube_file = out / TUBE_FILE
    if record.tubes:
        from learner.io.atomic import atomic_write

        atomic_write(tube_file, record.tubes[-1])
    else:
        tube_file.unlink(missing_ok=True)
    _save(path_figure(settings, robot, run, report), out / "tube_path.png")
    _save(distance_figure(run, push, report), out / "mahalanobis.png")
    _save(joints_figure(robot, run, push), out / "joints.png")


def _save(fig: Figure, path: Path) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=100)
    plt.close(fig)


def _scene(settings: DemoSettings) -> Any:
    """The box-to-platform scene of the robot (sizes), or None when it has none."""
    from pft.sim import box_task

    try:
        return box_task.scene_for(settings.robot)
    except PftError:
        return None


def path_figure(settings: DemoSettings, robot: Any, run: RunData, report: dict[str, Any]) -> Figure:
    """``tube_path.png``: the tube above the executed path, events, box and platform.

    Two panels, the 3-D view and the top view; the tube's mean (black, dashed) is drawn over
    the path (red). The box and the platform are drawn to the scale of the robot's
    box-to-platform scene (:func:`pft.sim.box_task.scene_for`): the platform from the task
    surface up to its top (the environment's ``platform`` point), the box where it stood (its
    top at the environment's ``box`` point, the grasp point) and where the simulator left it.
    """
    import matplotlib.pyplot as plt

    from pft import figures

    fig = plt.figure(figsize=(15, 7.0))
    grid = fig.add_gridspec(1, 2, width_ratios=(1.3, 1.0))
    ax3 = fig.add_subplot(grid[0, 0], projection="3d", computed_zorder=False)
    ax2 = fig.add_subplot(grid[0, 1])
    every = [run.tool]
    radius = float(report["containment"]["boundary"])
    env: dict[str, np.ndarray] = {}
    if run.tube is not None:
        mean, cov = np.asarray(run.tube.mean), np.asarray(run.tube.covariance)
        figures.draw_tube_3d(ax3, mean, cov, radius=radius)
        figures.draw_tube_2d(
            ax2, mean[:, :2], cov[:, :2, :2], radius=radius,
            boundary_label="tube boundary, 95 % (shadow)",
        )  # fmt: skip
        every.append(mean)
        env = {k: np.asarray(v, dtype=float) for k, v in run.tube.environment.positions.items()}
    if run.tool.size:
        ax3.plot(*run.tool.T, color="tab:red", lw=1.3, zorder=4)
        ax2.plot(*run.tool[:, :2].T, color="tab:red", lw=1.3, zorder=4, label="executed tool path")
    scene = _scene(settings)
    final_box = (report.get("sim") or {}).get("box_position")
    drawn = _draw_box_and_platform(ax3, ax2, env, scene, final_box, every)
    for name, p in env.items():
        if name not in drawn:
            ax3.scatter(*p, s=40, marker="D", color="0.2", zorder=9)
            ax3.text(*p, f"  {name}", fontsize=8)
            ax2.scatter(p[0], p[1], s=40, marker="D", color="0.2", zorder=9, label=name)
    for p in env.values():
        every.append(p[None])
    if final_box is not None:
        every.append(np.asarray(final_box, dtype=float)[None])
    figures.draw_markers(ax3, run.events, True)
    figures.draw_markers(ax2, run.events, False)
    figures.set_equal_3d(ax3, np.vstack([e.reshape(-1, 3) for e in every]))
    for ax in (ax3, ax2):
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
    ax3.set_zlabel("z [m]")
    ax3.set_title("3-D view", fontsize=10)
    ax2.set_title("top view (x, y)", fontsize=10)
    ax2.set_aspect("equal", adjustable="datalim")
    ax2.autoscale_view()
    ax2.grid(True, lw=0.3, alpha=0.5)
    ax2.legend(loc="upper left", bbox_to_anchor=(1.02, 1.0), fontsize=8)
    fig.suptitle(
        f"pft demo, robot {robot.name}: the tube and the tool's executed path", fontsize=11
    )
    box_text = (
        "the box where it stood (brown) and where the run left it (brown, dashed), the platform "
        "(grey; the box is released with the tool at the platform's top plus the box's height)"
        if drawn
        else "the points of the scene (diamonds)"
    )
    caption = (
        "World frame [m], z up; left the 3-D view, right the view from above (its legend holds "
        "for both). Black dashed: the mean of the tube the executor followed, drawn over the "
        "tool's executed path (red). Blue: the tube's boundary, Mahalanobis distance "
        f"sqrt(chi2_3(0.95)) = {radius:.2f} (3-D: principal sections of the ellipsoids; top "
        "view: their shadows). Markers: where the tool was at the start, at the grasp and the "
        "release (the executor's gripper command closing and opening), at the end, and when "
        f"the push began; {box_text}."
    )
    bottom = figures.add_caption(fig, caption)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 0.97))
    return fig


def _draw_box_and_platform(
    ax3: Any,
    ax2: Any,
    env: dict[str, np.ndarray],
    scene: Any,
    final_box: Any,
    corners: list[np.ndarray],
) -> set[str]:
    """Draw the box (at the start and the end) and the platform to scale; the names drawn.

    Their corners are appended to ``corners`` (for the axes' limits).

    ``env["box"]`` is the box's grasp point (its top centre) and ``env["platform"]`` the
    platform's top centre (:mod:`pft.sim.box_task`); the simulator's ``box_position`` is the box's
    top centre where the run left it.
    """
    from pft import figures

    if scene is None or "box" not in env or "platform" not in env:
        return set()
    p = env["platform"]
    figures.draw_cuboid_3d(
        ax3, p, scene.platform_half_size, scene.platform_height, color="0.45", label=None
    )
    figures.draw_square_2d(ax2, p, scene.platform_half_size, color="0.45", label="platform")
    b = env["box"]
    figures.draw_cuboid_3d(ax3, b, scene.box_half_size, scene.box_height, color="tab:brown",
                           label=None)  # fmt: skip
    figures.draw_square_2d(ax2, b, scene.box_half_size, color="tab:brown", label="box at the start")
    if final_box is not None:
        f = np.asarray(final_box, dtype=float)
        figures.draw_cuboid_3d(ax3, f, scene.box_half_size, scene.box_height, color="tab:brown",
                               label=None, alpha=0.08, ls="--")  # fmt: skip
        figures.draw_square_2d(ax2, f, scene.box_half_size, color="tab:brown", ls="--",
                               label="box at the end")  # fmt: skip
    for name, q in (("box", b), ("platform", p)):
        ax3.text(*q, f"  {name}", fontsize=8, zorder=11)
    corners.extend(
        figures.cuboid_corners(q, half, height)
        for q, half, height in (
            (p, scene.platform_half_size, scene.platform_height),
            (b, scene.box_half_size, scene.box_height),
        )
    )
    return {"box", "platform"}


def distance_figure(run: RunData, push: PushTimeline, report: dict[str, Any]) -> Figure:
    """``mahalanobis.png``: the distance to the tube over time and the mode under it."""
    import matplotlib.pyplot as plt
    from matplotlib.patches import Patch

    from pft import figures

    fig, (ax, strip) = plt.subplots(
        2, 1, figsize=(10, 5.2), sharex=True, gridspec_kw={"height_ratios": (1.0, 0.09)}
    )
    statuses = run.statuses
    ts = [s.stamp for s in statuses if math.isfinite(s.mahalanobis)]
    ds = [s.mahalanobis for s in statuses if math.isfinite(s.mahalanobis)]
    boundary = float(report["containment"]["boundary"])
    ax.plot(ts, ds, color="tab:red", lw=1.0, label="tool's Mahalanobis distance to the tube")
    ax.axhline(boundary, color="tab:blue", ls="--", label=f"tube boundary {boundary:.2f}")
    if push.started is not None:
        end = push.ended if push.ended is not None else push.started
        ax.axvspan(push.started, max(end, push.started + 0.05), color=PUSH_COLOR, alpha=0.35,
                   label="push")  # fmt: skip
    if push.back_inside is not None:
        ax.axvline(push.back_inside, color="tab:green", ls=":", label="back inside")
    for name in ("grasp", "release"):
        if name in run.times:
            ax.axvline(run.times[name], color=figures.MARKERS[name]["color"], lw=1.0,
                       label=name)  # fmt: skip
    ax.set_ylabel("Mahalanobis distance [-]")
    ax.set_title("The tool's distance to the tube at the tube's clock")
    ax.legend(fontsize=8, loc="upper right")
    ax.grid(True, lw=0.3, alpha=0.5)
    seen: dict[str, None] = {}
    stamps = [s.stamp for s in statuses]
    step = float(np.median(np.diff(stamps))) if len(stamps) > 1 else 0.02
    k = 0
    while k < len(statuses):  # one band per run of a mode, to the next run's first status
        j = k
        while j + 1 < len(statuses) and statuses[j + 1].mode == statuses[k].mode:
            j += 1
        mode = statuses[k].mode
        end = stamps[j + 1] if j + 1 < len(statuses) else stamps[j] + step
        strip.axvspan(stamps[k], end, color=MODE_COLORS.get(mode, "white"), lw=0)
        seen[mode] = None
        k = j + 1
    strip.set_yticks([])
    strip.set_ylabel("mode", rotation=0, ha="right", va="center", fontsize=8)
    strip.set_xlabel("time [s] (simulated)")
    caption = (
        "Red: the tool's Mahalanobis distance to the tube at the tube's clock [-] over simulated "
        f"time [s]; blue dashed: the tube's boundary sqrt(chi2_3(0.95)) = {boundary:.2f}, above "
        "which the tool is outside the tube and the clock waits. Grey band: the push; green "
        "dotted: the tool back inside; vertical lines: grasp and release. The strip under it: "
        "the executor's mode at each status (idle before the tube and the state arrive)."
    )
    bottom = figures.add_caption(fig, caption)
    fig.legend(
        handles=[Patch(color=MODE_COLORS.get(m, "white"), label=m) for m in seen],
        fontsize=7, ncol=len(seen) or 1, loc="lower center", bbox_to_anchor=(0.5, bottom),
        frameon=False, title="mode", title_fontsize=7,
    )  # fmt: skip
    fig.tight_layout(rect=(0.0, bottom + 0.09, 1.0, 1.0))
    return fig


def joints_figure(robot: Any, run: RunData, push: PushTimeline) -> Figure:
    """``joints.png``: every joint against its limits, one panel per limb of six joints."""
    import matplotlib.pyplot as plt

    from pft import figures

    lim = robot.limits
    q_min, q_max = np.asarray(lim.q_min), np.asarray(lim.q_max)
    n = robot.n_joints
    per = 6 if n % 6 == 0 else n
    panels = n // per
    cols = 3 if panels >= 3 else panels
    rows = math.ceil(panels / cols)
    fig, axes = plt.subplots(rows, cols, figsize=(4.4 * cols, 2.9 * rows + 0.9), squeeze=False)
    q_arr = run.joints
    for panel in range(panels):
        ax = axes[panel // cols][panel % cols]
        for j in range(panel * per, (panel + 1) * per):
            span = q_max[j] - q_min[j]
            if q_arr.size:
                ax.plot(run.stamps, (q_arr[:, j] - q_min[j]) / span, lw=0.9, label=lim.names[j])
        ax.axhline(0.0, color="black", lw=0.8)
        ax.axhline(1.0, color="black", lw=0.8)
        if push.started is not None:
            end = push.ended if push.ended is not None else push.started
            ax.axvspan(push.started, max(end, push.started + 0.05), color=PUSH_COLOR, alpha=0.35)
        ax.set_ylim(-0.05, 1.05)
        ax.set_title(f"joints {panel * per + 1}-{(panel + 1) * per}", fontsize=9)
        ax.set_ylabel("position in its range [-]", fontsize=7)
        ax.set_xlabel("time [s] (simulated)", fontsize=7)
        ax.legend(fontsize=6, loc="best")
    for panel in range(panels, rows * cols):
        axes[panel // cols][panel % cols].axis("off")
    fig.suptitle(f"pft demo, robot {robot.name}: joint positions against their limits")
    caption = (
        "Each joint's position over simulated time [s], scaled to its range: 0 is its lower and "
        "1 its upper position limit (black lines), (q - q_min) / (q_max - q_min). "
        + (f"One panel per {per} joints (a limb). " if panels > 1 else "")
        + "Grey band: the push. A curve on a black line is a joint at its limit."
    )
    bottom = figures.add_caption(fig, caption)
    fig.tight_layout(rect=(0.0, bottom, 1.0, 0.96))
    return fig


def _ticks(n: int) -> str:
    return f"{n} tick" if n == 1 else f"{n} ticks"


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
    startup = list(report.get("startup", []))
    errors = []
    for e in report["errors"]:  # a report of an older version lists the start-up as errors
        if expected_note(e["error"]):
            startup.append({"note": e["error"], "ticks": e["ticks"]})
        else:
            errors.append(e)
    if startup:
        lines.append(
            "normal states, not errors: "
            + ", ".join(f"{s['note']} ({_ticks(s['ticks'])})" for s in startup)
        )
    for e in errors[:3]:
        alike = int(e.get("alike", 1))
        more = f" (and {alike - 1} more like it)" if alike > 1 else ""
        lines.append(f"status error ({_ticks(e['ticks'])}): {e['error']}{more}")
    for p in report["processes"]:
        lines.append(
            f"process {p['role']}: exit {p['exit_code']}, stopped in {num(p['stop_time_s'])} s"
        )
    return lines
