"""The learner as a service on the bus (``pft learner``).

At start the service reads the demonstration sets of ``DEMOS/`` and identifies the motion
variables of each (Algorithm 2) and the frame of every segment
(:func:`learner.frame_choice.choose_frames`), once, with a progress bar. Then, for the
robot's current environment, it makes the tube of the chosen motion (Algorithm 3) and puts it on
``pft/<robot>/tube``. After that it serves:

- ``pft/<robot>/environment`` (subscriber): a new environment replaces the current one; the
  tube is re-adapted and re-published. The message may carry via-points (its ``"via"``
  member, :mod:`learner.io.environment_request`): the tube is then conditioned on them
  (:mod:`learner.conditioning`). A malformed ``"via"``, or a via-point outside the
  demonstrations' support at its phase, rejects the message with the reason (logged); the
  current tube stays and the service goes on. Only the newest environment is kept while a tube is
  being made, so a burst of scene updates costs one adaptation, not one per message.
- ``pft/<robot>/tube`` (queryable): a ``get`` on the key answers the current tube. The query's
  payload, when present, is an environment: the answer is then the tube for that environment
  (the current one is not changed); its ``"via"`` conditions that tube. Parameter
  ``label=NAME`` picks another motion label of the demonstration sets. Errors (no tube yet,
  unknown label, bad environment or via-points) are error replies.
  An answer that costs a tube computation (a payload, or another label) is served at most
  ``queries_per_environment`` times per environment (:data:`QUERIES_PER_ENVIRONMENT`); the
  next ones get an error reply until a new environment arrives. Answers of the current tube
  are not counted (they cost nothing to make: an executor that restarts always gets one).
  A pending environment is taken before the next queued query, so queries cannot delay it.

Payload bytes are those of :func:`learner.io.tube_file.tube_to_json`, encoding
``application/json;pft.tube/1``. The service declares the liveliness token
``pft/alive/<robot>/learner`` once its first tube is published, so "alive" means "serving".
Subscriber and queryable callbacks only hand data to the service loop; nothing is computed
inside a Zenoh callback. Rejected environments and failed queries reach the log rate-limited
per key (:class:`pft.bus.RejectionLog`): the first of a burst in full, then at most one
summary line a second.

**ROS 2** (``ros2`` settings, ``pft learner --ros2``): the service is also the ROS 2 node
``pft_learner`` and publishes every tube it puts on ``pft/<robot>/tube`` as
``visualization_msgs/msg/MarkerArray`` on ``pft/tube_markers``, latched (transient local,
depth 1: RViz or Foxglove started later still get it): the mean as a line strip, the
covariance ellipsoids every :data:`MARKER_EVERY` steps and the environment's objects
(:func:`pft.ros2.messages.tube_markers`, ``docs/ros2.md``).
"""

from __future__ import annotations

import logging
import sys
import threading
import time
from collections import deque
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Final

import zenoh

from learner.conditioning import ViaPoint
from learner.demonstration import Demonstration, Environment
from learner.errors import DemonstrationError, LearnerError, UnknownLabel
from learner.frames import SegmentFrame
from learner.io.environment_file import read_environment
from learner.io.environment_request import request_from_json
from learner.io.tube_file import tube_to_json
from learner.motion_vars import MotionVariable
from learner.tube import Tube
from pft import bus
from pft.errors import PftError
from pft.ros2.topics import Ros2Settings

TUBE_ENCODING: Final = "application/json;pft.tube/1"
"""Zenoh encoding of a tube payload."""

log = logging.getLogger("pft.learner")

MARKER_EVERY: Final = 5
"""Steps between two covariance ellipsoids of the tube's markers."""

QUERIES_PER_ENVIRONMENT: Final = 16
"""Tube computations a service answers queries with per environment (the default)."""

QUEUED_QUERIES: Final = 256
"""Queries waiting to be served; beyond it the oldest is dropped (its querier gets no reply)."""


class ServiceError(PftError):
    """The learner service cannot start or answer (no sets, unknown label, ...)."""


@dataclass(frozen=True)
class LearnerSettings:
    """How the learner service runs.

    Attributes:
        demos: the demonstration-set root ``DEMOS/`` (one folder per motion label).
        robot: robot name in the key expressions.
        label: the motion whose tube is published; None picks the only set (an error when
            there are several).
        environment: a file with the initial environment, or None to wait for one on
            ``pft/<robot>/environment``.
        progress: show progress bars on stderr while learning.
        ros2: publish the tube's markers on ROS 2, or None for pft's keys only.
        queries_per_environment: query answers that make a tube (a payload or another
            label) served per environment; the next get an error reply (>= 0).
    """

    demos: Path
    robot: str = "athlete"
    label: str | None = None
    environment: Path | None = None
    progress: bool = True
    ros2: Ros2Settings | None = None
    queries_per_environment: int = QUERIES_PER_ENVIRONMENT


