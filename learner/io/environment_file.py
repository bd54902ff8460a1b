"""Environment JSON: the points of interest other than the effector at one instant.

The contract of ``docs/formats.md``: a JSON object with one entry per point, either a bare position
or a position with an orientation::

    {"box": [2.0, 3.5], "bin": [7.1, 1.2], "x": [5, 5]}
    {"box": {"position": [2.0, 3.5], "yaw": 0.3}}
    {"lid": {"position": [0.1, 0.2, 0.9], "quaternion": [1, 0, 0, 0]}}

Positions are ``[x, y]`` or ``[x, y, z]`` (every entry the same dimension), yaw is in radians,
quaternions are (w, x, y, z) and normalised on reading. ``effector`` is not allowed (the robot
is not part of its environment). The same format is the Zenoh payload of
``pft/<robot>/environment``, the ``environment`` member of a tube, and the file given to
``pft learn``; ``learner/io/schemas/environment.schema.json`` describes it for other tools.
``{}`` is the environment of a motion without objects (the readers take it with
``allow_empty=True``). ``via`` is not a point name: a request to the learner uses it for
via-points (:mod:`learner.io.environment_request`). An unknown key in an entry is an error
naming it and the nearest known key (``entry 'box': unknown key(s) ['positon'] (did you mean
'position' for 'positon'?)``).
"""

from __future__ import annotations

import difflib
import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from learner.demonstration import EFFECTOR, Environment, FloatArray
from learner.errors import EnvironmentFileError
from learner.io import safe_json
from learner.io.atomic import atomic_write
from learner.io.demo_files import POINT_NAME, normalize_quaternions
from learner.io.safe_json import ErrorFactory, clip_repr
from learner.io.safe_json import json_kind as _kind

DEFAULT_MAX_BYTES = 16 * 1024 * 1024
"""Largest environment payload accepted by default [bytes] (16 MiB)."""

_ENTRY_KEYS = ("position", "yaw", "quaternion")

VIA_KEY = "via"
"""The member of a learner request that holds via-points (not a point name)."""


_KEY_ALIASES = {
    "orientation": "quaternion",
    "rotation": "quaternion",
    "quat": "quaternion",
    "heading": "yaw",
    "theta": "yaw",
    "angle": "yaw",
    "xyz": "position",
    "pos": "position",
}
"""Words other tools use for an entry's keys, and the key meant."""


def _nearest(unknown: list[str]) -> str:
    """`` (did you mean 'position' for 'positon'?)`` for the first unknown key near a known one."""
    for key in unknown:
        close = _KEY_ALIASES.get(key.lower())
        if close is None:
            found = difflib.get_close_matches(key.lower(), _ENTRY_KEYS, n=1, cutoff=0.5)
            close = found[0] if found else None
        if close is not None:
            return f" (did you mean {close!r} for {key!r}?)"
    return ""


def _is_number(value: object) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)


def _is_finite(value: int | float) -> bool:
    """True for a number a float can hold finitely (huge JSON integers overflow)."""
    try:
        return math.isfinite(float(value))
    except OverflowError:
        return False


def _numbers(where: str, what: str, value: object, lengths: tuple[int, ...]) -> FloatArray:
    """Check a JSON array of finite numbers of one of ``lengths``; return it as floats."""
    expected = " or ".join(str(n) for n in lengths)
    if not isinstance(value, list):
        raise EnvironmentFileError(
            f"{where}: {what} must be an array of {expected} numbers, got {_kind(value)}"
        )
    if len(value) not in lengths:
        raise EnvironmentFileError(f"{where}: {what} has {len(value)} values, expected {expected}")
    for k, v in enumerate(value):
        if not _is_number(v):
            raise EnvironmentFileError(
                f"{where}: {what}[{k}] is {_kind(v)} {clip_repr(v)}, expected a number"
            )
        if not _is_finite(v):
            raise EnvironmentFileError(
                f"{where}: {what}[{k}] is {clip_repr(v)}, expected a finite number"
            )
    return np.array(value, dtype=np.float64)


