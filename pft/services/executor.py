"""The executor daemon (``pft executor``): the MPC executor as a service on the bus.

``<robot>`` in the keys is the robot's name (a robot file's ``name``, or the shipped robot's).

Inputs (subscribers; the callbacks only store the newest bytes and their arrival time, so
nothing blocks inside Zenoh):

- ``pft/<robot>/tube``: a new tube replaces the current one without a jump: the executor
  continues from the point of the new tube nearest to the tool
  (:meth:`executor.controller.Executor.set_tube`). A tube that fails validation (the JSON
  schema and content checks of :func:`learner.io.tube_file.tube_from_json`, or the executor's own
  checks: dimension, shapes, at most 10,000 steps, standard deviations within [1e-4, 1e3] m) is
  *rejected*: the reason goes on the status (``last_error`` and ``extra.tube_rejected``) and the
  current tube goes on. At start the daemon also queries the key once, so it gets the tube
  even when it starts after the learner published it. The tube key is subscribed to (and
  queried) by another process, which parses, checks and precomputes the tubes
  (:class:`pft.tubes.TubePreparer`, at most one per ``min_tube_interval``, the newest waiting
  one taken): this process never receives a tube's bytes, only the prepared data; the first
  tube's controller is built on the thread that reads them, and the control loop only
  switches to the prepared data.
- ``pft/<robot>/state``: the robot's measured state (binary ``pft.state/1``). A state whose
  stamp jumps ahead of the last one accepted by more than ``max_stamp_jump`` plus
  ``max_clock_rate`` times the time between their arrivals is rejected, not adopted (a robot's
  clock may run faster than the daemon's: a simulation in lockstep); so is a state no robot
  can be in (:func:`executor.state.implausible`: a joint beyond its limits by more than a
  margin, faster than a multiple of its velocity limit, a floating base outside the workspace
  or too fast). Both are counted in ``states_rejected`` with the reason in
  ``extra.state_rejected``; a state from the past (a replay, a reordering) is ignored and
  counted in ``states_out_of_order``.
- ``pft/<robot>/pause``: ``{"schema": "pft.pause/1", "paused": true}`` pauses the executor,
  ``false`` resumes it (:func:`encode_pause`; ``pft send pause``, the web view's button). While
  paused, every state is answered with the braking command of a stale state (below) and a
  ``decelerating`` status whose ``last_error`` says it is paused (``extra.paused`` is true);
  the tube clock stands still. On resume the executor continues from the measured state. A
  malformed pause payload is counted as rejected and changes nothing.

The loop: every new state is stepped through the executor at once (one MPC solve) and the
command and the status are put on ``pft/<robot>/command`` and ``pft/<robot>/status``. So the
daemon runs at the robot's state rate (one command per state), which the robot sets to the
executor's ``dt``. Every command carries the next sequence number of this run and the run's
epoch (``pft.command/2``), so the robot can refuse a replayed or reordered one.

**A slow tick.** A guard thread watches the loop: when a tick (or a tube switch) has run for
half a period and no command has gone out for ``overrun_after`` (default 1.5 ``dt``), it
sends the braking command of a stale state and a ``decelerating`` status ("late tick"), and
again every ``dt`` while the tick goes on; the late tick's own command is then dropped for
another braking command. So commands and statuses keep their rate whatever a solve costs.

**Solver set-up failure.** When OSQP refuses to set up the problem (the controller raises
:class:`executor.errors.SolverSetupError`), the tube is not tried again: the first tick's
answer is already the braking command with the reason on the status, and every state after
it is braked for until a new tube is accepted.

**Stale state.** When the newest state is older than ``max_state_age`` (default 100 ms, in
wall-clock time since it arrived, so the robot's and the daemon's clocks need not agree) the
daemon stops trusting it: every ``dt`` it sends a braking command (the executor's own rule,
:func:`executor.safety.braking_command`, from the last command sent: the joints' velocity
targets scaled towards zero with one common factor, none faster than its acceleration limit,
positions advanced from the last command and held inside the position limits) and reports
``mode = "decelerating"`` with the state's age in ``last_error``. Once the velocities are zero
it holds the last position. When states come back, it resumes from the measured state.

**Shutdown.** SIGTERM or SIGINT sets a flag the loop checks at least every 20 ms: the loop
returns, the subscriptions, liveliness token and session are closed, and the process exits
(well within 2 s).

**Rejections.** Every rejected payload is counted and its reason put on the status (below);
the log gets the first rejection on a key in full, then at most one summary line per key per
second (:class:`pft.bus.RejectionLog`), so garbage at 1,000 payloads a second cannot
flood it.

**Unreachable tubes.** When the executor finds the tube out of the tool chain's reach (a
tube mean beyond it, or the tool stuck outside and no closer; ``mode = "unreachable"``, the
robot holds still), the status says why in ``last_error`` and the log gets one warning per
tube naming the robot, the tube id and what is out of reach.

**Mode changes** (approach, tracking, recovering, done, decelerating, unreachable, idle) are
logged at INFO with the reason, ``robot R: tracking -> recovering: the tool left tube ID; ...``
(:func:`mode_change_reason`); a mode flickering faster than once a second is logged at most
once a second, with the count of the changes in between.

The status carries ``extra``: ``state_age_ms`` (the state's arrival to the start of its
step), ``daemon_ms`` (the state's arrival to its command being encoded, ready to put),
``rate_hz`` (commands per second over the last second), ``paused``, counts of ``states``,
``states_rejected``, ``states_out_of_order``, ``tubes``, ``tubes_rejected``, and
``tube_rejected`` and ``state_rejected`` (the last rejection's reason) when there was one,
``tube_prepare_ms`` (how long the current tube took to prepare), and ``state_source``
(``pft`` or ``ros2``).

**ROS 2** (``ros2`` settings, ``pft executor --ros2``): the daemon is also the ROS 2 node
``pft_executor``. Its state input is then ``sensor_msgs/msg/JointState`` on ``joint_states``
(and, for a floating base, the ``nav_msgs/msg/Odometry`` on ``odom`` of the same stamp, or
else the newest) *instead of*
``pft/<robot>/state``, so a real robot's ``joint_state_broadcaster`` can feed it (joints in
any order, extra joints ignored; a message missing a joint of the robot is a rejected state).
Besides ``pft/<robot>/command`` and ``pft/<robot>/status`` it publishes every command as a
one-point ``trajectory_msgs/msg/JointTrajectory`` or a ``std_msgs/msg/Float64MultiArray`` of
positions or velocities (``--ros2-command``), the gripper as ``std_msgs/msg/Bool`` on
``pft/gripper``, and every status as ``diagnostic_msgs/msg/DiagnosticArray`` on
``diagnostics`` (:mod:`pft.ros2.topics`, ``docs/ros2.md``).
"""