class MotionModels:
    """The demonstration sets and the motion variables of each, learned once.

    Args:
        sets: label -> demonstrations.
        variables: label -> motion variables (Algorithm 2), as
            :func:`learner.motion_vars.identify_motion_variables` returns them.
        scales: label -> scene scale L of the set [data units]
            (:func:`learner.motion_vars.scene_scale`).
        frames: label -> the frame of every segment
            (:func:`learner.frame_choice.choose_frames`); a label not in it: the paper's
            ``keys`` on every segment.
    """

    def __init__(
        self,
        sets: Mapping[str, Sequence[Demonstration]],
        variables: Mapping[str, Sequence[MotionVariable]],
        scales: Mapping[str, float],
        frames: Mapping[str, Sequence[SegmentFrame]] | None = None,
    ) -> None:
        self.sets = {k: list(v) for k, v in sets.items()}
        self.variables = {k: list(v) for k, v in variables.items()}
        self.scales = dict(scales)
        self.frames = {k: list(v) for k, v in (frames or {}).items()}

    @property
    def labels(self) -> list[str]:
        """The motion labels, sorted."""
        return sorted(self.sets)

    @classmethod
    def learn(cls, demos: Path, progress: bool = True, label: str | None = None) -> MotionModels:
        """Read ``demos``; identify the motion variables and segment frames of every set.

        A demonstration that looks cut short
        (:func:`learner.io.demo_files.truncation_warnings`) is logged as a warning. With
        ``label``, a set other than ``label`` that cannot be read or whose variables cannot be
        identified is logged and left out (an unused set does not stop the service); the
        set ``label`` itself, and without ``label`` every set, must be good.

        Raises:
            DemonstrationError: a folder or file is malformed (of the set ``label``).
            MotionVariableError: the variables of a set cannot be identified.
        """
        from tqdm import tqdm

        from learner.frame_choice import choose_frames
        from learner.io.demo_files import read_demo_sets, truncation_warnings
        from learner.motion_vars import identify_motion_variables, scene_scale

        unread: dict[str, DemonstrationError] = {}
        sets = read_demo_sets(demos, skipped=unread if label is not None else None)
        if label is not None and label in unread:
            raise unread[label]
        skipped: dict[str, LearnerError] = dict(unread)
        variables = {}
        scales = {}
        frames = {}
        bar = tqdm(
            sets.items(),
            desc="learning motion variables",
            unit="set",
            disable=not progress,
            file=sys.stderr,
        )
        for name, demo_list in bar:
            bar.set_postfix_str(f"{name} ({len(demo_list)} demos)")
            for warning in truncation_warnings(demo_list):
                log.warning("set %s: %s", name, warning)
            try:
                scales[name] = scene_scale(demo_list)
                variables[name] = identify_motion_variables(demo_list, scale=scales[name])
                if len(demo_list) >= 2:
                    frames[name] = choose_frames(demo_list, variables[name], scale=scales[name])
            except LearnerError as error:
                if label is None or name == label:
                    raise
                skipped[name] = error
        for name, problem in sorted(skipped.items()):
            log.warning("set %s left out (not the one served, %s): %s", name, label, problem)
            sets.pop(name, None)
            scales.pop(name, None)
            frames.pop(name, None)
        return cls(sets, variables, scales, frames)

    def tube(
        self,
        label: str,
        env: Environment,
        via: Sequence[ViaPoint] = (),
        source: str = "via",
    ) -> Tube:
        """The tube of ``label`` for ``env``, conditioned on ``via`` when given.

        Algorithm 3 in the label's segment frames, then
        :func:`learner.conditioning.condition_build`.

        Args:
            label: the motion label.
            env: the new environment.
            via: via-points the tube must pass (empty: none).
            source: names the via-points in messages (``<source>[i]``).

        Raises:
            UnknownLabel: ``label`` is not a demonstration set.
            TubeConstructionError: the tube cannot be made for ``env``, or a via-point is
                outside the demonstrations' support
                (:func:`learner.conditioning.check_support`) or contradicts another.
        """
        from learner.conditioning import check_support, condition_build
        from learner.construction import build_pft

        if label not in self.sets:
            raise UnknownLabel(label, self.labels, what="motion label")
        build = build_pft(
            self.sets[label],
            env,
            self.variables[label],
            scale=self.scales[label],
            label=label,
            frames=self.frames.get(label),
        )
        if not via:
            return build.tube
        names = [f"{source}[{i}]" for i in range(len(via))]
        check_support(build.tube, via, names)
        return condition_build(build, via).tube