def environment_from_obj(
    obj: object, source: str = "<environment>", *, allow_empty: bool = False
) -> Environment:
    """Check a parsed environment JSON value and build the :class:`Environment`.

    Args:
        obj: the value parsed from JSON (a dict of entries).
        source: names the input in messages (a file path, a Zenoh key).
        allow_empty: accept ``{}`` (a tube made for a motion with no objects, e.g. LASA).

    Returns:
        The environment: positions shape (dim,), yaw shape (), unit quaternions shape (4,),
        entries in the order of ``obj``.

    Raises:
        EnvironmentFileError: naming ``source`` and the entry at fault: not an object, empty,
            an ``effector`` entry, an invalid name, a wrong length, mixed dimensions, a
            non-number or boolean, NaN or infinity, an unknown key in an entry, a zero
            quaternion.
    """
    if not isinstance(obj, dict):
        raise EnvironmentFileError(
            f"{source}: an environment must be a JSON object of points, got {_kind(obj)}"
        )
    if not obj and not allow_empty:
        raise EnvironmentFileError(f"{source}: the environment has no points")
    positions: dict[str, FloatArray] = {}
    orientations: dict[str, FloatArray] = {}
    first_dim: tuple[str, int] | None = None
    for key, entry in obj.items():
        if not isinstance(key, str) or POINT_NAME.fullmatch(key) is None:
            raise EnvironmentFileError(
                f"{source}: invalid point name {clip_repr(key)} (letters, digits, '_' and '-', "
                "starting with a letter or '_')"
            )
        where = f"{source}: entry {clip_repr(key)}"
        if key == VIA_KEY:
            raise EnvironmentFileError(
                f"{source}: {VIA_KEY!r} is not a point: the name is kept for the via-points of a "
                "request to the learner (pft/<robot>/environment, a tube query, pft learn --env), "
                "which an environment alone does not take"
            )
        if key == EFFECTOR:
            raise EnvironmentFileError(f"{where}: the robot's point is not part of its environment")
        if isinstance(entry, dict):
            unknown = sorted(str(k) for k in entry if k not in _ENTRY_KEYS)
            if unknown:
                raise EnvironmentFileError(
                    f"{where}: unknown key(s) {clip_repr(unknown)}{_nearest(unknown)}; an entry "
                    "holds 'position' and at most one of 'yaw' and 'quaternion'"
                )
            if "position" not in entry:
                raise EnvironmentFileError(f"{where}: missing 'position'")
            if "yaw" in entry and "quaternion" in entry:
                raise EnvironmentFileError(
                    f"{where}: has both 'yaw' and 'quaternion'; give one orientation"
                )
            position = _numbers(where, "position", entry["position"], (2, 3))
            if "yaw" in entry:
                yaw = entry["yaw"]
                if not _is_number(yaw) or not _is_finite(yaw):
                    raise EnvironmentFileError(
                        f"{where}: yaw is {_kind(yaw)} {clip_repr(yaw)}, expected a finite "
                        "number [rad]"
                    )
                orientations[key] = np.array(float(yaw))
            elif "quaternion" in entry:
                q = _numbers(where, "quaternion", entry["quaternion"], (4,))
                unit, bad = normalize_quaternions(q)
                if bad is not None:
                    raise EnvironmentFileError(
                        f"{where}: quaternion {q.tolist()} has norm {np.linalg.norm(q):.3g}, "
                        "too close to zero to normalise"
                    )
                orientations[key] = unit
        elif isinstance(entry, list):
            position = _numbers(where, "position", entry, (2, 3))
        else:
            raise EnvironmentFileError(
                f"{where}: expected [x, y], [x, y, z] or an object with 'position', got "
                f"{_kind(entry)}"
            )
        if first_dim is None:
            first_dim = (key, position.shape[0])
        elif position.shape[0] != first_dim[1]:
            raise EnvironmentFileError(
                f"{where}: position is {position.shape[0]}-D but entry {first_dim[0]!r} is "
                f"{first_dim[1]}-D; every point must have the same dimension"
            )
        positions[key] = position
    return Environment(positions=positions, orientations=orientations)