from __future__ import annotations

import collections
import dataclasses
import gc
import json
import logging
import math
import secrets
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Final, Protocol

import numpy as np
import zenoh

from executor import safety
from executor.errors import ExecutorError, SolverSetupError
from executor.state import Command, RobotState, StateBounds, Status, implausible
from pft import bus, codec
from pft.errors import PftError
from pft.ros2.topics import Ros2Settings
from pft.tubes import PreparedTube, TubePreparer, TubeSource

log = logging.getLogger("pft.executor")

POLL_PERIOD: Final = 0.02
"""Longest the loop sleeps without checking the stop flag and the state's age [s]."""

PREPARER_START: Final = 60.0
"""How long the daemon waits for its tube preparer process to subscribe before it declares
itself alive anyway [s]."""

GUARD_FRACTION: Final = 0.25
"""The guard thread checks the loop every this fraction of ``dt``."""

SWITCH_INTERVAL: Final = 0.001
"""Python's thread switch interval in the daemon [s] (``sys.setswitchinterval``; Python's
default is 5 ms): a thread waiting for the interpreter (the guard, Zenoh's callbacks) gets it
within about this long of a busy control thread."""

PAUSE_SCHEMA: Final = "pft.pause/1"
"""The ``schema`` of a pause payload on ``pft/<robot>/pause``."""
PAUSE_MAX_BYTES: Final = 1024
"""Largest pause payload read [bytes]."""
PAUSED: Final = "paused by an operator (pft/<robot>/pause); braking and holding"
"""The ``last_error`` of a status while paused (``<robot>`` is the robot's name)."""


MODE_LOG_INTERVAL: Final = 1.0
"""At most one mode-change line per this interval [s] (:meth:`DaemonCore._log_mode`)."""


def mode_change_reason(status: Status) -> str:
    """Why the executor is in ``status.mode``, for the INFO line of a mode change.

    The status's own ``last_error`` when it has one (a stale state, a pause, a failed solve,
    what is out of reach, waiting for a tube); otherwise what the mode means, with the tool's
    Mahalanobis distance to the tube and the tube's progress.

    Args:
        status: the status entering the mode.

    Returns:
        One line of text.
    """
    where = f"distance {status.mahalanobis:.2f}, progress {100.0 * status.progress:.0f} %"
    tube = status.tube_id or "(no id)"
    meaning = {
        "idle": "no tick has run yet",
        "approach": f"bringing the tool to the first node of tube {tube}",
        "tracking": f"the tool is inside tube {tube} and its clock runs ({where})",
        "recovering": f"the tool left tube {tube}; its clock waits until it is back ({where})",
        "done": f"the clock reached the end of tube {tube} with the tool inside ({where})",
        "decelerating": "braking within the joint limits",
        "unreachable": f"tube {tube} is out of reach; holding still",
    }
    text = meaning.get(status.mode, status.mode)
    if not status.last_error:
        return text
    if status.mode in ("tracking", "recovering", "done", "approach"):
        return f"{text}; last error: {status.last_error}"
    return status.last_error


class PauseError(PftError):
    """A pause payload is malformed."""


def encode_pause(paused: bool) -> bytes:
    """The pause payload: ``{"schema": "pft.pause/1", "paused": <paused>}`` as UTF-8 JSON."""
    return json.dumps({"schema": PAUSE_SCHEMA, "paused": bool(paused)}).encode()


def decode_pause(payload: bytes | bytearray | memoryview | str) -> bool:
    """Whether a pause payload pauses (True) or resumes (False).

    Raises:
        PauseError: not strict JSON of at most :data:`PAUSE_MAX_BYTES`, another schema, or
            ``paused`` missing or not a boolean (the message names what is wrong).
    """
    from learner.io.safe_json import clip_repr, load_json

    obj = load_json(
        payload, "pause payload", max_bytes=PAUSE_MAX_BYTES, error=lambda r: PauseError(r)
    )
    if not isinstance(obj, dict) or obj.get("schema") != PAUSE_SCHEMA:
        raise PauseError(f"pause payload: expected an object with schema {PAUSE_SCHEMA!r}")
    unknown = sorted(set(obj) - {"schema", "paused"})
    if unknown:
        raise PauseError(f"pause payload: unknown key(s) {clip_repr(unknown)}")
    paused = obj.get("paused")
    if not isinstance(paused, bool):
        raise PauseError(f"pause payload, paused: expected true or false, got {clip_repr(paused)}")
    return paused


class Controller(Protocol):
    """What the daemon needs of a controller (:class:`executor.controller.Executor`)."""

    def step(self, state: RobotState) -> tuple[Command, Status]:
        """One control tick from a measured state."""
        ...

    def set_tube(self, tube: Any) -> None:
        """Replace the tube, continuing from its nearest point.

        ``tube`` is the checked data of :func:`executor.tube.check_tube`
        (:class:`executor.tube.TubeData`, its id the attribute ``id``), made off the
        control loop by :meth:`DaemonCore.prepare_tube`.
        """
        ...


ControllerFactory = Callable[[Any, Any], Controller]
"""``factory(robot, data) -> Controller``; called with the first tube's checked data
(:class:`executor.tube.TubeData`, precomputed), off the control loop."""


@dataclass(frozen=True)
class DaemonSettings:
    """How the daemon runs.

    Attributes:
        robot: the robot, a shipped robot's name or a robot file (``FILE.toml``), loaded by
            :func:`run_daemon` unless it is given the model; the model's ``name`` is the key
            chunk ``pft/<name>/...``.
        dt: control period [s] (the executor's ``dt``; the braking command period).
        max_state_age: a state older than this is stale [s] (wall clock since arrival), > 0.
        idle_status_period: period of the status while there is no tube or no state [s].
        tube_query_timeout: how long the start-up query for a tube waits [s].
        min_tube_interval: at most one tube payload is validated and switched to per this
            interval [s]; the newest one waiting is taken, older ones are dropped unread.
        ros2: speak ROS 2 (joint states in, command and diagnostics out), or None for pft's
            keys only.
        max_stamp_jump: a state's stamp may lead the last accepted one's by at most this
            [s] plus ``max_clock_rate`` times the time between their arrivals.
        max_clock_rate: how much faster than the daemon's clock the robot's may run (a
            simulation in lockstep runs faster than real time).
        state_bounds: how far beyond its limits a state may be (:class:`StateBounds`).
        overrun_after: with a tick running and no command for this long [s], the guard
            brakes; None: 1.5 ``dt`` (a tick that late is late by the executor's own
            deadline too, so the guard never pre-empts a tick that would have been used).
    """

    robot: str = "athlete"
    dt: float = 0.02
    max_state_age: float = 0.1
    idle_status_period: float = 0.2
    tube_query_timeout: float = 1.0
    min_tube_interval: float = 0.5
    ros2: Ros2Settings | None = None
    max_stamp_jump: float = 1.0
    max_clock_rate: float = 10.0
    state_bounds: StateBounds = dataclasses.field(default_factory=StateBounds)
    overrun_after: float | None = None

    def __post_init__(self) -> None:
        for name in (
            "dt",
            "max_state_age",
            "idle_status_period",
            "tube_query_timeout",
            "min_tube_interval",
            "max_stamp_jump",
            "max_clock_rate",
            "overrun_after",
        ):
            value = getattr(self, name)
            if value is None and name == "overrun_after":
                continue
            if not (isinstance(value, int | float) and math.isfinite(value) and value > 0):
                raise DaemonSettingsError(name, value)

    @property
    def overrun(self) -> float:
        """How long without a command, a tick running, before the guard brakes [s]."""
        return 1.5 * self.dt if self.overrun_after is None else self.overrun_after


