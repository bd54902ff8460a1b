"""Wire formats of the executor's Zenoh payloads: state, command (binary) and status (JSON).

State and command travel at the control rate (50 Hz for ATHLETE), so they use a compact,
fixed little-endian binary layout: decoding a 36-joint state is a header unpack and two
``numpy.frombuffer`` views, several times cheaper than parsing the same numbers as JSON
(``benchmarks/bench_zenoh.py`` measures both side by side). Status is read by people and
dashboards and carries strings, so it is JSON.

Every decoder checks the layout (magic, version, sizes), the finiteness of every number and,
when the caller knows the robot, the vector lengths; a bad payload raises :class:`CodecError`
(a subclass of :class:`pft.errors.PftError`) naming the payload and the field.

**State** ``pft.state/1`` (Zenoh encoding ``application/octet-stream;pft.state/1``)::

    offset size type     field
    0      4    bytes    magic b"PFTs"
    4      2    uint16   version (1)
    6      2    uint16   reserved, 0
    8      8    float64  stamp [s]
    16     2    uint16   nq
    18     2    uint16   nv
    20     4    uint32   reserved, 0
    24     8*nq float64  q: configuration (floating base: x, y, z [m], qx, qy, qz, qw, joints [rad])
    ..     8*nv float64  v: velocity (floating base: linear [m/s], angular [rad/s], joints [rad/s])

ATHLETE (nq 43, nv 42): 704 bytes.

**Command** ``pft.command/2`` (``application/octet-stream;pft.command/2``)::

    offset size type     field
    0      4    bytes    magic b"PFTc"
    4      2    uint16   version (2)
    6      2    uint16   n_joints
    8      8    float64  stamp [s] (of the state it answers)
    16     8    uint64   seq: the sender's sequence number (1, 2, ...; 0: unnumbered)
    24     4    uint32   epoch: the sender's run (drawn at its start; 0 with seq 0)
    28     1    uint8    gripper_closed (0 or 1)
    29     3    bytes    reserved, 0
    32     8*n  float64  q_target [rad], in the order of robot.limits.names
    ..     8*n  float64  v_target [rad/s]

ATHLETE (36 joints): 608 bytes. The sequence number and epoch let a robot refuse a replayed or
reordered command (:mod:`pft.services.robot`). Version 1 (no ``seq``/``epoch``: ``n_joints``
at 16, ``gripper_closed`` at 18, the arrays at 24) is still decoded, as an unnumbered command
(``seq`` 0), which a robot does not apply.

**Status** ``pft.status/1`` (``application/json;pft.status/1``): a JSON object with
``"schema": "pft.status/1"`` and the fields of :class:`executor.state.Status` (``stamp`` [s],
``mode`` one of :data:`executor.state.MODES`, ``tube_id``, ``progress`` in [0, 1], ``step``,
``mahalanobis`` (null when not yet known), ``inside``, ``slack``, ``solve_time_ms``,
``iterations``, ``last_error`` (string or null), ``gripper_closed``, ``tick_time_ms``), plus
``"extra"``: an object of daemon facts (e.g. ``{"state_age_ms": 12.0}``), possibly empty.
The reader parses it with :func:`learner.io.safe_json.load_json`: at most
:data:`STATUS_MAX_BYTES`, strict UTF-8, no duplicate keys, no ``NaN``/``Infinity`` literals
(unknown numbers are ``null``); the numbers of the status fields must be finite doubles.

A reader must reject a version it does not know; a writer of a new layout bumps the version.
"""

from __future__ import annotations

import json
import math
import struct
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Final, cast

import numpy as np

from executor.state import MODES, Command, FloatArray, Mode, RobotState, Status
from learner.io.safe_json import clip_repr, finite_float, load_json
from pft.errors import PftError

STATE_SCHEMA: Final = "pft.state/1"
COMMAND_SCHEMA: Final = "pft.command/2"
STATUS_SCHEMA: Final = "pft.status/1"

STATE_ENCODING: Final = f"application/octet-stream;{STATE_SCHEMA}"
"""Zenoh encoding string of a state payload."""
COMMAND_ENCODING: Final = f"application/octet-stream;{COMMAND_SCHEMA}"
"""Zenoh encoding string of a command payload."""
STATUS_ENCODING: Final = f"application/json;{STATUS_SCHEMA}"
"""Zenoh encoding string of a status payload."""

STATUS_MAX_BYTES: Final = 1024 * 1024
"""Largest status payload :func:`decode_status` accepts by default [bytes] (1 MiB; the
executor's own statuses are about 300 bytes plus their daemon facts)."""