def environment_from_json(
    data: bytes | str,
    source: str = "<environment>",
    *,
    allow_empty: bool = False,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> Environment:
    """Parse environment JSON text (a file's content or a Zenoh payload).

    Args:
        data: UTF-8 JSON bytes or text.
        source: names the input in messages.
        allow_empty: accept ``{}``.
        max_bytes: reject larger payloads [bytes] before parsing them.

    Returns:
        The environment (see :func:`environment_from_obj`).

    Raises:
        EnvironmentFileError: too large, not UTF-8, not JSON (with line and column), nested
            too deeply, duplicate keys, a lone surrogate escape, or not a valid environment.
    """
    # NaN and Infinity literals parse here so that environment_from_obj names the entry.
    obj = safe_json.load_json(
        data, source, max_bytes=max_bytes, error=EnvironmentFileError, allow_nan=True
    )
    return environment_from_obj(obj, source, allow_empty=allow_empty)


def load_json(
    data: bytes | bytearray | memoryview | str,
    source: str,
    *,
    max_bytes: int,
    error: ErrorFactory = EnvironmentFileError,
    allow_nan: bool = True,
) -> object:
    """:func:`learner.io.safe_json.load_json`, with this module's error and NaN policy as defaults.

    Kept where it was first defined; new code should call :mod:`learner.io.safe_json` directly.

    Args:
        data: UTF-8 JSON bytes or text.
        source: names the input in messages (a path, a Zenoh key).
        max_bytes: the size cap [bytes].
        error: makes the exception from a message (default EnvironmentFileError).
        allow_nan: let ``NaN`` and ``Infinity`` parse as floats (the environment reader
            reports them with the entry at fault).

    Returns:
        The parsed value.

    Raises:
        Exception: ``error(message)``; see :func:`learner.io.safe_json.load_json`.
    """
    return safe_json.load_json(data, source, max_bytes=max_bytes, error=error, allow_nan=allow_nan)


def read_environment(
    path: str | Path, *, allow_empty: bool = False, max_bytes: int = DEFAULT_MAX_BYTES
) -> Environment:
    """Read an environment JSON file.

    Args:
        path: the file.
        allow_empty: accept ``{}``.
        max_bytes: reject larger files [bytes].

    Returns:
        The environment (see :func:`environment_from_obj`).

    Raises:
        EnvironmentFileError: the file cannot be read or is not a valid environment; the
            message starts with the path.
    """
    data = read_capped(path, max_bytes)
    return environment_from_json(data, str(path), allow_empty=allow_empty, max_bytes=max_bytes)


def read_capped(path: str | Path, max_bytes: int) -> bytes:
    """The bytes of an environment (or request) file of at most ``max_bytes`` bytes.

    Raises:
        EnvironmentFileError: the file is larger or cannot be read; the message starts with
            the path.
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise EnvironmentFileError(
                f"{path}: {size} bytes is more than the limit of {max_bytes} bytes"
            )
        return p.read_bytes()
    except OSError as exc:
        raise EnvironmentFileError(f"{path}: cannot read the file: {exc.strerror or exc}") from exc


def environment_to_obj(env: Environment) -> dict[str, Any]:
    """The JSON value of an environment, entries sorted by name.

    A point without orientation is written as a bare position ``[x, y]``; one with an
    orientation as ``{"position": [...], "yaw": r}`` or ``{"position": [...], "quaternion":
    [w, x, y, z]}``. An empty environment gives ``{}``.

    Raises:
        EnvironmentFileError: ``env`` would not read back (bad shapes, names, non-finite
            values, an orientation without a position).
    """
    obj: dict[str, Any] = {}
    for name in sorted(env.positions):
        position = np.asarray(env.positions[name], dtype=np.float64)
        if position.ndim != 1:
            raise EnvironmentFileError(
                f"<environment>: entry {name!r}: position has shape {position.shape}, "
                "expected (2,) or (3,)"
            )
        ori = env.orientations.get(name)
        if ori is None:
            obj[name] = position.tolist()
            continue
        o = np.asarray(ori, dtype=np.float64)
        if o.shape in ((), (1,)):
            obj[name] = {"position": position.tolist(), "yaw": float(o.reshape(()))}
        elif o.shape == (4,):
            obj[name] = {"position": position.tolist(), "quaternion": o.tolist()}
        else:
            raise EnvironmentFileError(
                f"<environment>: entry {name!r}: orientation has shape {o.shape}, expected () "
                "for yaw or (4,) for a quaternion"
            )
    extra = sorted(set(env.orientations) - set(env.positions))
    if extra:
        raise EnvironmentFileError(f"<environment>: orientations without positions: {extra}")
    environment_from_obj(obj, "<environment>", allow_empty=True)
    return obj


def environment_to_json(env: Environment) -> bytes:
    """Environment JSON bytes (UTF-8, keys sorted, floats in ``repr`` precision, one line).

    Raises:
        EnvironmentFileError: see :func:`environment_to_obj`.
    """
    return json.dumps(environment_to_obj(env), allow_nan=False).encode("utf-8")


def write_environment(path: str | Path, env: Environment) -> None:
    """Write an environment JSON file atomically (missing parent folders are created).

    Raises:
        EnvironmentFileError: see :func:`environment_to_obj`.
    """
    atomic_write(path, environment_to_json(env) + b"\n")


__all__ = [
    "DEFAULT_MAX_BYTES",
    "VIA_KEY",
    "environment_from_json",
    "environment_from_obj",
    "environment_to_json",
    "environment_to_obj",
    "load_json",
    "read_environment",
    "write_environment",
]