_CLEARED_BY_CONTROL: Final = ("controller failed", "state stale", "late tick")
"""Problems that a successful control tick ends."""


class DaemonSettingsError(PftError):
    """A daemon setting is out of range.

    Attributes:
        field: the setting.
        value: the offending value.
    """

    def __init__(self, field: str, value: object) -> None:
        self.field = field
        self.value = value
        super().__init__(f"daemon setting {field} = {value!r}: must be a positive number")


class Slot:
    """The newest payload of a subscription and its arrival time; callbacks only store.

    ``put`` is what a Zenoh callback calls (a lock held for an assignment, never blocking on
    the consumer); ``take`` hands the newest payload to the loop once.
    """

    def __init__(self, wake: threading.Event | None = None) -> None:
        self._lock = threading.Lock()
        self._value: tuple[bytes, float] | None = None
        self._wake = wake
        self.received = 0

    def put(self, data: bytes, arrival: float | None = None) -> None:
        """Store ``data`` (arrival: ``time.monotonic()`` [s], now when None)."""
        stamp = time.monotonic() if arrival is None else arrival
        with self._lock:
            self._value = (data, stamp)
            self.received += 1
        if self._wake is not None:
            self._wake.set()

    def on_sample(self, sample: zenoh.Sample) -> None:
        """A Zenoh subscriber callback (keeps Zenoh's buffer: no copy of a large payload)."""
        self.put(sample.payload)  # type: ignore[arg-type]

    def take(self) -> tuple[bytes, float] | None:
        """The newest (payload, arrival) not yet taken, or None."""
        value = self.take_raw()
        if value is not None and not isinstance(value[0], bytes):
            value = (value[0].to_bytes(), value[1])
        return value

    def take_raw(self) -> tuple[Any, float] | None:
        """The newest (payload, arrival) not yet taken, the payload as it came.

        ``bytes``, or Zenoh's ``ZBytes`` not copied: a tube's megabytes are copied off the loop.
        """
        with self._lock:
            value, self._value = self._value, None
        return value


class Inbox:
    """Every payload of a subscription, bounded, with arrival times; callbacks only append.

    The state subscription uses it so that a malformed payload cannot displace a good state
    that arrived just before it (the loop decodes them all and steps the newest good one).
    """

    def __init__(self, wake: threading.Event | None = None, maxlen: int = 256) -> None:
        self._items: collections.deque[tuple[bytes, float]] = collections.deque(maxlen=maxlen)
        self._wake = wake
        self.received = 0

    def on_sample(self, sample: zenoh.Sample) -> None:
        """A Zenoh subscriber callback."""
        self.put(sample.payload.to_bytes())

    def put(self, data: bytes, arrival: float | None = None) -> None:
        """Append a payload (arrival: ``time.monotonic()`` [s], now when None)."""
        self._items.append((data, time.monotonic() if arrival is None else arrival))
        self.received += 1
        if self._wake is not None:
            self._wake.set()

    def newest_stamp(self) -> float | None:
        """The stamp in the header of the newest payload not yet taken, or None.

        Read without decoding (the magic and a finite stamp only), for the guard's braking
        command while the loop is busy: it answers the newest state the robot sent.
        """
        try:
            data = self._items[-1][0]
        except IndexError:
            return None
        if len(data) < codec.HEADER_SIZE or data[:4] != codec.STATE_MAGIC:
            return None
        stamp = float(np.frombuffer(data, dtype="<f8", count=1, offset=8)[0])
        return stamp if math.isfinite(stamp) else None

    def take_all(self) -> list[tuple[bytes, float]]:
        """Every (payload, arrival) not yet taken, oldest first."""
        out = []
        while self._items:
            out.append(self._items.popleft())
        return out


def _default_factory(exec_config: Any) -> ControllerFactory:
    def make(robot: Any, data: Any) -> Controller:
        from executor.controller import Executor
        from pft.tubes import data_spec

        # the approach planner is built here, off the loop, and plans on its own thread
        executor = Executor(robot, data_spec(data), exec_config, plan_in_background=True)
        executor.set_tube(data)  # the precomputed data, not the constructor's own copy
        return executor

    return make


