"""The simulated robot as a process on the bus (``pft sim``).

``<robot>`` in the keys below is the robot's name (a robot file's ``name``, or the shipped
robot's), so two simulated robots of one model under two names share a bus without crosstalk.
The robot starts at ``configuration``, by default the robot file's ``default_configuration``.

Every period ``dt`` of wall time (scaled by ``time_scale``) the process:

1. takes the commands received on ``pft/<robot>/command`` since the last period (the
   subscriber callback only stores the bytes; decoding happens here, in the loop) and applies
   the newest one it trusts (below);
2. applies every push received on ``pft/<robot>/disturb`` since the last period, in order;
3. steps :class:`pft.sim.plant.Plant` by ``dt`` with the command, and publishes the measured
   state on ``pft/<robot>/state`` (binary ``pft.state/1``, :mod:`pft.codec`).

A robot's servo loop must not keep following a command whose sender died: when no new command
has been applied for ``command_timeout`` seconds the plant is commanded to hold the current
joint positions at zero velocity (a watchdog, reported on ``pft/<robot>/sim``). Before the first
command, the robot holds its initial configuration.

**Which commands it trusts.** A command (``pft.command/2``) carries the sender's sequence
number and epoch and the stamp of the state it answers. The robot applies it only when

- it is numbered (``seq`` > 0; an unnumbered one, e.g. ``pft.command/1``, is rejected);
- it answers a recent state: one at most ``max_command_age`` old in simulated time (default
  ``command_timeout``) and not one the robot has not published yet (a stamp ahead of its
  clock);
- it is newer than the last one applied: a higher ``seq`` of the same epoch, or a new epoch
  (a restarted executor) answering a recent state.

Anything else is not applied and does not feed the watchdog: a command that is not newer is
counted as *replayed* (seen before, or answering a state older than ``max_command_age``) or
*reordered* (never seen, overtaken by a newer one), one answering an old state as *stale*;
the counts, the last epoch and sequence number applied and the reason of the last refusal are
in the facts. So a replayed or reordered command never moves the robot, and a sender that only
replays is braked by the watchdog.

With ``lockstep`` the period is not waited out on the wall clock alone: after publishing a
state the process waits for the command answering it (same stamp), then steps, at most
``time_scale`` times faster than real time. The simulation then runs as fast as the
controller allows, never ahead of it (the demo uses this to finish in under a minute).

Once a second, and on request (a Zenoh query on the same key, answered after the next step),
the process puts its facts on ``pft/<robot>/sim``: JSON ``pft.sim/1`` with the simulated
time, the plant metrics (limit excesses, wheel drift, box state), the number of commands
applied and rejected, pushes applied, and watchdog trips. It declares the liveliness token
``pft/alive/<robot>/robot``. A rejected command or push is counted there; the log gets the
first of a burst in full and then at most one summary a second per key
(:class:`pft.bus.RejectionLog`).

**ROS 2** (``ros2`` settings, ``pft sim --ros2``): the process is also the ROS 2 node
``pft_sim``. Every state it puts on ``pft/<robot>/state`` it also publishes as
``sensor_msgs/msg/JointState`` on ``joint_states`` (and, on a floating base, as
``nav_msgs/msg/Odometry`` on ``odom``), and it takes its command from ROS 2 *instead of*
``pft/<robot>/command``: a ``trajectory_msgs/msg/JointTrajectory`` (its first point) or a
``std_msgs/msg/Float64MultiArray`` of positions or velocities on the command topic, and the
gripper from the ``std_msgs/msg/Bool`` on ``pft/gripper`` (:mod:`pft.ros2.topics`). A ROS 2
command that cannot be read (a joint missing, a wrong length) is counted as a rejected
command. ROS 2 commands carry no sequence number: they are numbered in the order they arrive,
and must answer a recent state like any other (a ``JointTrajectory`` carries the state's
stamp; a ``Float64MultiArray`` none, so it is taken as answering the newest state). The
facts say where commands come from (``command_source``). ``docs/ros2.md``.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
import secrets
import threading
import time
from collections import deque
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from typing import Any, Final

import numpy as np
import zenoh

from executor.state import Command, RobotState
from learner.demonstration import Environment
from pft import bus, codec
from pft.errors import PftError
from pft.ros2.topics import Ros2Settings
from pft.sim import disturbance
from pft.sim.plant import Plant, PlantConfig, PlantError

SIM_SCHEMA: Final = "pft.sim/1"

log = logging.getLogger("pft.sim")


class SimSettingsError(PftError):
    """A setting of the simulated robot is out of range.

    Attributes:
        field: the setting.
        value: the offending value.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        super().__init__(f"sim setting {field} = {value!r}: {reason}")


