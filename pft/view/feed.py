"""The view's side of the bus: what it reads (newest only) and what it sends, like any client.

:class:`Feed` subscribes to a robot's ``state``, ``status``, ``tube`` and ``sim`` keys and to
its liveliness tokens ``pft/alive/<robot>/*``. The callbacks run on Zenoh's threads and do
only what is cheap there: a state or a status is checked for size and decoded
(:func:`pft.codec.decode_state`, :func:`pft.codec.decode_status`) and kept as the newest; a
tube is kept as bytes (parsing 100 kB of JSON belongs to the reader's thread); the sim's facts
are parsed. Nothing queues: a reader that is slower than the state rate sees the newest state
and skips the rest (counted in :attr:`Snapshot.states`). At start the feed asks the learner's
queryable for the current tube and the simulator's for its facts, so a view started late
shows them at once.

What it sends, on the same keys every other client uses: an environment
(``pft/<robot>/environment``), a push (``pft/<robot>/disturb``), a pause or a resume
(``pft/<robot>/pause``), a tube (``pft/<robot>/tube``), and a query for the tube of another
demonstration set (``pft/<robot>/tube?label=NAME``).
"""

from __future__ import annotations

import json
import logging
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import zenoh

from executor.state import RobotState
from pft import bus, codec
from pft.errors import PftError
from pft.services.executor import encode_pause
from pft.sim import disturbance

log = logging.getLogger("pft.view")

TUBE_ENCODING = "application/json;pft.tube/1"
"""Zenoh encoding of a tube payload (that of the learner service)."""


@dataclass(frozen=True)
class Snapshot:
    """The newest of everything the feed received, with counters to tell what is new.

    Attributes:
        state: the newest robot state, or None.
        state_seq: states received so far (a reader that saw ``k`` has missed
            ``state_seq - k - 1`` when it takes the next).
        state_arrival: ``time.monotonic()`` when the newest state arrived [s] (0: never).
        status: the newest executor status, or None.
        status_seq: statuses received so far.
        tube: the newest tube payload (JSON bytes), or None.
        tube_seq: tubes received so far.
        sim: the simulator's newest facts (``pft.sim/1``), or None.
        sim_seq: facts received so far.
        alive: the roles whose liveliness token ``pft/alive/<robot>/<role>`` is declared.
        rejected: payloads refused, by topic (too large, or not decodable).
    """

    state: RobotState | None = None
    state_seq: int = 0
    state_arrival: float = 0.0
    status: codec.StatusMessage | None = None
    status_seq: int = 0
    tube: bytes | None = None
    tube_seq: int = 0
    sim: dict[str, Any] | None = None
    sim_seq: int = 0
    alive: frozenset[str] = frozenset()
    rejected: dict[str, int] = field(default_factory=dict)


