"""``pft demo``: the whole system on the ATHLETE box-to-platform task, with one push.

What runs (:func:`run_demo`):

1. The scene and the demonstrations: five scripted demonstrations of the task
   (:func:`pft.sim.box_task.write_set`) and a new scene within reach
   (:func:`pft.sim.box_task.random_environment`), written to ``OUT/demos/`` and
   ``OUT/environment.json``.
2. An embedded Zenoh on loopback: this process opens a session in router mode listening on
   ``tcp/127.0.0.1:<free port>``; nothing to install or start by hand.
3. Three processes, each a client of that router: ``pft learner`` (learns, publishes the
   tube), ``pft sim`` (the simulated ATHLETE with the box and the platform of the scene, in
   lockstep with the controller at up to ``time_scale`` times real time), and
   ``pft executor`` (the MPC daemon). Their logs go to ``OUT/logs/``.
4. The push: once the executor is tracking and the tube's clock passed ``push_at``, this
   process shoves the tool limb (joint impulses on its hip and knee pitch,
   ``pft/<robot>/disturb``, one every ``push_slice`` seconds) until the executor reports the
   tool at Mahalanobis distance ``push_target`` or ``max_push_time`` passed; then it measures
   the time until the tool is back inside the tube (within ``recover_within``).
5. The end: the executor reports ``done`` with the gripper open (or the time-out passes).
   Every process gets SIGTERM and must exit within 2 s.
6. The report: ``OUT/report.json`` (schema ``pft.demo/1``) and the figures
   ``OUT/tube_path.png`` (tube and executed tool path in 3D), ``OUT/mahalanobis.png``
   (distance over time, the push marked) and ``OUT/joints.png`` (joint positions against
   their limits); a summary on stdout.

The demo succeeds (exit 0) when the tube was completed, the push was recovered, no joint
left its limits, the box ended on the platform, and every process stopped cleanly.

With ``external=True`` the demo starts nothing: it joins an existing bus (``options``), watches
the processes someone else started, pushes, reports, and leaves them running; this is how the
test across network namespaces drives three hosts.
"""

from __future__ import annotations

import collections
import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import IO, Any, Final

import numpy as np
import zenoh

from pft import bus, codec
from pft.errors import PftError
from pft.sim import disturbance

REPORT_SCHEMA: Final = "pft.demo/1"
ROLES: Final = ("learner", "robot", "executor")
SHUTDOWN_LIMIT: Final = 2.0
"""Every process must exit within this after SIGTERM [s]."""


class DemoError(PftError):
    """The demo could not run (a process did not start, the bus did not come up, ...)."""


@dataclass(frozen=True)
class DemoSettings:
    """What the demo runs.

    Attributes:
        out: output folder (created; the previous report and figures are replaced).
        robot: robot name ("athlete").
        seed: seed of the demonstrations and of the scene.
        n_demos: number of demonstrations (5 to 30).
        time_scale: the simulation runs at most this many times faster than real time.
        dt: control period [s] of simulated time.
        push_at: tube progress in [0, 1] after which the push starts.
        push_target: Mahalanobis distance the push drives the tool to (the tube's boundary is
            at sqrt(chi2_3(0.95)) = 2.80).
        push_speed: joint speed of the push, as a fraction of the pushed joints' velocity
            limits (see :func:`_shove`).
        push_slice: duration of one push message [s].
        max_push_time: longest the push lasts [s] of simulated time.
        recover_within: the push counts as recovered when the tool is back inside the tube
            within this long after the push ended [s] of simulated time.
        timeout: wall-clock limit of the run, start-up included [s].
        startup_timeout: wall-clock limit for every process to declare its liveliness [s].
        progress: show a progress bar on stderr.
        external: start nothing; join the bus of ``run_demo``'s options instead.
    """

    out: Path = Path("demo_out")
    robot: str = "athlete"
    seed: int = 3
    n_demos: int = 5
    time_scale: float = 2.5
    dt: float = 0.02
    push_at: float = 0.4
    push_target: float = 4.0
    push_speed: float = 1.0
    push_slice: float = 0.1
    max_push_time: float = 2.0
    recover_within: float = 5.0
    timeout: float = 58.0
    startup_timeout: float = 25.0
    progress: bool = True
    external: bool = False

    def __post_init__(self) -> None:
        if not 0.0 <= self.push_at <= 1.0:
            raise DemoError(f"push_at must be in [0, 1], got {self.push_at}")
        for name in (
            "time_scale",
            "dt",
            "push_target",
            "push_speed",
            "push_slice",
            "max_push_time",
            "recover_within",
            "timeout",
            "startup_timeout",
        ):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise DemoError(f"{name} must be a positive number, got {value}")