@dataclass(frozen=True)
class SimSettings:
    """How the simulated robot runs.

    Attributes:
        robot: the robot: a shipped robot's name or a robot file (``FILE.toml``), as
            :func:`robot_models.load` takes it; the loaded robot's ``name`` is the
            key-expression chunk.
        dt: state period [s] (simulated time per step), > 0.
        time_scale: simulated seconds per wall-clock second, > 0 (1: real time).
        configuration: the robot's named initial configuration; None: the robot file's
            ``default_configuration``.
        command_timeout: hold position when no command arrived for this long [s] of simulated
            time, > 0.
        box: the box's grasp point (top centre), shape (3,) [m], or None for no box.
        platform: the platform's top centre, shape (3,) [m], or None.
        box_height: the box's height [m].
        facts_period: period of the ``pft/<robot>/sim`` facts [s] of wall time.
        lockstep: step as soon as the command answering the last state has arrived (at
            most ``time_scale`` times faster than real time), instead of on the wall clock;
            the simulation then runs as fast as the controller allows, and waits for it (up
            to ``command_timeout`` of wall time, then the watchdog holds position).
        max_command_age: a command answering a state older than this [s] of simulated time
            is not applied; None: ``command_timeout``.
        ros2: speak ROS 2 (joint states out, the command in), or None for pft's keys only.
    """

    robot: str = "athlete"
    dt: float = 0.02
    time_scale: float = 1.0
    configuration: str | None = None
    command_timeout: float = 0.2
    box: tuple[float, float, float] | None = None
    platform: tuple[float, float, float] | None = None
    box_height: float = 0.0
    facts_period: float = 1.0
    lockstep: bool = False
    ros2: Ros2Settings | None = None
    max_command_age: float | None = None

    def __post_init__(self) -> None:
        for name in ("dt", "time_scale", "command_timeout", "facts_period", "max_command_age"):
            value = getattr(self, name)
            if value is None and name == "max_command_age":
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise SimSettingsError(name, value, "must be a positive number")

    @property
    def command_age(self) -> float:
        """The oldest state a command applied may answer [s] (``max_command_age``)."""
        return self.command_timeout if self.max_command_age is None else self.max_command_age
        if not (math.isfinite(self.box_height) and self.box_height >= 0):
            raise SimSettingsError("box_height", self.box_height, "must be >= 0 [m]")


def scene_settings(env: Environment, robot: str = "athlete", **kw: Any) -> SimSettings:
    """Settings that place the box and platform of a box-to-platform environment.

    Args:
        env: the environment with points ``box`` (grasp point) and ``platform`` (top centre),
            3-D, as :func:`pft.sim.box_task.random_environment` draws them.
        robot: the robot (a shipped robot's name or a robot file); its task scene gives the
            box height and the initial configuration.
        **kw: other :class:`SimSettings` fields.

    Raises:
        SimSettingsError: the environment lacks ``box`` or ``platform`` or is not 3-D.
    """
    from pft.sim import box_task

    for name in ("box", "platform"):
        if name not in env.positions:
            raise SimSettingsError("environment", sorted(env.positions), f"has no {name!r}")
        if env.positions[name].shape != (3,):
            raise SimSettingsError(name, env.positions[name].tolist(), "must be 3-D")
    scene = box_task.scene_for(robot)
    box = tuple(float(x) for x in env.positions["box"])
    platform = tuple(float(x) for x in env.positions["platform"])
    kw.setdefault("configuration", scene.configuration)
    return SimSettings(
        robot=robot,
        box=(box[0], box[1], box[2]),
        platform=(platform[0], platform[1], platform[2]),
        box_height=scene.box_height,
        **kw,
    )