class DaemonCore:
    """The daemon's logic without the bus: tubes in, states in, commands and statuses out.

    Args:
        robot: the robot model (:func:`robot_models.load`).
        settings: the daemon settings.
        factory: makes the controller for the first tube (default: the MPC executor with
            ``exec_config``).
        exec_config: the :class:`executor.config.ExecutorConfig` of the default factory.
    """

    def __init__(
        self,
        robot: Any,
        settings: DaemonSettings,
        factory: ControllerFactory | None = None,
        exec_config: Any = None,
    ) -> None:
        self.robot = robot
        self.settings = settings
        self.factory = factory if factory is not None else _default_factory(exec_config)
        self.controller: Controller | None = None
        self.tube: PreparedTube | None = None
        """The current tube, as prepared (:class:`pft.tubes.PreparedTube`), or None."""
        self.tube_id = ""
        self.nq, self.nv = int(robot.model.nq), int(robot.model.nv)
        self._limits: safety.JointBounds = robot.limits
        self.last_command: Command | None = None
        self.last_status: Status | None = None
        self.last_state_arrival: float | None = None
        self.last_state: RobotState | None = None
        self.problem: str | None = None
        self.stale = False
        self.tube_rejected: str | None = None
        self.state_rejected: str | None = None
        self.counts = {
            "states": 0,
            "states_rejected": 0,
            "states_out_of_order": 0,
            "tubes": 0,
            "tubes_rejected": 0,
        }
        self.learner_alive = False
        self.paused = False
        """Paused by an operator (``pft/<robot>/pause``): brake and hold until resumed."""
        self.name = str(robot.name)
        """The robot's name: the chunk of its keys, and who the log lines are about."""
        self.keys = bus.Keys(self.name)
        self._unreachable_logged: set[str] = set()
        """The tubes whose being out of reach was logged (once per tube id)."""
        self.rejections = bus.RejectionLog(log)
        """The log lines of rejected payloads, at most one per key per second."""
        self._command_times: collections.deque[float] = collections.deque(maxlen=512)
        self.recording: Any = None
        """A :class:`pft.recording.topics.BusRecorder` of every tube and state offered and
        every command and status sent, or None."""
        self.state_source = "pft" if settings.ros2 is None else "ros2"
        self.sent_status: tuple[Status, dict[str, Any]] | None = None
        """The status last encoded and its ``extra`` (for the ROS 2 diagnostics)."""
        self.epoch = secrets.randbelow(2**32 - 1) + 1
        """This run's epoch, on every command (``pft.command/2``), drawn at start."""
        self.seq = 0
        """The sequence number of the last command sent (1, 2, ...)."""
        self.lock = threading.RLock()
        """Held while a command or status is made and sent (the loop's and the guard's)."""
        self.emit: Callable[[bytes | None, bytes], None] | None = None
        """Sends a command (None: none) and a status, under :attr:`lock`; set by the loop."""
        self.busy_since: float | None = None
        """When the loop began the tick (or tube switch) it is in (``time.monotonic()``)."""
        self.last_command_time: float | None = None
        """When the last command was made (``time.monotonic()``)."""
        self.overrun = False
        """The guard braked during the tick in progress (its command is dropped)."""
        self.failed_tube: str | None = None
        """The id of the current tube when the solver could not be set up for it."""
        self.peek_stamp: Callable[[], float | None] | None = None
        """The stamp of the newest state waiting in the inbox (set by the loop), or None."""
        self.tube_prepare_ms: float | None = None
        """How long the current tube took to prepare [ms] (in the preparer process)."""
        self._logged_mode: str | None = None
        """The mode the log last reported (:meth:`_log_mode`)."""
        self._logged_at: float | None = None
        self._unlogged_changes = 0

    # ------------------------------------------------------------------ inputs

    def admit_tube(self, payload: Any, source: str) -> PreparedTube | None:
        """The first look at a tube payload, in the loop: recorded, and its size checked.

        Args:
            payload: ``bytes`` or Zenoh's ``ZBytes`` (its length is read, not its bytes).
            source: names the payload in messages.

        Returns:
            None when the payload may be prepared (:func:`pft.tubes.prepare_tube`), else the
            rejection (over the cap) to hand to :meth:`offer_prepared`.
        """
        if self.recording is not None:
            self.recording.tube(payload if isinstance(payload, bytes) else payload.to_bytes())
        try:
            bus.check_payload_size("tube", len(payload))
        except bus.PayloadTooLarge as exc:
            return PreparedTube(source, None, 0, 0.0, str(exc), 0.0)
        return None

    def build_controller(self, prepared: PreparedTube) -> tuple[Controller | None, str | None]:
        """The controller for a first tube (off the control loop): (controller, error)."""
        if prepared.data is None:
            return None, prepared.error
        try:
            return self.factory(self.robot, prepared.data), None
        except (ExecutorError, PftError) as exc:
            return None, str(exc)

    def offer_prepared(self, prepared: PreparedTube, controller: Controller | None = None) -> bool:
        """Make a prepared tube current; on an error keep the current one.

        Args:
            prepared: the prepared tube (:func:`pft.tubes.prepare_tube`).
            controller: the controller built for it off the loop (:meth:`build_controller`),
                used when there is none yet; built here when None.

        Returns:
            True when the tube was accepted.
        """
        try:  # not under the lock: the guard may brake meanwhile (set_tube is the loop's)
            if prepared.error is not None or prepared.data is None:
                raise TubeRejected(prepared.error or "no tube data")
            if self.controller is None:
                if controller is None:
                    controller, error = self.build_controller(prepared)
                    if controller is None:
                        raise TubeRejected(error or "no controller")
                self.controller = controller
            else:
                self.controller.set_tube(prepared.data)
        except (ExecutorError, PftError) as exc:
            with self.lock:
                self.counts["tubes_rejected"] += 1
                self.tube_rejected = str(exc)
                self.problem = f"tube rejected, keeping {self.tube_id or 'no tube'}: {exc}"
            self.rejections.rejected(self.keys.tube, self.problem, logging.ERROR)
            return False
        with self.lock:
            self.tube = prepared
            self.tube_id = prepared.tube_id
            self.tube_prepare_ms = prepared.prepare_ms
            self.failed_tube = None
            self.counts["tubes"] += 1
            if self.problem is not None and self.problem.startswith(
                ("tube rejected", "solver set-up failed")
            ):
                self.problem = None
        log.info(
            "tube %s accepted: %d steps, %.1f s (prepared in %.0f ms)",
            self.tube_id,
            prepared.n_steps,
            prepared.duration,
            prepared.prepare_ms,
        )
        return True

    def offer_tube(self, payload: bytes, source: str = "tube") -> bool:
        """Validate a tube payload in this thread and make it current (else keep the current).

        The daemon's loop prepares tubes in another process instead; this is for callers
        without one (tests, tools).

        Returns:
            True when the tube was accepted.
        """
        from pft.tubes import prepare_tube

        rejected = self.admit_tube(payload, source)
        return self.offer_prepared(rejected or prepare_tube(payload, source))

    def offer_state(self, payload: bytes, arrival: float) -> RobotState | None:
        """Decode a state payload; returns it, or None (counted and reported) when malformed."""
        if self.recording is not None:
            self.recording.state(payload)
        try:
            bus.check_payload_size("state", len(payload))
            state = codec.decode_state(payload, nq=self.nq, nv=self.nv)
        except (codec.CodecError, bus.PayloadTooLarge) as exc:
            self.reject_state(self.keys.state, str(exc))
            return None
        robot = self.robot
        reason = implausible(
            state,
            robot.limits,
            robot.joint_slice_q,
            robot.joint_slice_v,
            bool(robot.floating_base),
            self.settings.state_bounds,
        )
        if reason is not None:
            self.reject_state(self.keys.state, f"not a physical state: {reason}")
            return None
        return self._accept_state(state, arrival)

    def reject_state(self, source: str, reason: str) -> None:
        """Count a rejected state (undecodable, not physical, from the future, not a state)."""
        self.counts["states_rejected"] += 1
        self.state_rejected = reason
        self.problem = f"state rejected: {reason}"
        self.rejections.rejected(source, self.problem)

    def _accept_state(self, state: RobotState, arrival: float) -> RobotState | None:
        last = self.last_state
        fresh = (
            self.last_state_arrival is not None
            and arrival - self.last_state_arrival <= self.settings.max_state_age
        )
        if last is not None and fresh and state.stamp <= last.stamp:
            # from the past: a replay, a reordering; after a stale spell any stamp re-anchors
            self.counts["states_out_of_order"] += 1
            return None
        if last is not None and fresh and self.last_state_arrival is not None:
            settings = self.settings
            lead = state.stamp - last.stamp
            allowed = settings.max_stamp_jump + settings.max_clock_rate * max(
                0.0, arrival - self.last_state_arrival
            )
            if lead > allowed:
                self.reject_state(
                    self.keys.state,
                    f"stamp {state.stamp:.6g} s jumps {lead:.6g} s ahead of the last state's "
                    f"{last.stamp:.6g} s, more than the {allowed:.3g} s allowed for the time "
                    "between their arrivals",
                )
                return None
        self.counts["states"] += 1
        self.last_state, self.last_state_arrival = state, arrival
        return state

    def offer_pause(self, payload: bytes) -> None:
        """Pause or resume from a pause payload; a malformed one is counted and changes nothing."""
        try:
            paused = decode_pause(payload)
        except PauseError as exc:
            self.counts["pauses_rejected"] = self.counts.get("pauses_rejected", 0) + 1
            self.rejections.rejected(bus.Keys(self.name).pause, f"pause rejected: {exc}")
            return
        if paused == self.paused:
            return
        self.paused = paused
        reason = PAUSED.replace("<robot>", self.name)
        if paused:
            log.info("robot %s: %s", self.name, reason)
        else:
            log.info(
                "robot %s: resumed by an operator; continuing from the measured state", self.name
            )
            if self.problem == reason:
                self.problem = None

    # ------------------------------------------------------------------ outputs

    def rate_hz(self, now: float) -> float:
        """Commands per second over the last second."""
        while self._command_times and now - self._command_times[0] > 1.0:
            self._command_times.popleft()
        return float(len(self._command_times))

    def _extra(self, now: float, arrival: float | None) -> dict[str, Any]:
        extra: dict[str, Any] = dict(self.counts)
        extra["learner_alive"] = self.learner_alive
        extra["paused"] = self.paused
        extra["rate_hz"] = self.rate_hz(now)
        extra["state_source"] = self.state_source
        if arrival is not None:
            extra["state_age_ms"] = 1e3 * (now - arrival)
        if self.tube_prepare_ms is not None:
            extra["tube_prepare_ms"] = self.tube_prepare_ms
        if self.tube_rejected is not None:
            extra["tube_rejected"] = self.tube_rejected
        if self.state_rejected is not None:
            extra["state_rejected"] = self.state_rejected
        return extra

    def _with_problem(self, status: Status) -> Status:
        if status.last_error is None and self.problem is not None:
            return dataclasses.replace(status, last_error=self.problem)
        return status

    def answer(self, state: RobotState, arrival: float) -> tuple[bytes | None, bytes]:
        """Answer a fresh state: one tick, or the braking command when the daemon brakes.

        Brakes (with the reason on the status) while paused, while the current tube's solver
        could not be set up, when the controller raises, and when the guard braked during the
        tick (:meth:`guard`); the outputs are sent through :attr:`emit` when it is set.

        Returns:
            ``(command payload or None, status payload)``.
        """
        if self.controller is None:
            raise DaemonStateError("answer() called without a tube")
        with self.lock:
            if self.paused:
                self.stale = False
                return self._send(*self.brake(state.stamp, PAUSED.replace("<robot>", self.name)))
            if self.failed_tube is not None and self.failed_tube == self.tube_id:
                return self._send(*self.brake(state.stamp, self.problem or "solver set-up failed"))
            if self.stale:
                log.info("states are back; resuming from the measured state")
                self.stale = False
                self.problem = None
        self.busy_since = time.monotonic()
        try:
            stepped = self._step(state)
        except SolverSetupError as exc:
            with self.lock:
                self.busy_since = None
                self.overrun = False
                self.failed_tube = self.tube_id
                self.problem = (
                    f"solver set-up failed for tube {self.tube_id or '(no id)'}: {exc}; "
                    "braking and holding until a new tube"
                )
                log.error("robot %s: %s", self.name, self.problem)
                return self._send(*self.brake(state.stamp, self.problem))
        except ExecutorError as exc:
            with self.lock:
                self.busy_since = None
                self.overrun = False
                self.problem = f"controller failed: {type(exc).__name__}: {exc}"
                log.error(self.problem)
                return self._send(*self.brake(state.stamp, self.problem))
        with self.lock:
            self.busy_since = None
            if self.overrun:  # the guard braked meanwhile: this tick's command is too late
                self.overrun = False
                self._note(self.last_command)
                ms = 1e3 * (time.monotonic() - arrival)
                reason = f"late tick: {ms:.0f} ms from the state to its answer; braking"
                return self._send(*self.brake(state.stamp, reason))
            command, status = self._finish(state, arrival, *stepped)
            if self.problem is not None and not self.problem.startswith("tube rejected"):
                self.problem = None  # reported on this tick's status; control is back
            return self._send(command, status)

    def _send(self, command: bytes | None, status: bytes) -> tuple[bytes | None, bytes]:
        if self.emit is not None:
            self.emit(command, status)
        return command, status

    def guard(self, now: float) -> bool:
        """The guard thread's check: brake when the loop is stuck in a tick (module docstring).

        Returns:
            True when it sent a braking command.
        """
        with self.lock:
            since = self.busy_since
            if since is None or self.controller is None or self.last_command is None:
                return False
            dt = self.settings.dt
            quiet = now - (self.last_command_time or since)
            # the first brake after overrun_after without a command, then one a period (the
            # guard wakes every GUARD_FRACTION dt, so it aims that much early)
            again = (1.0 - GUARD_FRACTION) * dt
            # a tick running half a period is late by the executor's own deadline (10 ms at
            # 50 Hz) and brakes anyway: pre-empting it loses nothing; a shorter one (after a
            # late state) may be quick
            busy = now - since >= 0.5 * dt
            if not busy or quiet < (again if self.overrun else self.settings.overrun):
                return False
            self.overrun = True
            stamp = self.last_state.stamp if self.last_state is not None else 0.0
            # answer the newest state waiting (the robot refuses a command answering an old
            # one), unless it looks like a jump
            waiting = self.peek_stamp() if self.peek_stamp is not None else None
            if waiting is not None and stamp < waiting <= stamp + self.settings.max_stamp_jump:
                stamp = waiting
            reason = (
                f"late tick: the controller has run {1e3 * (now - since):.0f} ms "
                f"(no command for {1e3 * quiet:.0f} ms); braking"
            )
            self._send(*self.brake(stamp, reason, note=False))
            return True

    def control(self, state: RobotState, arrival: float) -> tuple[bytes, bytes]:
        """One tick from a fresh state: (command payload, status payload), sent by the caller.

        Raises:
            ExecutorError: the controller raised (the caller reports it and brakes).
        """
        if self.controller is None:
            raise DaemonStateError("control() called without a tube")
        stepped = self._step(state)
        with self.lock:
            return self._finish(state, arrival, *stepped)

    def _step(self, state: RobotState) -> tuple[float, Command, Status]:
        """The controller's tick: (its start, the command, the status)."""
        if self.controller is None:
            raise DaemonStateError("a tick without a tube")
        start = time.monotonic()
        command, status = self.controller.step(state)
        return start, command, status

    def _finish(
        self, state: RobotState, arrival: float, start: float, command: Command, status: Status
    ) -> tuple[bytes, bytes]:
        """A tick's outputs: the last limit check, the number, the bytes."""
        if self.problem is not None and self.problem.startswith(_CLEARED_BY_CONTROL):
            self.problem = None  # control is back
        if self.last_command is not None:  # the last check, against the command last sent
            v_prev = np.asarray(self.last_command.v_target, dtype=float)
            q, v, _ = safety.enforce_limits(
                self._limits, command.q_target, command.v_target, v_prev, self.settings.dt
            )
            if np.any(v != command.v_target) or np.any(q != command.q_target):
                command = dataclasses.replace(command, q_target=q, v_target=v)
                self._note(command)
        if status.mode == "unreachable":
            self._log_unreachable(status)
        command = self._numbered(command)
        command_bytes = codec.encode_command(command)
        now = time.monotonic()
        self.last_command, self.last_status = command, status
        self._command_times.append(now)
        self.last_command_time = now
        extra = self._extra(start, arrival)
        extra["daemon_ms"] = 1e3 * (now - arrival)
        return command_bytes, self._encode_status(self._with_problem(status), extra)

    def _encode_status(self, status: Status, extra: dict[str, Any]) -> bytes:
        self.sent_status = (status, extra)
        self._log_mode(status)
        return codec.encode_status(status, extra)

    def _log_mode(self, status: Status) -> None:
        """Log a change of mode at INFO with its reason (:func:`mode_change_reason`).

        A mode flickering faster than :data:`MODE_LOG_INTERVAL` (a tool riding the tube's
        boundary) is logged at most once per interval; the line then says how many changes
        came in between, and the log catches up with the current mode within the interval.
        """
        if status.mode == self._logged_mode:
            return
        now = time.monotonic()
        if self._logged_at is not None and now - self._logged_at < MODE_LOG_INTERVAL:
            self._unlogged_changes += 1
            return
        skipped = ""
        if self._unlogged_changes:
            skipped = f" ({self._unlogged_changes} quicker changes not logged)"
        log.info(
            "robot %s: %s -> %s: %s%s",
            self.name,
            self._logged_mode or "start",
            status.mode,
            mode_change_reason(status),
            skipped,
        )
        self._logged_mode, self._logged_at, self._unlogged_changes = status.mode, now, 0

    def _log_unreachable(self, status: Status) -> None:
        """Log, once per tube, that the tool chain cannot reach the tube, and what is out of it.

        The executor holds still and says why on its status (``last_error``); the log gets one
        warning naming the robot, the tube and that reason.
        """
        tube_id = status.tube_id or self.tube_id
        if tube_id in self._unreachable_logged:
            return
        self._unreachable_logged.add(tube_id)
        log.warning(
            "robot %s: tube %s is out of reach, holding still: %s",
            self.name,
            tube_id or "(no id)",
            status.last_error or "unreachable",
        )

    def brake(self, stamp: float, reason: str, note: bool = True) -> tuple[bytes | None, bytes]:
        """A braking command (None before any command) and a ``decelerating`` status.

        The executor's braking rule (:func:`executor.safety.braking_command`) from the last
        command sent: its velocity targets scaled towards zero with one common factor, none
        by more than ``a_max * dt``, and its position targets advanced by the new velocities
        over ``dt``, clipped to the position limits. With ``note`` the controller is told
        (``note_command``); the guard, braking while the controller is in a tick, does not.
        The command's stamp is never older than the last command's (the guard's answers the
        newest state waiting, which the loop may not have taken yet).
        """
        dt = self.settings.dt
        self.problem = reason
        command_bytes = None
        gripper = False
        if self.last_command is not None:
            stamp = max(stamp, self.last_command.stamp)
            v0 = np.asarray(self.last_command.v_target, dtype=float)
            q0 = np.asarray(self.last_command.q_target, dtype=float)
            q1, v1 = safety.braking_command(self._limits, q0, v0, dt)
            q1, v1, _ = safety.enforce_limits(self._limits, q1, v1, v0, dt)
            gripper = bool(self.last_command.gripper_closed)
            command = self._numbered(
                Command(stamp=stamp, q_target=q1, v_target=v1, gripper_closed=gripper)
            )
            self.last_command = command
            if note:
                self._note(command)
            command_bytes = codec.encode_command(command)
            self.last_command_time = time.monotonic()
            self._command_times.append(self.last_command_time)
        status = self._status("decelerating", stamp, gripper)
        now = time.monotonic()
        return command_bytes, self._encode_status(status, self._extra(now, self.last_state_arrival))

    def _numbered(self, command: Command) -> Command:
        """``command`` with the next sequence number of this run (:attr:`epoch`)."""
        self.seq += 1
        return dataclasses.replace(command, seq=self.seq, epoch=self.epoch)

    def _note(self, command: Command | None) -> None:
        """Tell the controller which command was sent instead of its own."""
        note = getattr(self.controller, "note_command", None)
        if note is not None and command is not None:
            note(command)

    def _status(self, mode: Any, stamp: float, gripper: bool) -> Status:
        last = self.last_status
        return Status(
            stamp=stamp,
            mode=mode,
            tube_id=self.tube_id,
            progress=0.0 if last is None else last.progress,
            step=0.0 if last is None else last.step,
            mahalanobis=math.nan if last is None else last.mahalanobis,
            inside=False if last is None else last.inside,
            slack=0.0 if last is None else last.slack,
            solve_time_ms=0.0,
            iterations=0,
            last_error=self.problem,
            gripper_closed=gripper,
        )

    def idle_status(self, stamp: float) -> bytes:
        """The status while there is no tube or no state yet."""
        if self.controller is None:
            why = self.problem or "waiting for a tube"
        else:
            why = self.problem or "waiting for the robot's state"
        status = dataclasses.replace(self._status("idle", stamp, False), last_error=why)
        return self._encode_status(status, self._extra(time.monotonic(), self.last_state_arrival))


