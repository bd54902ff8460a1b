"""Pushes applied to the simulated robot, and their JSON codec.

Three kinds of push, each a frozen dataclass validated on construction:

- :class:`JointImpulse`: a velocity impulse on chosen joints (the joints' velocities jump by
  ``delta_v``; the actuators then bring them back within their acceleration limits);
- :class:`ToolForce`: a force on the tool frame, in world axes, for a duration (the plant maps it
  through ``J^T`` into joint motion with its joint-space admittance, see :mod:`pft.sim.plant`);
- :class:`ChassisPush`: a velocity imposed on the chassis for a duration, which the stance legs
  absorb with the wheels held on their ground points.

The JSON form (schema ``"pft.disturbance/1"``) is the payload of the Zenoh key
``pft/<robot>/disturb``::

    {"schema": "pft.disturbance/1", "type": "joint_impulse",
     "joints": ["limb1_hp"], "delta_v": [0.2]}
    {"schema": "pft.disturbance/1", "type": "tool_force", "force": [0, 400, 0], "duration": 0.3}
    {"schema": "pft.disturbance/1", "type": "chassis_push",
     "linear": [0.05, 0, 0], "angular": [0, 0, 0], "duration": 0.5}

Every object carries exactly the keys shown (unknown keys are rejected, so a typo cannot pass
silently); numbers are finite JSON numbers (``true``/``false`` are not numbers here); durations
are positive. A push is applied when it is received; timing belongs to whoever sends it.
"""

from __future__ import annotations

import json
from collections import Counter
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any, Final, TypeAlias

import numpy as np

from learner.io.safe_json import clip_repr, finite_float, load_json
from pft.errors import PftError

SCHEMA: Final = "pft.disturbance/1"
"""The ``schema`` value of every disturbance JSON object."""

MAX_BYTES: Final = 1024 * 1024
"""Largest payload :func:`decode` accepts by default [bytes] (1 MiB; an impulse on all 36 joints
of ATHLETE with full-precision values is about 1.2 kB)."""


class DisturbanceError(PftError):
    """A push is malformed (bad JSON, unknown type, wrong field, non-finite number).

    Attributes:
        reason: what is wrong.
        field: the offending field, or None when the problem is the whole object.
    """

    def __init__(self, reason: str, field: str | None = None) -> None:
        self.reason = reason
        self.field = field
        where = "disturbance" if field is None else f"disturbance field {field!r}"
        super().__init__(f"{where}: {reason}")


def _finite(value: object, field: str) -> float:
    """A finite float from a real number (bool and integers beyond a double are refused)."""
    return finite_float(value, "", lambda reason: DisturbanceError(reason, field))


def _vector(value: object, n: int | None, field: str) -> tuple[float, ...]:
    """A tuple of finite floats of length ``n`` (any length >= 1 when n is None)."""
    if isinstance(value, np.ndarray):
        value = value.tolist() if value.ndim == 1 else value
    if isinstance(value, str | bytes) or not isinstance(value, Sequence):
        raise DisturbanceError(f"expected a list of numbers, got {type(value).__name__}", field)
    if n is not None and len(value) != n:
        raise DisturbanceError(f"expected {n} numbers, got {len(value)}", field)
    if n is None and not value:
        raise DisturbanceError("expected at least one number, got an empty list", field)
    return tuple(_finite(x, f"{field}[{i}]") for i, x in enumerate(value))


def _duration(value: object) -> float:
    out = _finite(value, "duration")
    if out <= 0.0:
        raise DisturbanceError(f"expected a positive duration [s], got {out}", "duration")
    return out


@dataclass(frozen=True)
class JointImpulse:
    """A velocity impulse on chosen joints.

    Attributes:
        joints: joint names of the robot model (e.g. ``"limb1_hp"``), distinct, at least one.
        delta_v: velocity jump of each joint [rad/s], same length as ``joints``.
    """

    joints: tuple[str, ...]
    delta_v: tuple[float, ...]

    def __post_init__(self) -> None:
        if isinstance(self.joints, str) or not isinstance(self.joints, Sequence):
            raise DisturbanceError(
                f"expected a list of joint names, got {type(self.joints).__name__}", "joints"
            )
        names = tuple(self.joints)
        if not names:
            raise DisturbanceError("expected at least one joint name, got none", "joints")
        for i, name in enumerate(names):
            if not isinstance(name, str) or not name:
                raise DisturbanceError(
                    f"expected a joint name, got {clip_repr(name)}", f"joints[{i}]"
                )
        duplicates = sorted(n for n, count in Counter(names).items() if count > 1)
        if duplicates:
            raise DisturbanceError(
                f"joints named more than once: {clip_repr(duplicates)}", "joints"
            )
        dv = _vector(self.delta_v, len(names), "delta_v")
        object.__setattr__(self, "joints", names)
        object.__setattr__(self, "delta_v", dv)


@dataclass(frozen=True)
class ToolForce:
    """A force on the tool frame's origin, held for a duration.

    Attributes:
        force: force in world axes [N], 3 numbers.
        duration: how long it acts [s], > 0.
    """

    force: tuple[float, float, float]
    duration: float

    def __post_init__(self) -> None:
        f = _vector(self.force, 3, "force")
        object.__setattr__(self, "force", f)
        object.__setattr__(self, "duration", _duration(self.duration))


