"""``pft demo``: the whole system on the box-to-platform task, with one push.

The robot is ATHLETE unless ``robot`` (``pft demo --robot NAME_OR_FILE``) names another
shipped robot or a robot file; the processes get the same value, and the keys the demo watches
are those of the robot's name (``pft/<name>/...``).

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

The demo records everything it sees on the bus (states, commands, statuses, tubes, pushes,
environments, the simulator's facts, and at the end its report) to ``OUT/run.mcap`` unless
``record`` says otherwise (:mod:`pft.recording`, ``docs/recording.md``); ``pft replay
OUT/run.mcap`` draws the figures again from it. SIGTERM ends the demo as Ctrl-C does: the
processes are stopped and the recording is closed with its summary.

The demo succeeds (exit 0) when the tube was completed, the push was recovered, no joint
left its limits, the box ended on the platform, and every process stopped cleanly.

With ``external=True`` the demo starts nothing: it joins an existing bus (``options``), watches
the processes someone else started, pushes, reports, and leaves them running; this is how the
test across network namespaces drives three hosts. It runs until the task ends (``pft demo
--external`` has no time limit unless ``--timeout`` gives one: a system started by hand runs in
real time, and its box-to-platform task alone takes about a minute); a demo that joins after
the push's moment ends with the task, without a push.

With ``view_port`` the demo also starts the live web view (``pft view``) as a fourth process.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import sys
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, Final

import numpy as np
import zenoh

from pft import bus, codec
from pft.demo_report import (
    FIGURES,
    PushTimeline,
    Recording,
    build_report,
    write_figures,
)
from pft.demo_settings import DemoError, DemoSettings
from pft.launcher import KILL_AFTER, LoopbackSystem, Processes, Stopped
from pft.sim import disturbance

ROLES: Final = ("learner", "robot", "executor")
"""The processes the demo starts, in that order (their liveliness roles)."""
CONNECT_TIMEOUT: Final = 15.0
"""How long each process keeps trying to reach the demo's router at start [s]."""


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


RECORDING: Final = "run.mcap"
"""The demo's recording in its output folder, unless ``run_demo``'s ``record`` names another."""


def run_demo(
    settings: DemoSettings,
    options: bus.BusOptions | None = None,
    recording: Path | bool | None = True,
    view_port: int | None = None,
) -> dict[str, Any]:
    """Run the demo and write its report and figures to ``settings.out``.

    Args:
        settings: what to run.
        options: with ``settings.external``, how to join the existing bus; otherwise ignored
            (the demo makes its own router on loopback).
        recording: where to record the run: True for ``OUT/run.mcap`` (:data:`RECORDING`),
            a path, or False/None for no recording.
        view_port: start the live web view (``pft view``) with the system, serving on this
            port of 127.0.0.1 (0: any free one); None: no view. Not with ``settings.external``.

    Returns:
        The report (also written to ``OUT/report.json``); ``report["success"]`` says whether
        the task succeeded.

    Raises:
        DemoError: the system could not be brought up.
    """
    out = Path(settings.out)
    out.mkdir(parents=True, exist_ok=True)
    for stale in ("report.json", *FIGURES):
        (out / stale).unlink(missing_ok=True)
    wall0 = time.monotonic()
    keys = bus.Keys(_robot_name(settings.robot))
    external: bus.BusOptions | None = None
    if settings.external:
        if options is None:
            raise DemoError("an external demo needs the bus options of the running system")
        external = options
        if view_port is not None:
            raise DemoError(
                "--view starts the view with the demo's own system; with --external run "
                "`pft view` with the same Zenoh flags"
            )
    record = Recording()
    if recording is True:
        recording_path: Path | None = out / RECORDING
    else:
        recording_path = Path(recording) if recording else None
    progress = _Progress(settings.progress)
    push = PushTimeline()
    with _sigterm_interrupts():
        recorder = None if recording_path is None else _open_recording(recording_path, settings)
        try:
            return _run(
                settings, external, keys, record, push, progress, recorder, wall0, view_port
            )
        finally:
            if recorder is not None:
                recorder.close()


def _run(
    settings: DemoSettings,
    external: bus.BusOptions | None,
    keys: bus.Keys,
    record: Recording,
    push: PushTimeline,
    progress: _Progress,
    recorder: Any,
    wall0: float,
    view_port: int | None = None,
) -> dict[str, Any]:
    """:func:`run_demo` once its settings are checked and its recording is open."""
    from learner.io.environment_file import write_environment
    from pft.sim import box_task

    out = Path(settings.out)
    finished = False
    timed_out = False
    stopped: dict[str, Stopped] = {}
    try:
        with contextlib.ExitStack() as stack:
            if external is not None:
                session = stack.enter_context(bus.open_session(external))
                system = None
            else:
                box_task.write_set(out / "demos", settings.n_demos, settings.seed, settings.robot)
                env = box_task.random_environment(
                    np.random.default_rng([settings.seed, 17]), settings.robot
                )
                env_path = out / "environment.json"
                write_environment(env_path, env)
                system = stack.enter_context(LoopbackSystem(out / "logs", CONNECT_TIMEOUT))
                session = system.session
                endpoint = f"tcp/127.0.0.1:{system.port}"
                print(
                    f"demo: bus on {endpoint} (watch: pft status --follow --connect {endpoint})",
                    flush=True,
                )
            subs = _subscribe(session, keys, record, recorder)
            token = session.liveliness().declare_token(keys.alive("demo"))
            if system is None:
                print("demo: watching", flush=True)
            else:
                _start(system, settings, out / "demos", env_path)
                if view_port is not None:
                    _start_view(system, settings, view_port)
            try:
                progress.show(0, "waiting for learner, robot, executor")
                missing = _wait_alive(session, settings, keys.robot, system, wall0)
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
                if system is not None:
                    stopped = system.stop_all(KILL_AFTER)
    finally:
        progress.close()
    wall = time.monotonic() - wall0
    report = build_report(settings, record, push, sim_facts, stopped, finished, timed_out, wall)
    if recorder is not None:
        recorder.report(json.dumps(report).encode())
        summary = recorder.close()
        report["recording"] = {
            "path": str(summary.path),
            "messages": summary.messages,
            "dropped": summary.dropped,
            "closed": summary.closed,
        }
    write_figures(settings, record, push, report)
    (out / "report.json").write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
    return report