class DaemonStateError(PftError):
    """The daemon was driven out of order (a programming error of its caller)."""


class TubeRejected(PftError):
    """A tube payload was not accepted (the message says why)."""


def run_daemon(
    options: bus.BusOptions,
    settings: DaemonSettings,
    exec_config: Any = None,
    stop: bus.StopFlag | None = None,
    factory: ControllerFactory | None = None,
    robot: Any = None,
    recording: Any = None,
) -> int:
    """Run the executor daemon on the bus until stopped.

    Args:
        options: how to join the bus.
        settings: daemon settings.
        exec_config: the :class:`executor.config.ExecutorConfig` (default: its defaults with
            ``dt = settings.dt``).
        stop: the stop flag (SIGTERM/SIGINT installed when None).
        factory: controller factory (default: the MPC executor); benchmarks pass a
            controller without the solve to measure the bus alone.
        robot: the robot model (default: :func:`robot_models.load` of ``settings.robot``);
            its ``name`` is the key chunk.
        recording: a :class:`pft.recording.topics.BusRecorder` (see
            :attr:`DaemonCore.recording`), or None.

    Returns:
        Exit status 0.
    """
    import robot_models

    flag = stop if stop is not None else bus.StopFlag().install()
    if exec_config is None and factory is None:
        from executor.config import ExecutorConfig

        exec_config = ExecutorConfig(dt=settings.dt)
    model = robot if robot is not None else robot_models.load(settings.robot)
    core = DaemonCore(model, settings, factory, exec_config)
    core.recording = recording
    keys = core.keys
    log.info(
        "executor for %s (from %s) on %s",
        core.name,
        getattr(model, "source", None) or settings.robot,
        keys.topic("state").rsplit("/", 1)[0] + "/*",
    )
    wake = threading.Event()
    state_slot = Inbox(wake)
    pause_slot = Slot(wake)
    source = TubeSource(options, keys.tube, settings.tube_query_timeout, recording is not None)
    with bus.open_session(options) as session:
        subs = [session.declare_subscriber(bus.Keys(core.name).pause, pause_slot.on_sample)]
        ros = None
        if settings.ros2 is None:
            subs.append(session.declare_subscriber(keys.state, state_slot.on_sample))
        else:  # the state comes from ROS 2 instead
            ros = _ExecutorRos2(session, core, settings.ros2, state_slot)
        command_pub = bus.declare_stream_publisher(session, keys.command, codec.COMMAND_ENCODING)
        status_pub = session.declare_publisher(
            keys.status, encoding=zenoh.Encoding(codec.STATUS_ENCODING)
        )
        out = _Outputs(core, command_pub, status_pub, ros)

        def on_alive(sample: zenoh.Sample) -> None:
            core.learner_alive = sample.kind == zenoh.SampleKind.PUT

        subs.append(
            session.liveliness().declare_subscriber(keys.alive("learner"), on_alive, history=True)
        )
        tokens: list[zenoh.LivelinessToken] = []

        def announce() -> None:  # alive once the tubes are subscribed to
            tokens.append(session.liveliness().declare_token(keys.alive("executor")))

        try:
            _loop(core, settings, flag, wake, state_slot, out, source, pause_slot, announce)
        finally:
            if ros is not None:
                ros.close()
            for token in tokens:
                token.undeclare()
            for sub in subs:
                sub.undeclare()
    log.info("executor stopped")
    return 0