VERSION: Final = 1
"""Version of the state layout."""
COMMAND_VERSION: Final = 2
"""Version of the command layout this writer writes (version 1 is still read)."""
STATE_MAGIC: Final = b"PFTs"
COMMAND_MAGIC: Final = b"PFTc"

_STATE_HEAD = struct.Struct("<4sHHdHHI")
_COMMAND_HEAD_V1 = struct.Struct("<4sHHdHB5s")
_COMMAND_HEAD = struct.Struct("<4sHHdQIB3s")
HEADER_SIZE: Final = 24
"""Bytes before the arrays of a state (and of a version-1 command). In both layouts the stamp
is the float64 at offset 8."""
COMMAND_HEADER_SIZE: Final = 32
"""Bytes before the arrays of a ``pft.command/2`` command."""
SEQ_MAX: Final = 2**64 - 1
EPOCH_MAX: Final = 2**32 - 1

_F64 = np.dtype("<f8")


class CodecError(PftError):
    """A payload cannot be encoded or decoded.

    Attributes:
        payload: "state", "command" or "status".
        field: the offending field ("magic", "version", "length", "q", ...).
        reason: what is wrong.
    """

    def __init__(self, payload: str, field: str, reason: str) -> None:
        self.payload = payload
        self.field = field
        self.reason = reason
        super().__init__(f"{payload} payload, {field}: {reason}")


def _as_bytes(payload: bytes | bytearray | memoryview) -> bytes:
    return payload if isinstance(payload, bytes) else bytes(payload)


def _check_finite(what: str, name: str, arr: FloatArray) -> None:
    if not np.all(np.isfinite(arr)):
        bad = np.flatnonzero(~np.isfinite(arr))[:10].tolist()
        raise CodecError(what, name, f"NaN or infinite at indices {bad}")


def _head(
    what: str,
    data: bytes,
    magic: bytes,
    heads: Mapping[int, struct.Struct],
) -> tuple[Any, ...]:
    """The header's fields, of the layout of its version (``heads``: version -> layout)."""
    if len(data) < HEADER_SIZE:
        raise CodecError(what, "length", f"{len(data)} bytes, shorter than the header")
    found, version = struct.unpack_from("<4sH", data)
    if found != magic:
        raise CodecError(what, "magic", f"{found!r}, expected {magic!r}")
    if version not in heads:
        known = " and ".join(str(v) for v in sorted(heads))
        raise CodecError(what, "version", f"{version}, this reader knows {known}")
    head = heads[version]
    if len(data) < head.size:
        raise CodecError(
            what, "length", f"{len(data)} bytes, shorter than the version-{version} header"
        )
    fields = head.unpack_from(data)
    if not math.isfinite(fields[3]):
        raise CodecError(what, "stamp", f"{fields[3]} is not finite")
    return tuple(fields)


def _vector(what: str, name: str, value: FloatArray) -> FloatArray:
    arr = np.ascontiguousarray(value, dtype=_F64)
    if arr.ndim != 1:
        raise CodecError(what, name, f"has shape {arr.shape}, expected a vector")
    if arr.shape[0] > 0xFFFF:
        raise CodecError(what, name, f"length {arr.shape[0]} exceeds 65535")
    _check_finite(what, name, arr)
    return arr


def encode_state(state: RobotState) -> bytes:
    """Encode a state as ``pft.state/1`` bytes (layout in the module docstring).

    Raises:
        CodecError: a stamp or value is not finite, or a vector is too long.
    """
    if not math.isfinite(state.stamp):
        raise CodecError("state", "stamp", f"{state.stamp} is not finite")
    q = _vector("state", "q", state.q)
    v = _vector("state", "v", state.v)
    head = _STATE_HEAD.pack(STATE_MAGIC, VERSION, 0, state.stamp, q.shape[0], v.shape[0], 0)
    return head + q.tobytes() + v.tobytes()


def decode_state(
    payload: bytes | bytearray | memoryview,
    nq: int | None = None,
    nv: int | None = None,
) -> RobotState:
    """Decode ``pft.state/1`` bytes.

    Args:
        payload: the bytes.
        nq: expected configuration size (the robot model's ``nq``), or None to accept any.
        nv: expected velocity size, or None.

    Returns:
        The state, with read-only ``q`` (nq,) and ``v`` (nv,).

    Raises:
        CodecError: wrong magic, version, length, sizes, or a non-finite number.
    """
    data = _as_bytes(payload)
    _, _, _, stamp, n_q, n_v, _ = _head("state", data, STATE_MAGIC, {VERSION: _STATE_HEAD})
    expected = HEADER_SIZE + 8 * (n_q + n_v)
    if len(data) != expected:
        raise CodecError(
            "state", "length", f"{len(data)} bytes, expected {expected} for nq={n_q}, nv={n_v}"
        )
    if nq is not None and n_q != nq:
        raise CodecError("state", "q", f"has {n_q} entries, the robot's nq is {nq}")
    if nv is not None and n_v != nv:
        raise CodecError("state", "v", f"has {n_v} entries, the robot's nv is {nv}")
    q = np.frombuffer(data, dtype=_F64, count=n_q, offset=HEADER_SIZE)
    v = np.frombuffer(data, dtype=_F64, count=n_v, offset=HEADER_SIZE + 8 * n_q)
    _check_finite("state", "q", q)
    _check_finite("state", "v", v)
    return RobotState(stamp=stamp, q=q, v=v)