class Feed:
    """A robot's keys on an open session: the newest values in, the controls out.

    Args:
        session: an open Zenoh session.
        robot: the robot's name (the key chunk).
        nq: the robot model's configuration size (states of another size are refused), or
            None to accept any.
        nv: the velocity size, or None.
        on_status: called on Zenoh's thread with each decoded status (keep it cheap).
        query: ask the learner for the current tube and the simulator for its facts at start.
    """

    def __init__(
        self,
        session: zenoh.Session,
        robot: str,
        nq: int | None = None,
        nv: int | None = None,
        on_status: Callable[[codec.StatusMessage], None] | None = None,
        query: bool = True,
    ) -> None:
        self.session = session
        self.keys = bus.Keys(robot)
        self.nq, self.nv = nq, nv
        self._on_status = on_status
        self._lock = threading.Lock()
        self._snap = Snapshot()
        self._alive: set[str] = set()
        self._rejected: dict[str, int] = {}
        k = self.keys
        self._subs: list[Any] = [
            session.declare_subscriber(k.state, self._on_state),
            session.declare_subscriber(k.status, self._on_status_sample),
            session.declare_subscriber(k.tube, self._on_tube),
            session.declare_subscriber(k.sim, self._on_sim),
            session.liveliness().declare_subscriber(k.alive_all, self._on_alive, history=True),
        ]
        self._pubs = {
            "environment": session.declare_publisher(k.environment),
            "disturb": session.declare_publisher(k.disturb),
            "pause": session.declare_publisher(bus.Keys(robot).pause),
            "tube": session.declare_publisher(k.tube, encoding=zenoh.Encoding(TUBE_ENCODING)),
        }
        if query:
            session.get(k.tube, handler=self._on_reply(self._on_tube), timeout=3.0)
            session.get(k.sim, handler=self._on_reply(self._on_sim), timeout=3.0)

    # ------------------------------------------------------------------ callbacks

    def _reject(self, topic: str, reason: str) -> None:
        with self._lock:
            self._rejected[topic] = self._rejected.get(topic, 0) + 1
            first = self._rejected[topic] == 1
        if first:
            log.warning("%s rejected: %s", topic, reason)

    def _update(self, **changes: Any) -> None:
        with self._lock:
            snap = self._snap
            values = {name: getattr(snap, name) for name in snap.__dataclass_fields__}
            values.update(changes)
            values["alive"] = frozenset(self._alive)
            values["rejected"] = dict(self._rejected)
            self._snap = Snapshot(**values)

    def _on_state(self, sample: zenoh.Sample) -> None:
        arrival = time.monotonic()
        data = sample.payload.to_bytes()
        try:
            bus.check_payload_size("state", len(data))
            state = codec.decode_state(data, nq=self.nq, nv=self.nv)
        except (codec.CodecError, bus.PayloadTooLarge) as exc:
            self._reject("state", str(exc))
            return
        with self._lock:
            seq = self._snap.state_seq + 1
        self._update(state=state, state_seq=seq, state_arrival=arrival)

    def _on_status_sample(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            bus.check_payload_size("status", len(data))
            message = codec.decode_status(data)
        except (codec.CodecError, bus.PayloadTooLarge) as exc:
            self._reject("status", str(exc))
            return
        with self._lock:
            seq = self._snap.status_seq + 1
        self._update(status=message, status_seq=seq)
        if self._on_status is not None:
            self._on_status(message)

    def _on_tube(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            bus.check_payload_size("tube", len(data))
        except bus.PayloadTooLarge as exc:
            self._reject("tube", str(exc))
            return
        with self._lock:
            if self._snap.tube == data:
                return  # the same tube again (a put and a query's reply)
            seq = self._snap.tube_seq + 1
        self._update(tube=data, tube_seq=seq)

    def _on_sim(self, sample: zenoh.Sample) -> None:
        data = sample.payload.to_bytes()
        try:
            bus.check_payload_size("sim", len(data))
            facts = json.loads(data)
            if not isinstance(facts, dict):
                raise ValueError("not a JSON object")
        except (bus.PayloadTooLarge, ValueError, UnicodeDecodeError) as exc:
            self._reject("sim", str(exc))
            return
        with self._lock:
            seq = self._snap.sim_seq + 1
        self._update(sim=facts, sim_seq=seq)

    def _on_alive(self, sample: zenoh.Sample) -> None:
        role = str(sample.key_expr).rsplit("/", 1)[-1]
        with self._lock:
            if sample.kind == zenoh.SampleKind.PUT:
                self._alive.add(role)
            else:
                self._alive.discard(role)
        self._update()

    @staticmethod
    def _on_reply(handler: Callable[[zenoh.Sample], None]) -> Callable[[zenoh.Reply], None]:
        def on_reply(reply: zenoh.Reply) -> None:
            if reply.ok is not None:
                handler(reply.ok)

        return on_reply

    # ------------------------------------------------------------------ reading

    def snapshot(self) -> Snapshot:
        """The newest of everything (an immutable value; take one per frame)."""
        with self._lock:
            return self._snap

    # ------------------------------------------------------------------ sending

    def send_environment(self, payload: bytes) -> None:
        """Put an environment (JSON bytes, already validated) on ``pft/<robot>/environment``."""
        bus.check_payload_size("environment", len(payload))
        self._pubs["environment"].put(payload)

    def send_push(self, push: disturbance.Disturbance) -> None:
        """Put a push on ``pft/<robot>/disturb``."""
        self._pubs["disturb"].put(disturbance.encode(push))

    def send_pause(self, paused: bool) -> None:
        """Pause (True) or resume (False) the executor through ``pft/<robot>/pause``."""
        self._pubs["pause"].put(encode_pause(paused))

    def send_tube(self, payload: bytes) -> None:
        """Put a tube (JSON bytes, already validated) on ``pft/<robot>/tube``."""
        bus.check_payload_size("tube", len(payload))
        self._pubs["tube"].put(payload)

    def ask_tube(self, label: str, environment: bytes | None, timeout: float = 30.0) -> bytes:
        """The learner's tube of demonstration set ``label`` for ``environment`` (None: its own).

        Blocks for the learner's answer (it makes the tube): call it off the Zenoh threads.

        Raises:
            ViewError: the learner answered with an error, or nobody answered in ``timeout``.
        """
        selector = f"{self.keys.tube}?label={label}"
        replies = self.session.get(selector, payload=environment, timeout=timeout)
        for reply in replies:
            if reply.ok is not None:
                return bytes(reply.ok.payload.to_bytes())
            if reply.err is not None:
                raise ViewError(f"{selector}: {reply.err.payload.to_string()}")
        raise ViewError(f"{selector}: no answer within {timeout:g} s (is the learner running?)")

    def close(self) -> None:
        """Undeclare every subscriber and publisher (the session stays open)."""
        for sub in self._subs:
            sub.undeclare()
        for pub in self._pubs.values():
            pub.undeclare()
        self._subs.clear()
        self._pubs.clear()


class ViewError(PftError):
    """The view cannot do what was asked (start its server, get a tube, ...)."""