def _loop(
    core: DaemonCore,
    settings: DaemonSettings,
    flag: bus.StopFlag,
    wake: threading.Event,
    state_slot: Inbox,
    out: _Outputs,
    source: TubeSource,
    pause_slot: Slot | None = None,
    announce: Callable[[], None] | None = None,
) -> None:
    next_idle = time.monotonic()
    next_brake = time.monotonic()
    ready: list[tuple[PreparedTube, Controller | None]] = []
    ready_lock = threading.Lock()
    building = threading.Lock()

    def on_ready(prepared: PreparedTube) -> None:  # the preparer's thread, never the loop
        controller = None
        if prepared.data is not None and core.controller is None:
            with building:  # the first tube's controller is built here, off the loop
                if core.controller is None:
                    controller, error = core.build_controller(prepared)
                    if controller is None:
                        prepared = dataclasses.replace(prepared, data=None, error=error)
        with ready_lock:
            ready.append((prepared, controller))
        wake.set()

    def guard() -> None:  # brakes when the loop is stuck in a tick
        period = min(POLL_PERIOD, GUARD_FRACTION * settings.dt)
        while not flag.wait(period):
            core.guard(time.monotonic())

    def on_record(payload: bytes) -> None:
        if core.recording is not None:
            core.recording.tube(payload)

    core.emit = out.send
    core.peek_stamp = state_slot.newest_stamp
    sys.setswitchinterval(SWITCH_INTERVAL)
    # the preparer process subscribes to the tubes and asks the learner's queryable itself:
    # this process never receives a tube's bytes, only the prepared data
    preparer = TubePreparer(
        on_ready, settings.min_tube_interval, source=source, on_record=on_record
    )
    if not preparer.wait_ready(PREPARER_START):
        log.error("the tube preparer process did not start within %.0f s", PREPARER_START)
    if announce is not None:
        announce()
    guard_thread = threading.Thread(target=guard, name="pft-tick-guard", daemon=True)
    guard_thread.start()
    gc.collect()
    gc.freeze()  # the model, the solver, the modules: no full collection walks them again
    try:
        while not flag.is_set():
            wake.clear()
            with ready_lock:
                results, ready[:] = list(ready), []
            for prepared, controller in results:
                first = core.controller is None
                core.busy_since = time.monotonic()
                try:
                    core.offer_prepared(prepared, controller)
                finally:
                    core.busy_since = None
                if first and core.controller is not None:
                    gc.collect()
                    gc.freeze()
            pause = None if pause_slot is None else pause_slot.take()
            if pause is not None:
                core.offer_pause(pause[0])
            fresh = None
            state = None
            if out.ros is not None:
                out.ros.take_rejections()
            for payload, arrival in state_slot.take_all():
                decoded = core.offer_state(payload, arrival)
                if decoded is not None:
                    fresh, state = (payload, arrival), decoded
            now = time.monotonic()
            if fresh is not None and state is not None and core.controller is not None:
                core.answer(state, fresh[1])
                next_brake = time.monotonic() + settings.dt
            elif core.last_state_arrival is not None and core.controller is not None:
                age = now - core.last_state_arrival
                if age > settings.max_state_age and now >= next_brake:
                    stamp = core.last_state.stamp if core.last_state is not None else 0.0
                    reason = (
                        f"state stale: newest is {1e3 * age:.0f} ms old "
                        f"(limit {1e3 * settings.max_state_age:.0f} ms); decelerating"
                    )
                    with core.lock:
                        if not core.stale:
                            log.warning(reason)
                            core.stale = True
                        core._send(*core.brake(stamp, reason))
                    next_brake = now + settings.dt
            if (core.controller is None or core.last_state_arrival is None) and now >= next_idle:
                stamp = core.last_state.stamp if core.last_state is not None else 0.0
                with core.lock:
                    out.status(core.idle_status(stamp))
                next_idle = now + settings.idle_status_period
            core.rejections.flush(now)
            wake.wait(POLL_PERIOD)
    finally:
        preparer.close()
        core.emit = None
        core.peek_stamp = None
    core.rejections.flush(final=True)