def encode_command(command: Command) -> bytes:
    """Encode a command as ``pft.command/2`` bytes (layout in the module docstring).

    Raises:
        CodecError: a value is not finite, ``q_target`` and ``v_target`` differ in length, or
            ``seq`` or ``epoch`` does not fit its field.
    """
    if not math.isfinite(command.stamp):
        raise CodecError("command", "stamp", f"{command.stamp} is not finite")
    q = _vector("command", "q_target", command.q_target)
    v = _vector("command", "v_target", command.v_target)
    if q.shape != v.shape:
        raise CodecError(
            "command", "v_target", f"has {v.shape[0]} entries, q_target has {q.shape[0]}"
        )
    if not 0 <= command.seq <= SEQ_MAX:
        raise CodecError("command", "seq", f"{command.seq} does not fit 64 bits")
    if not 0 <= command.epoch <= EPOCH_MAX:
        raise CodecError("command", "epoch", f"{command.epoch} does not fit 32 bits")
    head = _COMMAND_HEAD.pack(
        COMMAND_MAGIC,
        COMMAND_VERSION,
        q.shape[0],
        command.stamp,
        command.seq,
        command.epoch,
        int(command.gripper_closed),
        b"",
    )
    return head + q.tobytes() + v.tobytes()


def decode_command(payload: bytes | bytearray | memoryview, n_joints: int | None = None) -> Command:
    """Decode ``pft.command/2`` bytes (or ``pft.command/1``, as an unnumbered command).

    Args:
        payload: the bytes.
        n_joints: expected number of joints, or None to accept any.

    Returns:
        The command, ``q_target`` and ``v_target`` of shape (n_joints,); ``seq`` and
        ``epoch`` 0 for version 1.

    Raises:
        CodecError: wrong magic, version, length, joint count, gripper byte, a non-zero
            reserved byte, ``seq`` 0 with an ``epoch`` (or the reverse), or a non-finite
            number.
    """
    data = _as_bytes(payload)
    heads = {1: _COMMAND_HEAD_V1, COMMAND_VERSION: _COMMAND_HEAD}
    fields = _head("command", data, COMMAND_MAGIC, heads)
    seq = epoch = 0
    if fields[1] == 1:
        _, _, _, stamp, n, gripper, _ = fields
        offset = HEADER_SIZE
    else:
        _, _, n, stamp, seq, epoch, gripper, reserved = fields
        offset = COMMAND_HEADER_SIZE
        if reserved != b"\0\0\0":
            raise CodecError("command", "reserved", f"{reserved!r}, expected zero bytes")
        if (seq == 0) != (epoch == 0):
            raise CodecError(
                "command", "seq", f"seq {seq} with epoch {epoch}: both are 0 or neither"
            )
    expected = offset + 16 * n
    if len(data) != expected:
        raise CodecError(
            "command", "length", f"{len(data)} bytes, expected {expected} for {n} joints"
        )
    if n_joints is not None and n != n_joints:
        raise CodecError("command", "q_target", f"has {n} joints, the robot has {n_joints}")
    if gripper not in (0, 1):
        raise CodecError("command", "gripper_closed", f"byte {gripper}, expected 0 or 1")
    q = np.frombuffer(data, dtype=_F64, count=n, offset=offset)
    v = np.frombuffer(data, dtype=_F64, count=n, offset=offset + 8 * n)
    _check_finite("command", "q_target", q)
    _check_finite("command", "v_target", v)
    return Command(
        stamp=stamp, q_target=q, v_target=v, gripper_closed=bool(gripper), seq=seq, epoch=epoch
    )


@dataclass(frozen=True)
class StatusMessage:
    """A status as it travels: the executor's :class:`Status` plus daemon facts.

    Attributes:
        status: the executor's status of the tick.
        extra: daemon facts, JSON values by name (e.g. ``state_age_ms``, ``rejected_tube``,
            ``rate_hz``); empty when there is nothing to add.
    """

    status: Status
    extra: Mapping[str, Any] = field(default_factory=dict)