class _Inbox:
    """Environments and queries handed from the callbacks to the service loop."""

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._environment: bytes | None = None
        self.queries: deque[zenoh.Query] = deque(maxlen=QUEUED_QUERIES)
        self.wake = threading.Event()

    def on_environment(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        with self._lock:
            self._environment = data
        self.wake.set()

    def on_query(self, query: zenoh.Query) -> None:
        self.queries.append(query)
        self.wake.set()

    def has_environment(self) -> bool:
        """Whether an environment waits to be taken."""
        with self._lock:
            return self._environment is not None

    def take_environment(self) -> bytes | None:
        with self._lock:
            data, self._environment = self._environment, None
        return data


class LearnerService:
    """The service's state: the models, the current environment and its tube.

    Args:
        models: the learned motion models.
        settings: the service settings.
    """

    def __init__(self, models: MotionModels, settings: LearnerSettings) -> None:
        self.models = models
        self.settings = settings
        if settings.label is None:
            if len(models.labels) != 1:
                raise ServiceError(
                    f"{settings.demos} holds {len(models.labels)} motion labels "
                    f"({', '.join(models.labels)}); choose one with --label"
                )
            self.label = models.labels[0]
        else:
            if settings.label not in models.sets:
                raise UnknownLabel(settings.label, models.labels, what="motion label")
            self.label = settings.label
        self.environment: Environment | None = None
        self.tube: Tube | None = None
        self.tube_bytes: bytes | None = None
        self.adaptations = 0
        if settings.queries_per_environment < 0:
            raise ServiceError(
                "queries_per_environment: expected 0 or more, got "
                f"{settings.queries_per_environment}"
            )
        self.computed_answers = 0
        """Queries that asked for a tube computation since the current environment was taken
        (also those whose computation failed)."""
        self.refused_queries = 0
        """Queries refused because the budget of the environment was spent (in total)."""
        self.last_error: str | None = None
        self.keys = bus.Keys(settings.robot)
        self.rejections = bus.RejectionLog(log)
        """The log lines of rejected environments and failed queries, limited per key."""

    def adapt(self, env: Environment, via: Sequence[ViaPoint] = (), source: str = "via") -> bytes:
        """Make the tube for ``env`` (conditioned on ``via``), make it current; its payload.

        Raises:
            LearnerError: the tube cannot be made (the current tube is kept).
        """
        t0 = time.perf_counter()
        tube = self.models.tube(self.label, env, via, source)
        data = tube_to_json(tube)
        bus.check_payload_size("tube", len(data))
        self.environment, self.tube, self.tube_bytes = env, tube, data
        self.adaptations += 1
        self.computed_answers = 0
        log.info(
            "tube %s for %s: %d steps of %.3f s, %d bytes, %d via-points, made in %.2f s",
            tube.id(),
            self.label,
            tube.n_steps,
            tube.dt,
            len(data),
            len(via),
            time.perf_counter() - t0,
        )
        return data

    def on_environment(self, payload: bytes) -> bytes | None:
        """Adapt to an environment payload; returns the new tube payload, or None on error."""
        try:
            bus.check_payload_size("environment", len(payload))
            request = request_from_json(payload, self.keys.environment)
            return self.adapt(request.environment, request.via, f"{self.keys.environment}: via")
        except (LearnerError, PftError) as exc:
            self.last_error = str(exc)
            reason = f"environment rejected, the current tube stays: {exc}"
            self.rejections.rejected(self.keys.environment, reason, logging.ERROR)
            return None

    def answer(self, label: str | None, payload: bytes | None) -> bytes:
        """The tube payload a query asks for.

        Args:
            label: the motion label (None: the service's).
            payload: an environment payload (None or empty: the current environment).

        Raises:
            LearnerError, ServiceError: no tube yet, unknown label, bad environment, or no
                tube possible.
        """
        wanted = self.label if label is None else label
        if not payload and wanted == self.label:
            if self.tube_bytes is None:
                raise ServiceError("no tube yet: no environment has been received")
            return self.tube_bytes
        budget = self.settings.queries_per_environment
        if self.computed_answers >= budget:
            self.refused_queries += 1
            raise ServiceError(
                f"query refused: the {budget} tube computations of queries for this environment "
                "are spent; ask again after the next environment"
            )
        self.computed_answers += 1
        if not payload:
            if self.environment is None:
                raise ServiceError("no environment yet to make a tube for")
            return tube_to_json(self.models.tube(wanted, self.environment))
        bus.check_payload_size("environment", len(payload))
        request = request_from_json(payload, "query payload")
        return tube_to_json(
            self.models.tube(wanted, request.environment, request.via, "query payload: via")
        )


def _serve_query(service: LearnerService, key: str, query: zenoh.Query) -> None:
    label = query.parameters.get("label")
    payload = query.payload.to_bytes() if query.payload is not None else None
    try:
        data = service.answer(label, payload)
    except (LearnerError, PftError) as exc:
        query.reply_err(str(exc))
        reason = f"query {query.selector} answered with an error: {exc}"
        service.rejections.rejected(f"queries on {key}", reason)
    else:
        query.reply(key, data, encoding=zenoh.Encoding(TUBE_ENCODING))
    finally:
        query.drop()


FIRST_PUT_WAIT: Final = 2.0
"""How long the first tube waits for a subscriber to be known before it is put anyway [s]."""


def _matching(publisher: zenoh.Publisher) -> bool:
    """Whether a subscriber of the publisher's key is known (zenoh's stub says bool)."""
    status: Any = publisher.matching_status
    return bool(status.matching)


def run_learner(
    options: bus.BusOptions,
    settings: LearnerSettings,
    stop: bus.StopFlag | None = None,
    recording: Any = None,
) -> int:
    """Learn once, then serve tubes on the bus until stopped.

    Args:
        options: how to join the bus.
        settings: the service settings.
        stop: the stop flag (SIGTERM/SIGINT installed when None).
        recording: a :class:`pft.recording.topics.BusRecorder` that gets every tube put
            and every environment taken, or None.

    Returns:
        Exit status 0.

    Raises:
        LearnerError: the demonstrations or the initial environment are malformed.
    """
    flag = stop if stop is not None else bus.StopFlag().install()
    keys = bus.Keys(settings.robot)
    initial = read_environment(settings.environment) if settings.environment else None
    log.info("learning the motion models of %s", settings.demos)
    try:
        with flag.interrupting():
            models = MotionModels.learn(
                settings.demos, progress=settings.progress, label=settings.label
            )
            service = LearnerService(models, settings)
            first = service.adapt(initial) if initial is not None else None
    except bus.Interrupted:
        log.info("stopped while learning")
        return 0
    inbox = _Inbox()
    with bus.open_session(options) as session:
        sub = session.declare_subscriber(keys.environment, inbox.on_environment)
        queryable = session.declare_queryable(keys.tube, inbox.on_query)
        publisher = session.declare_publisher(keys.tube, encoding=zenoh.Encoding(TUBE_ENCODING))
        token: zenoh.LivelinessToken | None = None
        markers = None if settings.ros2 is None else _TubeMarkers(session, settings.ros2)
        try:
            if first is not None:
                # a client's put goes where the router's subscriptions are known to be: right
                # after the session opens that may not be known yet, and the one put of the
                # first tube was lost to a subscriber that was there (the demo's recording)
                deadline = time.monotonic() + FIRST_PUT_WAIT
                while not _matching(publisher) and time.monotonic() < deadline:
                    if flag.is_set():
                        break
                    time.sleep(0.01)
                publisher.put(first)
                if recording is not None:
                    recording.tube(first)
                if markers is not None and service.tube is not None:
                    markers.publish(service.tube)
            else:
                log.info("waiting for an environment on %s", keys.environment)
            while not flag.is_set():
                inbox.wake.clear()
                if service.tube is not None and token is None:
                    token = session.liveliness().declare_token(keys.alive("learner"))
                data = inbox.take_environment()
                if data is not None:
                    if recording is not None:
                        recording.environment(data)
                    tube = service.on_environment(data)
                    if tube is not None:
                        publisher.put(tube)
                        if recording is not None:
                            recording.tube(tube)
                        if markers is not None and service.tube is not None:
                            markers.publish(service.tube)
                # one query at a time, and none while an environment waits: it comes first
                while inbox.queries and not flag.is_set() and not inbox.has_environment():
                    _serve_query(service, keys.tube, inbox.queries.popleft())
                service.rejections.flush()
                inbox.wake.wait(0.1)
            service.rejections.flush(final=True)
        finally:
            if markers is not None:
                markers.close()
            if token is not None:
                token.undeclare()
            queryable.undeclare()
            sub.undeclare()
    return 0


class _TubeMarkers:
    """The learner's ROS 2 side: the tube as a latched ``MarkerArray`` on ``pft/tube_markers``."""

    def __init__(self, session: zenoh.Session, ros2: Ros2Settings) -> None:
        from pft.ros2 import messages, topics, wire

        self._m = messages
        self.node = wire.Ros2Node(session, "pft_learner", ros2.domain, ros2.namespace)
        self.pub = self.node.publisher(topics.TUBE_MARKERS, messages.MARKER_ARRAY, wire.LATCHED_QOS)
        log.info("ROS 2 node %s: tube markers on %s (latched)", self.node.name, self.pub.fqn)

    def publish(self, tube: Tube) -> None:
        """Publish the markers of ``tube`` (replacing the last ones for late joiners)."""
        self.pub.publish(self._m.tube_markers(tube, every=MARKER_EVERY))

    def close(self) -> None:
        """Undeclare the node, its publisher and tokens."""
        self.node.close()