class _Outputs:
    """Where the loop's command and status bytes go: pft's keys, and ROS 2 when enabled.

    ``command`` and ``status`` are called right after :class:`DaemonCore` made the bytes, so
    :attr:`DaemonCore.last_command` and :attr:`DaemonCore.sent_status` are what was sent.
    """

    def __init__(
        self,
        core: DaemonCore,
        command_pub: zenoh.Publisher,
        status_pub: zenoh.Publisher,
        ros: _ExecutorRos2 | None,
    ) -> None:
        self.core = core
        self.command_pub = command_pub
        self.status_pub = status_pub
        self.ros = ros

    def command(self, data: bytes) -> None:
        """Put a command on ``pft/<robot>/command`` (and as ROS 2 messages)."""
        self.command_pub.put(data)
        if self.core.recording is not None:
            self.core.recording.command(data)
        if self.ros is not None and self.core.last_command is not None:
            self.ros.publish_command(self.core.last_command)

    def send(self, command: bytes | None, status: bytes) -> None:
        """Put a command (unless None), then a status."""
        if command is not None:
            self.command(command)
        self.status(status)

    def status(self, data: bytes) -> None:
        """Put a status on ``pft/<robot>/status`` (and as ROS 2 diagnostics)."""
        self.status_pub.put(data)
        if self.core.recording is not None:
            self.core.recording.status(data)
        if self.ros is not None and self.core.sent_status is not None:
            self.ros.publish_status(*self.core.sent_status)