@dataclass(frozen=True)
class ChassisPush:
    """A velocity imposed on the chassis for a duration; the stance legs absorb it.

    Attributes:
        linear: velocity of the chassis origin in world axes [m/s], 3 numbers.
        angular: angular velocity of the chassis in world axes [rad/s], 3 numbers.
        duration: how long it acts [s], > 0.
    """

    linear: tuple[float, float, float]
    angular: tuple[float, float, float]
    duration: float

    def __post_init__(self) -> None:
        object.__setattr__(self, "linear", _vector(self.linear, 3, "linear"))
        object.__setattr__(self, "angular", _vector(self.angular, 3, "angular"))
        object.__setattr__(self, "duration", _duration(self.duration))


Disturbance: TypeAlias = JointImpulse | ToolForce | ChassisPush
"""Any push the plant accepts."""

_KEYS: Final[dict[str, tuple[str, ...]]] = {
    "joint_impulse": ("joints", "delta_v"),
    "tool_force": ("force", "duration"),
    "chassis_push": ("linear", "angular", "duration"),
}


def kind(disturbance: Disturbance) -> str:
    """The JSON ``type`` of a push: ``"joint_impulse"``, ``"tool_force"`` or ``"chassis_push"``."""
    if isinstance(disturbance, JointImpulse):
        return "joint_impulse"
    if isinstance(disturbance, ToolForce):
        return "tool_force"
    if isinstance(disturbance, ChassisPush):
        return "chassis_push"
    raise DisturbanceError(f"not a disturbance: {type(disturbance).__name__}")


def to_dict(disturbance: Disturbance) -> dict[str, Any]:
    """The JSON object of a push (plain lists and floats), schema ``pft.disturbance/1``."""
    out: dict[str, Any] = {"schema": SCHEMA, "type": kind(disturbance)}
    if isinstance(disturbance, JointImpulse):
        out["joints"] = list(disturbance.joints)
        out["delta_v"] = list(disturbance.delta_v)
    elif isinstance(disturbance, ToolForce):
        out["force"] = list(disturbance.force)
        out["duration"] = disturbance.duration
    else:
        out["linear"] = list(disturbance.linear)
        out["angular"] = list(disturbance.angular)
        out["duration"] = disturbance.duration
    return out


def from_dict(obj: Mapping[str, Any]) -> Disturbance:
    """Validate a decoded JSON object and build the push it describes.

    Args:
        obj: the object, as :func:`to_dict` writes it.

    Returns:
        The push.

    Raises:
        DisturbanceError: wrong schema, unknown type, missing or unknown keys, bad values.
    """
    if not isinstance(obj, Mapping):
        raise DisturbanceError(f"expected a JSON object, got {type(obj).__name__}")
    schema = obj.get("schema")
    if schema != SCHEMA:
        raise DisturbanceError(f"expected {SCHEMA!r}, got {clip_repr(schema)}", "schema")
    name = obj.get("type")
    if not isinstance(name, str) or name not in _KEYS:
        raise DisturbanceError(
            f"unknown type {clip_repr(name)}; expected one of {sorted(_KEYS)}", "type"
        )
    expected = {"schema", "type", *_KEYS[name]}
    missing = sorted(expected - set(obj))
    if missing:
        raise DisturbanceError(f"{name} is missing key(s) {missing}")
    unknown = sorted(set(obj) - expected, key=str)
    if unknown:
        raise DisturbanceError(
            f"{name} has unknown key(s) {clip_repr(unknown)}; allowed: {sorted(expected)}"
        )
    if name == "joint_impulse":
        return JointImpulse(joints=obj["joints"], delta_v=obj["delta_v"])
    if name == "tool_force":
        return ToolForce(force=obj["force"], duration=obj["duration"])
    return ChassisPush(linear=obj["linear"], angular=obj["angular"], duration=obj["duration"])


def encode(disturbance: Disturbance) -> bytes:
    """The UTF-8 JSON bytes of a push (the Zenoh payload on ``pft/<robot>/disturb``)."""
    return json.dumps(to_dict(disturbance), allow_nan=False).encode("utf-8")


def decode(
    payload: bytes | bytearray | memoryview | str, *, max_bytes: int = MAX_BYTES
) -> Disturbance:
    """Parse and validate a push from JSON text or UTF-8 bytes.

    The JSON is read by :func:`learner.io.safe_json.load_json`: at most ``max_bytes``, strict
    UTF-8, no duplicate keys, no ``NaN``/``Infinity`` literals.

    Args:
        payload: the JSON document.
        max_bytes: larger payloads are rejected before parsing [bytes].

    Returns:
        The push.

    Raises:
        DisturbanceError: too large, not UTF-8, not JSON (with line and column), nested too
            deeply, duplicate keys, ``NaN``/``Infinity``, or not a valid push.
    """
    obj = load_json(payload, "", max_bytes=max_bytes, error=DisturbanceError)
    if not isinstance(obj, dict):
        raise DisturbanceError(f"expected a JSON object, got {type(obj).__name__}")
    return from_dict(obj)