@dataclass
class _Record:
    """What the demo's subscribers collected (callbacks only append)."""

    statuses: list[tuple[float, bytes]] = field(default_factory=list)
    states: list[tuple[float, bytes]] = field(default_factory=list)
    tubes: list[bytes] = field(default_factory=list)
    sim: list[bytes] = field(default_factory=list)
    lock: threading.Lock = field(default_factory=threading.Lock)

    def on_status(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.statuses.append((time.monotonic(), sample.payload.to_bytes()))

    def on_state(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.states.append((time.monotonic(), sample.payload.to_bytes()))

    def on_tube(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.tubes.append(sample.payload.to_bytes())

    def on_sim(self, sample: zenoh.Sample) -> None:
        with self.lock:
            self.sim.append(sample.payload.to_bytes())

    def newest_status(self) -> bytes | None:
        with self.lock:
            return self.statuses[-1][1] if self.statuses else None


@dataclass
class _Push:
    """The push's timeline, in simulated time [s] (status stamps)."""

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
        if self.ended is None:
            return None
        if not self.left_tube:
            return 0.0
        if self.back_inside is None:
            return None
        return self.back_inside - self.ended


@dataclass
class _Process:
    role: str
    popen: subprocess.Popen[bytes]
    log: IO[bytes]
    exit_code: int | None = None
    stop_time: float | None = None


def _python_command(*args: str) -> list[str]:
    return [sys.executable, "-m", "pft", *args]


def _bus_args(endpoint: str, robot: str) -> list[str]:
    return [
        "--mode",
        "client",
        "--connect",
        endpoint,
        "--no-multicast",
        "--connect-timeout",
        "15",
        "--robot",
        robot,
    ]


def _launch(role: str, argv: Sequence[str], logs: Path) -> _Process:
    logs.mkdir(parents=True, exist_ok=True)
    log = open(logs / f"{role}.log", "wb")
    env = dict(os.environ)
    env.setdefault("PYTHONUNBUFFERED", "1")
    popen = subprocess.Popen(
        list(argv), stdout=log, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL, env=env
    )
    return _Process(role, popen, log)


def _stop(processes: Sequence[_Process]) -> None:
    """SIGTERM every process, measure how long each takes to exit, kill what is left."""
    t0 = time.monotonic()
    for p in processes:
        if p.popen.poll() is None:
            p.popen.send_signal(signal.SIGTERM)
    for p in processes:
        remaining = max(0.0, t0 + SHUTDOWN_LIMIT + 3.0 - time.monotonic())
        try:
            p.exit_code = p.popen.wait(timeout=remaining)
            p.stop_time = time.monotonic() - t0
        except subprocess.TimeoutExpired:
            p.popen.kill()
            p.exit_code = p.popen.wait()
            p.stop_time = math.inf
        p.log.close()


class _Progress:
    """A tqdm bar of the tube clock, or nothing."""

    def __init__(self, enabled: bool) -> None:
        self.bar: Any = None
        if enabled:
            from tqdm import tqdm

            self.bar = tqdm(total=100, unit="%", file=sys.stderr, desc="starting")
        self.last = 0

    def show(self, percent: float, text: str) -> None:
        if self.bar is None:
            return
        value = int(max(0.0, min(100.0, percent)))
        if value > self.last:
            self.bar.update(value - self.last)
            self.last = value
        self.bar.set_description_str(text, refresh=False)
        self.bar.refresh()

    def close(self) -> None:
        if self.bar is not None:
            self.bar.close()


def run_demo(settings: DemoSettings, options: bus.BusOptions | None = None) -> dict[str, Any]:
    """Run the demo and write its report and figures to ``settings.out``.

    Args:
        settings: what to run.
        options: with ``settings.external``, how to join the existing bus; otherwise ignored
            (the demo makes its own router on loopback).

    Returns:
        The report (also written to ``OUT/report.json``); ``report["success"]`` says whether
        the task succeeded.

    Raises:
        DemoError: the system could not be brought up.
    """
    from learner.io.environment_file import write_environment
    from pft.sim import box_task

    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("report.json", "tube_path.png", "mahalanobis.png", "joints.png"):
        (out / stale).unlink(missing_ok=True)
    wall0 = time.monotonic()
    keys = bus.Keys(settings.robot)
    processes: list[_Process] = []
    if settings.external:
        if options is None:
            raise DemoError("an external demo needs the bus options of the running system")
        session_options = options
    else:
        port = bus.free_tcp_port()
        endpoint = f"tcp/127.0.0.1:{port}"
        session_options = bus.loopback(port, mode="router", listen=True)
        box_task.write_set(out / "demos", settings.n_demos, settings.seed, settings.robot)
        env = box_task.random_environment(
            np.random.default_rng([settings.seed, 17]), settings.robot
        )
        env_path = out / "environment.json"
        write_environment(env_path, env)
    record = _Record()
    progress = _Progress(settings.progress)
    push = _Push()
    finished = False
    timed_out = False
    try:
        with bus.open_session(session_options) as session:
            subs = [
                session.declare_subscriber(keys.status, record.on_status),
                session.declare_subscriber(keys.state, record.on_state),
                session.declare_subscriber(keys.tube, record.on_tube),
                session.declare_subscriber(keys.sim, record.on_sim),
            ]
            token = session.liveliness().declare_token(keys.alive("demo"))
            if settings.external:
                print("demo: watching", flush=True)
            else:
                common = _bus_args(endpoint, settings.robot)
                processes.append(
                    _launch(
                        "learner",
                        _python_command(
                            "learner",
                            "--demos",
                            str(out / "demos"),
                            "--environment",
                            str(env_path),
                            "--no-progress",
                            *common,
                        ),
                        out / "logs",
                    )
                )
                processes.append(
                    _launch(
                        "robot",
                        _python_command(
                            "sim",
                            "--environment",
                            str(env_path),
                            "--dt",
                            str(settings.dt),
                            "--time-scale",
                            str(settings.time_scale),
                            "--lockstep",
                            *common,
                        ),
                        out / "logs",
                    )
                )
                processes.append(
                    _launch(
                        "executor",
                        _python_command("executor", "--dt", str(settings.dt), *common),
                        out / "logs",
                    )
                )
            try:
                progress.show(0, "waiting for learner, robot, executor")
                missing = _wait_alive(session, settings, processes, wall0)
                if missing:
                    raise DemoError(
                        f"no liveliness from {', '.join(sorted(missing))} within "
                        f"{settings.startup_timeout:.0f} s; see {out / 'logs'}"
                    )
                finished, timed_out = _watch(session, keys, settings, record, push, progress, wall0)
                sim_facts = _sim_facts(session, keys, record)
            finally:
                token.undeclare()
                for sub in subs:
                    sub.undeclare()
                if not settings.external:
                    _stop(processes)
    finally:
        progress.close()
        for p in processes:
            if p.popen.poll() is None:
                p.popen.kill()
                p.popen.wait()
            if not p.log.closed:
                p.log.close()
    wall = time.monotonic() - wall0
    report = _report(settings, record, push, sim_facts, processes, finished, timed_out, wall)
    _figures(settings, record, push, report)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return report


def _wait_alive(
    session: zenoh.Session, settings: DemoSettings, processes: Sequence[_Process], wall0: float
) -> set[str]:
    deadline = wall0 + settings.startup_timeout
    missing = set(ROLES)
    while time.monotonic() < deadline:
        missing = set(ROLES) - bus.alive_roles(session, settings.robot, timeout=0.5)
        if not missing:
            return missing
        dead = [p.role for p in processes if p.popen.poll() is not None]
        if dead:
            raise DemoError(f"{', '.join(dead)} exited at start; see {settings.out / 'logs'}")
        time.sleep(0.2)
    return missing


def _watch(
    session: zenoh.Session,
    keys: bus.Keys,
    settings: DemoSettings,
    record: _Record,
    push: _Push,
    progress: _Progress,
    wall0: float,
) -> tuple[bool, bool]:
    """Follow the status, push once, until done (True, False) or the time-out (False, True)."""
    publisher = session.declare_publisher(keys.disturb)
    shove = _shove(settings)
    seen: bytes | None = None
    try:
        while time.monotonic() - wall0 < settings.timeout:
            raw = record.newest_status()
            if raw is None or raw is seen:
                time.sleep(0.005)
                continue
            seen = raw
            try:
                message = codec.decode_status(raw)
            except codec.CodecError:
                continue
            s = message.status
            d = s.mahalanobis
            phase = "pushing" if push.started is not None and push.ended is None else s.mode
            progress.show(100.0 * s.progress, f"{phase:>12} d={d:5.2f}")
            if push.started is None:
                if s.mode == "tracking" and s.progress >= settings.push_at:
                    push.started = push.next_slice = s.stamp
            if push.started is not None and push.ended is None:
                if math.isfinite(d):
                    push.peak = max(push.peak, d)
                push.left_tube = push.left_tube or not s.inside
                if (math.isfinite(d) and d >= settings.push_target) or (
                    s.stamp - push.started >= settings.max_push_time
                ):
                    push.ended = s.stamp
                elif s.stamp >= push.next_slice - 1e-9:
                    push.message = push.message or disturbance.to_dict(shove)
                    publisher.put(disturbance.encode(shove))
                    push.slices += 1
                    push.next_slice = s.stamp + settings.push_slice
            elif push.ended is not None and push.back_inside is None and not push.closed:
                # the push's own aftermath only: the recovery window after its end
                if s.stamp - push.ended > settings.recover_within:
                    push.closed = True
                else:
                    if math.isfinite(d):
                        push.peak = max(push.peak, d)
                    push.left_tube = push.left_tube or not s.inside
                    if push.left_tube and s.inside:
                        push.back_inside = s.stamp
            if s.mode == "done" and not s.gripper_closed and push.ended is not None:
                progress.show(100.0, "done")
                return True, False
    finally:
        publisher.undeclare()
    return False, True


def _shove(settings: DemoSettings) -> disturbance.JointImpulse:
    """The push: a velocity impulse on the tool limb's hip pitch and knee pitch.

    Each slice sets both joints moving at ``push_speed`` times their velocity limits, in one
    direction drawn from the seed (up or down), as a hand shoving the arm would; the servos
    then pull back at their acceleration limits while the executor steers the tool home.
    """
    import robot_models

    robot = robot_models.load(settings.robot)
    names = list(robot.limits.names)
    picks = robot.chain_joints(robot.tool_frame)[1:3]  # the actuated joints, base to tool
    sign = 1.0 if np.random.default_rng([settings.seed, 23]).random() < 0.5 else -1.0
    v_max = np.asarray(robot.limits.v_max)
    return disturbance.JointImpulse(
        joints=tuple(names[i] for i in picks),
        delta_v=tuple(float(sign * settings.push_speed * v_max[i]) for i in picks),
    )


def _sim_facts(session: zenoh.Session, keys: bus.Keys, record: _Record) -> dict[str, Any] | None:
    for reply in session.get(keys.sim, timeout=2.0):
        if reply.ok is not None:
            try:
                facts: dict[str, Any] = json.loads(reply.ok.payload.to_bytes())
            except json.JSONDecodeError:
                continue
            return facts
    with record.lock:
        last = record.sim[-1] if record.sim else None
    return None if last is None else dict(json.loads(last))


def _finite(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def _report(
    settings: DemoSettings,
    record: _Record,
    push: _Push,
    sim_facts: dict[str, Any] | None,
    processes: Sequence[_Process],
    finished: bool,
    timed_out: bool,
    wall: float,
) -> dict[str, Any]:
    """The JSON report: outcome, push, containment, limits, solve times, processes."""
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
    clean = all(p.exit_code == 0 and (p.stop_time or 0.0) <= SHUTDOWN_LIMIT for p in processes)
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
            {"role": p.role, "exit_code": p.exit_code, "stop_time_s": _finite(p.stop_time or 0.0)}
            for p in processes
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


def _figures(settings: DemoSettings, record: _Record, push: _Push, report: dict[str, Any]) -> None:
    """Write the three PNG figures (Agg backend)."""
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