class _ExecutorRos2:
    """The daemon's ROS 2 side: joint states (+ odometry) in; command, gripper, diagnostics out.

    The state callbacks (Zenoh's threads) turn a ``JointState`` (with the ``Odometry`` of
    the same stamp, or else the newest, for a floating base) into pft's state bytes and
    append them to the state inbox like a ``pft/<robot>/state`` sample, so the loop is the
    same for both; a message that is no state of the robot is queued as a rejection the loop
    counts (:meth:`take_rejections`).
    """

    def __init__(
        self, session: zenoh.Session, core: DaemonCore, ros2: Ros2Settings, inbox: Inbox
    ) -> None:
        from pft.ros2 import messages, topics, wire

        self._m = messages
        self.core = core
        self.ros2 = ros2
        self.inbox = inbox
        robot = core.robot
        self.names = tuple(robot.limits.names)
        self.floating = bool(robot.floating_base)
        self._odoms: collections.deque[Any] = collections.deque(maxlen=16)
        self._waiting_logged = False
        self._rejections: collections.deque[tuple[str, str]] = collections.deque(maxlen=256)
        self.node = wire.Ros2Node(session, "pft_executor", ros2.domain, ros2.namespace)
        self.state_sub = self.node.subscriber(
            topics.JOINT_STATES,
            messages.JOINT_STATE,
            self._on_joint_state,
            on_reject=lambda why: self._rejections.append((self.state_sub.fqn, why)),
        )
        self.odom_sub = None
        if self.floating:
            self.odom_sub = self.node.subscriber(
                topics.ODOM,
                messages.ODOMETRY,
                self._on_odom,
                on_reject=lambda why: self._rejections.append((topics.ODOM, why)),
            )
        self._odom_topic = self.odom_sub.fqn if self.odom_sub is not None else topics.ODOM
        self.command_pub = self.node.publisher(ros2.command_topic_name, ros2.command_type)
        self.gripper_pub = self.node.publisher(topics.GRIPPER, messages.BOOL)
        self.diag_pub = self.node.publisher(topics.DIAGNOSTICS, messages.DIAGNOSTIC_ARRAY)
        log.info(
            "ROS 2 node %s (domain %d): state from %s%s, command on %s (%s)",
            self.node.name,
            ros2.domain,
            self.state_sub.fqn,
            f" and {self.odom_sub.fqn}" if self.odom_sub is not None else "",
            self.command_pub.fqn,
            ros2.command_type,
        )

    def _on_odom(self, msg: Any, info: Any) -> None:
        self._odoms.append(msg)

    def _odom_for(self, stamp: Any) -> Any:
        """The odometry of the same stamp as a joint state if it came, else the newest."""
        odoms = list(self._odoms)
        for odom in reversed(odoms):
            if odom.header.stamp == stamp:
                return odom
        return odoms[-1] if odoms else None

    def _on_joint_state(self, msg: Any, info: Any) -> None:
        arrival = time.monotonic()
        odom = self._odom_for(msg.header.stamp) if self.floating else None
        if self.floating and odom is None:  # not yet a state: wait for the base's odometry
            if not self._waiting_logged:
                self._waiting_logged = True
                log.info("joint states arrive; waiting for odometry on %s", self._odom_topic)
            return
        try:
            state = self._m.robot_state(msg, self.names, self.floating, odom)
            data = codec.encode_state(state)
        except (self._m.MessageError, ExecutorError, codec.CodecError) as exc:
            self._rejections.append((self.state_sub.fqn, str(exc)))
            return
        self.inbox.put(data, arrival)

    def take_rejections(self) -> None:
        """Count, in the loop's thread, the ROS 2 states the callbacks could not read."""
        while self._rejections:
            source, reason = self._rejections.popleft()
            self.core.reject_state(source, reason)

    def publish_command(self, command: Command) -> None:
        """The command as the chosen ROS 2 message, and the gripper as a ``Bool`` before it."""
        m = self._m
        self.gripper_pub.publish(m.gripper_bool(command.gripper_closed))
        if self.ros2.command == "trajectory":
            msg = m.joint_trajectory(command, self.names, self.core.settings.dt)
        else:
            kind = "position" if self.ros2.command == "position" else "velocity"
            msg = m.float64_multi_array(command, kind)
        self.command_pub.publish(msg)

    def publish_status(self, status: Status, extra: dict[str, Any]) -> None:
        """The status as a ``DiagnosticArray``."""
        self.diag_pub.publish(self._m.diagnostic_array(status, self.core.name, extra))

    def close(self) -> None:
        """Undeclare the node, its publishers, subscribers and tokens."""
        self.node.close()