def _finite_or_none(x: float) -> float | None:
    return float(x) if math.isfinite(x) else None


def encode_status(status: Status, extra: Mapping[str, Any] | None = None) -> bytes:
    """Encode a status (and optional daemon facts) as ``pft.status/1`` JSON bytes.

    Non-finite floats become ``null``, so the output is strict JSON.

    Raises:
        CodecError: ``extra`` is not JSON-serialisable.
    """
    obj: dict[str, Any] = {"schema": STATUS_SCHEMA}
    obj.update(status.to_dict())
    for key in ("stamp", "progress", "step", "mahalanobis", "slack"):
        obj[key] = _finite_or_none(float(getattr(status, key)))
    obj["solve_time_ms"] = _finite_or_none(float(status.solve_time_ms))
    obj["tick_time_ms"] = _finite_or_none(float(status.tick_time_ms))
    obj["extra"] = dict(extra or {})
    try:
        return json.dumps(obj, allow_nan=False, separators=(",", ":")).encode()
    except (TypeError, ValueError) as exc:
        raise CodecError("status", "extra", f"not JSON-serialisable: {exc}") from exc


_STATUS_FLOATS = ("stamp", "progress", "step", "mahalanobis", "slack", "solve_time_ms")


def decode_status(
    payload: bytes | bytearray | memoryview | str, *, max_bytes: int = STATUS_MAX_BYTES
) -> StatusMessage:
    """Decode ``pft.status/1`` JSON.

    Args:
        payload: UTF-8 JSON bytes or text.
        max_bytes: larger payloads are rejected before parsing [bytes].

    Returns:
        The status and the daemon facts.

    Raises:
        CodecError: too large, not strict UTF-8, not JSON (line, column), nested too deeply,
            duplicate keys, ``NaN``/``Infinity`` literals (field ``json``); wrong schema, a
            missing field, a field of the wrong type, a number that is not a finite double
            (the field at fault).
    """
    obj = load_json(
        payload,
        "",
        max_bytes=max_bytes,
        error=lambda reason: CodecError("status", "json", reason),
    )
    if not isinstance(obj, dict):
        raise CodecError("status", "json", f"expected an object, got {type(obj).__name__}")
    if obj.get("schema") != STATUS_SCHEMA:
        raise CodecError(
            "status", "schema", f"{clip_repr(obj.get('schema'))}, expected {STATUS_SCHEMA!r}"
        )

    def number(name: str, nullable: bool = False, default: float | None = None) -> float:
        if name not in obj:
            if default is not None:
                return default
            raise CodecError("status", name, "missing")
        value = obj[name]
        if value is None and nullable:
            return math.nan
        return finite_float(value, "", lambda reason: CodecError("status", name, reason))

    def flag(name: str, default: bool | None = None) -> bool:
        value = obj.get(name, default)
        if not isinstance(value, bool):
            raise CodecError("status", name, f"expected true or false, got {clip_repr(value)}")
        return value

    mode = obj.get("mode")
    if not isinstance(mode, str) or mode not in MODES:
        raise CodecError("status", "mode", f"{clip_repr(mode)}; valid: {', '.join(MODES)}")
    tube_id = obj.get("tube_id")
    if not isinstance(tube_id, str):
        raise CodecError("status", "tube_id", f"expected a string, got {clip_repr(tube_id)}")
    last_error = obj.get("last_error")
    if last_error is not None and not isinstance(last_error, str):
        raise CodecError(
            "status", "last_error", f"expected a string or null, got {clip_repr(last_error)}"
        )
    iterations = obj.get("iterations")
    if isinstance(iterations, bool) or not isinstance(iterations, int):
        raise CodecError(
            "status", "iterations", f"expected an integer, got {clip_repr(iterations)}"
        )
    extra = obj.get("extra", {})
    if not isinstance(extra, dict):
        raise CodecError("status", "extra", f"expected an object, got {clip_repr(extra)}")
    values = {name: number(name, nullable=True) for name in _STATUS_FLOATS}
    if math.isnan(values["stamp"]):
        raise CodecError("status", "stamp", "null, expected a number")
    status = Status(
        stamp=values["stamp"],
        mode=cast(Mode, mode),  # checked against MODES above
        tube_id=tube_id,
        progress=values["progress"],
        step=values["step"],
        mahalanobis=values["mahalanobis"],
        inside=flag("inside"),
        slack=values["slack"],
        solve_time_ms=values["solve_time_ms"],
        iterations=iterations,
        last_error=last_error,
        gripper_closed=flag("gripper_closed", False),
        tick_time_ms=number("tick_time_ms", nullable=True, default=0.0),
    )
    return StatusMessage(status=status, extra=extra)