class _Inbox:
    """What the subscriber callbacks hand to the loop: the commands and pushes since the last take.

    Callbacks only store bytes (no decoding, no Zenoh calls); the loop takes them. Every
    command is kept (at most 64), so a flood of replayed ones cannot displace the real one
    that came before them: the robot applies the newest it trusts.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._commands: deque[bytes] = deque(maxlen=64)
        self._pushes: deque[bytes] = deque(maxlen=64)
        self.command_arrived = threading.Event()

    def on_command(self, sample: zenoh.Sample) -> None:
        self.put_command(sample.payload.to_bytes())

    def put_command(self, data: bytes) -> None:
        """Store command bytes (a ROS 2 command converted to pft's bytes too)."""
        with self._lock:
            self._commands.append(data)
        self.command_arrived.set()

    def on_disturb(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        with self._lock:
            self._pushes.append(data)

    def pending_stamp(self) -> float | None:
        """The newest stamp of the commands not yet taken (read from their headers), or None."""
        with self._lock:
            pending = list(self._commands)
        stamps = [
            float(np.frombuffer(data, dtype="<f8", count=1, offset=8)[0])
            for data in pending
            if len(data) >= codec.HEADER_SIZE
        ]
        finite = [t for t in stamps if math.isfinite(t)]
        return max(finite) if finite else None

    def take(self) -> tuple[list[bytes], list[bytes]]:
        """The commands and pushes received since the last take, oldest first."""
        with self._lock:
            commands = list(self._commands)
            self._commands.clear()
            pushes = list(self._pushes)
            self._pushes.clear()
        return commands, pushes


class SimulatedRobot:
    """The plant with command decoding, a watchdog and facts; no Zenoh (the loop adds it).

    Args:
        settings: how to run.
        robot: the loaded robot model, or None to load ``settings.robot``.

    Attributes:
        name: the robot's name, the chunk of its keys (``pft/<name>/...``).
        configuration: the name of the initial configuration.
    """

    def __init__(self, settings: SimSettings, robot: Any = None) -> None:
        import robot_models

        self.settings = settings
        self.robot = robot if robot is not None else robot_models.load(settings.robot)
        self.name = str(self.robot.name)
        configs: Mapping[str, Any] = self.robot.configurations
        configuration = settings.configuration or str(self.robot.default_configuration)
        if configuration not in configs:
            raise SimSettingsError(
                "configuration", configuration, f"not one of {sorted(configs)} of {self.name!r}"
            )
        self.configuration = configuration
        self.q0 = np.array(configs[configuration], dtype=float)
        plant_config, ground = PlantConfig(), 0.0
        if settings.box is not None:  # a box-to-platform scene: the robot's, scaled to its reach
            from pft.sim import box_task

            scene = box_task.scene_for(self.robot.source or settings.robot)
            plant_config, ground = box_task.plant_config(scene), scene.support_height
        self.plant = Plant(
            self.robot,
            self.q0,
            plant_config,
            box=None if settings.box is None else np.array(settings.box),
            platform=None if settings.platform is None else np.array(settings.platform),
            box_height=settings.box_height,
            ground=ground,
        )
        self.n_joints = int(self.robot.n_joints)
        self._command: Command | None = None
        self._command_time = -math.inf
        self.commands_applied = 0
        self.commands_rejected = 0
        self.pushes_applied = 0
        self.pushes_rejected = 0
        self.watchdog_trips = 0
        self.commands_replayed = 0
        self.commands_reordered = 0
        self.commands_stale = 0
        self.epoch_changes = 0
        self.holding = True
        self.last_error: str | None = None
        self.last_refusal: str | None = None
        """Why the last command not applied was refused (replayed, reordered, stale)."""
        self.last_command_stamp = -math.inf
        self.epoch = 0
        """The epoch of the last command applied (0 before the first)."""
        self.seq = 0
        """The sequence number of the last command applied (0 before the first)."""
        self._seen: deque[tuple[int, int]] = deque(maxlen=1024)
        self._seen_set: set[tuple[int, int]] = set()
        self.keys = bus.Keys(self.name)
        self.rejections = bus.RejectionLog(log)
        """The log lines of rejected commands and pushes, at most one per key per second."""

    def _hold(self) -> Command:
        q = self.plant.state.q
        sq = self.robot.joint_slice_q
        return Command(
            stamp=self.plant.time,
            q_target=np.array(q[sq]),
            v_target=np.zeros(self.n_joints),
            gripper_closed=self.plant.gripper_closed,
        )

    def offer_command(self, payload: bytes) -> bool:
        """Decode a command payload and apply it if it is trusted (module docstring).

        A bad payload is counted as rejected and reported; a replayed, reordered or stale
        command is counted as such; neither is applied nor feeds the watchdog.

        Returns:
            True when the command was applied (from the next step on).
        """
        try:
            bus.check_payload_size("command", len(payload))
            command = codec.decode_command(payload, n_joints=self.n_joints)
            if command.seq == 0:
                raise codec.CodecError(
                    "command",
                    "seq",
                    "unnumbered (seq 0, e.g. pft.command/1): the robot applies only numbered "
                    "commands (pft.command/2 from an executor of this version)",
                )
        except (codec.CodecError, bus.PayloadTooLarge) as exc:
            self.commands_rejected += 1
            self.last_error = f"command rejected: {exc}"
            self.rejections.rejected(self.keys.command, self.last_error)
            return False
        refusal = self._refusal(command)
        key = (command.epoch, command.seq)
        if key not in self._seen_set:
            if len(self._seen) == self._seen.maxlen:
                self._seen_set.discard(self._seen[0])
            self._seen.append(key)
            self._seen_set.add(key)
        if refusal is not None:
            self.last_refusal = refusal
            self.last_error = f"command not applied: {refusal}"
            self.rejections.rejected(self.keys.command, self.last_error)
            return False
        if command.epoch != self.epoch:
            if self.epoch != 0:
                self.epoch_changes += 1
                log.info("commands of a new sender run (epoch %d)", command.epoch)
            self.epoch = command.epoch
        self.seq = command.seq
        self._command = command
        self._command_time = self.plant.time
        self.last_command_stamp = command.stamp
        if self.holding:
            self.holding = False
        return True

    def _refusal(self, command: Command) -> str | None:
        """Why a decoded, numbered command is not applied (and counted), or None."""
        age = self.plant.time - command.stamp
        limit = self.settings.command_age
        seen = (command.epoch, command.seq) in self._seen_set
        newer = command.epoch != self.epoch or command.seq > self.seq
        if not newer or (seen and command.epoch == self.epoch):
            if seen or age > limit + 1e-9:
                self.commands_replayed += 1
                return (
                    f"replayed: seq {command.seq} of epoch {command.epoch} is not newer than "
                    f"seq {self.seq} applied"
                    + (" (seen before)" if seen else f" (answers a state {age:.3f} s old)")
                )
            self.commands_reordered += 1
            return (
                f"reordered: seq {command.seq} arrived after seq {self.seq} of epoch {self.epoch}"
            )
        if age > limit + 1e-9:
            self.commands_stale += 1
            return (
                f"stale: answers the state of {command.stamp:.3f} s, {age:.3f} s old "
                f"(limit {limit:.3f} s)"
            )
        if age < -1e-9:
            self.commands_stale += 1
            return (
                f"from the future: answers a state of {command.stamp:.3f} s, the robot's clock "
                f"is at {self.plant.time:.3f} s"
            )
        return None

    def reject_command(self, source: str, reason: str) -> None:
        """Count a command rejected before it reached :meth:`offer_command` (a ROS 2 one)."""
        self.commands_rejected += 1
        self.last_error = f"command rejected: {reason}"
        self.rejections.rejected(source, self.last_error)

    def offer_push(self, payload: bytes) -> None:
        """Decode and apply a push now; a bad one is counted and reported."""
        try:
            bus.check_payload_size("disturb", len(payload))
            push = disturbance.decode(payload)
            self.plant.apply(push)
        except (disturbance.DisturbanceError, PlantError, bus.PayloadTooLarge) as exc:
            self.pushes_rejected += 1
            self.last_error = f"push rejected: {exc}"
            self.rejections.rejected(self.keys.disturb, self.last_error)
            return
        self.pushes_applied += 1
        log.info("applied push %s at t=%.3f s", disturbance.kind(push), self.plant.time)

    def expire_command(self) -> None:
        """Treat the current command as too old: the next step holds position."""
        self._command_time = -math.inf

    def step(self) -> RobotState:
        """Step the plant by ``dt`` with the current command (or hold) and return the state."""
        late = self.plant.time - self._command_time > self.settings.command_timeout + 1e-9
        if self._command is not None and self.settings.lockstep and self._command_time > -math.inf:
            late = False  # in lockstep the loop waits for the answer (a wall-clock watchdog)
        if self._command is None or late:
            if self._command is not None and not self.holding:
                self.watchdog_trips += 1
                self.last_error = (
                    f"no command for {self.settings.command_timeout:.3f} s: holding position"
                )
                log.warning(self.last_error)
            self.holding = True
            self._command = None
            command = self._hold()
        else:
            command = self._command
            self.commands_applied += 1
        return self.plant.step(command, self.settings.dt)

    def facts(self) -> dict[str, Any]:
        """The ``pft.sim/1`` facts (JSON-ready)."""
        metrics = asdict(self.plant.metrics)
        return {
            "schema": SIM_SCHEMA,
            "robot": self.name,
            "time": self.plant.time,
            "holding": self.holding,
            "commands_applied": self.commands_applied,
            "commands_rejected": self.commands_rejected,
            "pushes_applied": self.pushes_applied,
            "pushes_rejected": self.pushes_rejected,
            "watchdog_trips": self.watchdog_trips,
            "commands_replayed": self.commands_replayed,
            "commands_reordered": self.commands_reordered,
            "commands_stale": self.commands_stale,
            "command_epoch": self.epoch,
            "command_seq": self.seq,
            "epoch_changes": self.epoch_changes,
            "last_refusal": self.last_refusal,
            "command_source": "pft" if self.settings.ros2 is None else "ros2",
            "last_error": self.last_error,
            "tool_position": self.plant.tool_position().tolist(),
            "box_position": None
            if self.plant.box_position is None
            else self.plant.box_position.tolist(),
            "metrics": metrics,
        }


def run_sim(
    options: bus.BusOptions,
    settings: SimSettings,
    stop: bus.StopFlag | None = None,
    max_steps: int | None = None,
    robot: Any = None,
    recording: Any = None,
) -> int:
    """Run the simulated robot on the bus until stopped.

    Args:
        options: how to join the bus.
        settings: the simulation settings.
        stop: the stop flag (SIGTERM/SIGINT installed when None).
        max_steps: stop after this many steps (None: run until stopped).
        robot: the loaded robot model (default: :func:`robot_models.load` of
            ``settings.robot``); its ``name`` is the key chunk.
        recording: a :class:`pft.recording.topics.BusRecorder` that gets every state and
            facts payload put and every command (the one taken each step) and push taken,
            or None.

    Returns:
        Exit status 0.
    """
    flag = stop if stop is not None else bus.StopFlag().install()
    sim = SimulatedRobot(settings, robot)
    keys = sim.keys
    inbox = _Inbox()
    period = settings.dt / settings.time_scale
    queries: deque[zenoh.Query] = deque(maxlen=64)
    with bus.open_session(options) as session:
        subs = [session.declare_subscriber(keys.disturb, inbox.on_disturb)]
        if settings.ros2 is None:  # with ROS 2 the command comes from there instead
            subs.append(session.declare_subscriber(keys.command, inbox.on_command))
        queryable = session.declare_queryable(keys.sim, queries.append)
        state_pub = bus.declare_stream_publisher(session, keys.state, codec.STATE_ENCODING)
        facts_pub = session.declare_publisher(keys.sim, encoding=zenoh.Encoding("application/json"))
        token = session.liveliness().declare_token(keys.alive("robot"))
        ros = None if settings.ros2 is None else _SimRos2(session, sim, settings.ros2, inbox)
        log.info(
            "simulated %s (%s, from %s) publishing %s every %.3f s",
            sim.name,
            sim.configuration,
            getattr(sim.robot, "source", None) or settings.robot,
            keys.state if ros is None else f"{keys.state} and {ros.state_topics}",
            settings.dt,
        )
        try:
            next_tick = time.monotonic()
            next_facts = next_tick
            steps = 0
            while not flag.is_set() and (max_steps is None or steps < max_steps):
                if settings.lockstep and steps > 0:
                    _await_answer(sim, inbox, sim.plant.time, settings, flag)
                commands, pushes = inbox.take()
                if ros is not None:
                    ros.take_rejections()
                if recording is not None:
                    for command in commands:
                        recording.command(command)
                    for push in pushes:
                        recording.disturb(push)
                for command in commands:
                    sim.offer_command(command)
                for push in pushes:
                    sim.offer_push(push)
                state = sim.step()
                state_bytes = codec.encode_state(state)
                state_pub.put(state_bytes)
                if recording is not None:
                    recording.state(state_bytes)
                if ros is not None:
                    ros.publish_state(state)
                steps += 1
                now = time.monotonic()
                sim.rejections.flush(now)
                if queries or now >= next_facts:
                    data = json.dumps(sim.facts()).encode()
                    while queries:
                        query = queries.popleft()
                        query.reply(keys.sim, data)
                        query.drop()
                    if now >= next_facts:
                        facts_pub.put(data)
                        if recording is not None:
                            recording.sim(data)
                        next_facts = now + settings.facts_period
                next_tick += period
                delay = next_tick - time.monotonic()
                if delay < -period:  # fell behind by more than a period: do not burst
                    next_tick = time.monotonic()
                elif delay > 0:
                    flag.wait(delay)
            facts_pub.put(json.dumps(sim.facts()).encode())
            sim.rejections.flush(final=True)
        finally:
            if ros is not None:
                ros.close()
            token.undeclare()
            queryable.undeclare()
            for sub in subs:
                sub.undeclare()
    return 0


class _SimRos2:
    """The simulated robot's ROS 2 side: joint states (+ odometry) out, the command in.

    Subscriber callbacks (Zenoh's threads) turn a ROS 2 command into pft's command bytes and
    hand them to the inbox like a ``pft/<robot>/command`` sample, so the loop, the lockstep
    wait and the watchdog are the same for both; a command that cannot be converted is queued
    as a rejection the loop counts (:meth:`take_rejections`).
    """

    def __init__(
        self, session: zenoh.Session, sim: SimulatedRobot, ros2: Ros2Settings, inbox: _Inbox
    ) -> None:
        from pft.ros2 import messages, topics, wire

        self._messages = messages
        self.sim = sim
        self.ros2 = ros2
        self.inbox = inbox
        self.names = tuple(sim.robot.limits.names)
        self.floating = bool(sim.robot.floating_base)
        self.base_frame = messages.base_frame(sim.robot)
        self.node = wire.Ros2Node(session, "pft_sim", ros2.domain, ros2.namespace)
        self.joint_pub = self.node.publisher(topics.JOINT_STATES, messages.JOINT_STATE)
        self.odom_pub = (
            self.node.publisher(topics.ODOM, messages.ODOMETRY) if self.floating else None
        )
        self.state_topics = self.joint_pub.fqn + (
            f" and {self.odom_pub.fqn}" if self.odom_pub is not None else ""
        )
        self._gripper = False
        self._q_now = np.array(sim.q0[sim.robot.joint_slice_q], dtype=float)
        self._stamp_now = 0.0
        self._rejections: deque[tuple[str, str]] = deque(maxlen=256)
        self._seq = 0
        self._epoch = secrets.randbelow(2**32 - 1) + 1
        self.command_sub = self.node.subscriber(
            ros2.command_topic_name,
            ros2.command_type,
            self._on_command,
            on_reject=lambda why: self._rejections.append((self.command_sub.fqn, why)),
        )
        self.gripper_sub = self.node.subscriber(
            topics.GRIPPER,
            messages.BOOL,
            self._on_gripper,
            on_reject=lambda why: self._rejections.append((self.gripper_sub.fqn, why)),
        )
        log.info(
            "ROS 2 node %s (domain %d): commands from %s (%s), gripper from %s",
            self.node.name,
            ros2.domain,
            self.command_sub.fqn,
            ros2.command_type,
            self.gripper_sub.fqn,
        )

    def _on_gripper(self, msg: Any, info: Any) -> None:
        self._gripper = bool(msg.data)

    def _on_command(self, msg: Any, info: Any) -> None:
        m = self._messages
        try:
            if self.ros2.command == "trajectory":
                command = m.command_from_trajectory(msg, self.names, self._gripper)
            else:
                kind = "position" if self.ros2.command == "position" else "velocity"
                command = m.command_from_array(
                    msg, kind, self._q_now, self.sim.settings.dt, self._stamp_now, self._gripper
                )
            # ROS 2 messages carry no sequence number: they are numbered in arrival order
            self._seq += 1
            command = dataclasses.replace(command, seq=self._seq, epoch=self._epoch)
            data = codec.encode_command(command)
        except (m.MessageError, codec.CodecError) as exc:
            self._rejections.append((self.command_sub.fqn, str(exc)))
            return
        self.inbox.put_command(data)

    def take_rejections(self) -> None:
        """Count, in the loop's thread, the ROS 2 commands the callbacks could not convert."""
        while self._rejections:
            source, reason = self._rejections.popleft()
            self.sim.reject_command(source, reason)

    def publish_state(self, state: RobotState) -> None:
        """Publish a measured state as ``JointState`` (+ ``Odometry``)."""
        m = self._messages
        self._q_now = np.array(state.q[self.sim.robot.joint_slice_q], dtype=float)
        self._stamp_now = state.stamp
        if self.odom_pub is not None:  # first: the joint state's reader pairs it by stamp
            self.odom_pub.publish(m.odometry(state, "odom", self.base_frame))
        self.joint_pub.publish(m.joint_state(state, self.names, self.floating))

    def close(self) -> None:
        """Undeclare the node, its publishers, subscribers and tokens."""
        self.node.close()


def _await_answer(
    sim: SimulatedRobot,
    inbox: _Inbox,
    stamp: float,
    settings: SimSettings,
    flag: bus.StopFlag,
) -> None:
    """Lockstep: wait until a command answering the state of ``stamp`` has arrived.

    Returns at once while the robot holds position (never commanded, or after the watchdog
    tripped: nobody to wait for); when no answer comes within ``command_timeout`` of wall
    time, the watchdog trips so the next step does not replay a stale command.
    """
    if sim.holding:
        return
    deadline = time.monotonic() + settings.command_timeout
    while not flag.is_set():
        pending = inbox.pending_stamp()
        if pending is not None and pending >= stamp - 1e-9:
            return
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            sim.expire_command()
            return
        inbox.command_arrived.wait(min(remaining, 0.02))
        inbox.command_arrived.clear()