@contextlib.contextmanager
def _sigterm_interrupts() -> Iterator[None]:
    """Within the block SIGTERM raises KeyboardInterrupt (main thread only), as Ctrl-C does.

    So ``kill PID`` stops the demo's processes and closes its recording with its summary.
    """
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def interrupt(signum: int, frame: Any) -> None:
        raise KeyboardInterrupt

    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _open_recording(path: Path, settings: DemoSettings) -> Any:
    """The demo's :class:`pft.recording.topics.BusRecorder`."""
    import robot_models
    from pft.recording.topics import open_bus_recorder

    robot = robot_models.load(settings.robot)
    return open_bus_recorder(path, robot, "demo", _robot_arg(settings.robot), settings.dt)


def _subscribe(
    session: zenoh.Session, keys: bus.Keys, record: Recording, recorder: Any
) -> list[Any]:
    """The demo's subscribers: what the report needs, and, when recording, every topic."""
    from pft.recording.topics import tee

    def on(method: str) -> Any:
        return None if recorder is None else getattr(recorder, method)

    subs = [
        session.declare_subscriber(keys.status, tee(record.on_status, on("status"))),
        session.declare_subscriber(keys.state, tee(record.on_state, on("state"))),
        session.declare_subscriber(keys.tube, tee(record.on_tube, on("tube"))),
        session.declare_subscriber(keys.sim, tee(record.on_sim, on("sim"))),
    ]
    if recorder is not None:
        for key, method in (
            (keys.command, recorder.command),
            (keys.disturb, recorder.disturb),
            (keys.environment, recorder.environment),
        ):
            subs.append(session.declare_subscriber(key, tee(_ignore, method)))
    return subs


def _ignore(sample: zenoh.Sample) -> None:
    """A subscriber callback that only records (through :func:`pft.recording.topics.tee`)."""


def _robot_name(robot: str) -> str:
    """The name of ``robot`` (a shipped robot's name or a robot file): its keys' chunk.

    Raises:
        robot_models.RobotModelError: the robot file is wrong, or no robot has that name.
    """
    import robot_models

    return str(robot_models.load(robot).name)


def _robot_arg(robot: str) -> str:
    """``robot`` as the processes get it: a robot file as an absolute path."""
    return str(Path(robot).resolve()) if robot.endswith(".toml") else robot


def _start(system: LoopbackSystem, settings: DemoSettings, demos: Path, env_path: Path) -> None:
    """Start the learner, the simulated robot and the executor as clients of ``system``."""
    robot = ("--robot", _robot_arg(settings.robot))
    ros2 = [] if settings.ros2 is None else settings.ros2.argv()
    ros2_learner = [] if settings.ros2 is None else settings.ros2.argv(command=False)
    system.start(
        "learner",
        system.client(
            "learner", "--demos", str(demos), "--environment", str(env_path), "--no-progress",
            *robot, *ros2_learner,
        ),
    )  # fmt: skip
    system.start(
        "robot",
        system.client(
            "sim", "--environment", str(env_path), "--dt", str(settings.dt),
            "--time-scale", str(settings.time_scale), "--lockstep", *robot, *ros2,
        ),
    )  # fmt: skip
    system.start("executor", system.client("executor", "--dt", str(settings.dt), *robot, *ros2))


def _start_view(system: LoopbackSystem, settings: DemoSettings, port: int) -> None:
    """Start ``pft view`` as a client of ``system`` and print its address once it serves."""
    robot = ("--robot", _robot_arg(settings.robot))
    system.start("view", system.client("view", "--port", str(port), *robot))
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline and system.running("view"):
        for line in system.output("view").splitlines():
            if line.startswith("pft view: http"):
                print(f"view: {line.split()[2]}", flush=True)
                return
        time.sleep(0.1)
    print(f"view: not serving yet; see {settings.out / 'logs' / 'view.log'}", flush=True)


def _wait_alive(
    session: zenoh.Session,
    settings: DemoSettings,
    name: str,
    system: Processes | None,
    wall0: float,
) -> set[str]:
    """The roles of :data:`ROLES` with no liveliness token of robot ``name`` by the deadline."""
    deadline = wall0 + settings.startup_timeout
    missing = set(ROLES)
    while time.monotonic() < deadline:
        missing = set(ROLES) - bus.alive_roles(session, name, timeout=0.5)
        if not missing:
            return missing
        dead = [] if system is None else system.exited()
        if dead:
            raise DemoError(f"{', '.join(dead)} exited at start; see {settings.out / 'logs'}")
        time.sleep(0.2)
    return missing


def _watch(
    session: zenoh.Session,
    keys: bus.Keys,
    settings: DemoSettings,
    record: Recording,
    push: PushTimeline,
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
            # the task ended: done with the gripper open, unless a push is still going on (a
            # demo that joined a running system after push_at ends without one)
            if (
                s.mode == "done"
                and not s.gripper_closed
                and (push.ended is not None or push.started is None)
            ):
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


def _sim_facts(session: zenoh.Session, keys: bus.Keys, record: Recording) -> dict[str, Any] | None:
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
