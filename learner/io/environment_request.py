"""A request to the learner: an environment, optionally with via-points.

The environment message on the bus (``pft/<robot>/environment``), the payload of a tube query
and the file given to ``pft learn --env`` are environment JSON (:mod:`learner.io.environment_file`)
with one optional member more, ``"via"``: the via-points the tube must pass, a list of
``{"phase": T, "point": [x, y(, z)]}`` objects (``"tolerance"`` optional), T in [0, 1] the
phase along the tube (0 its first step, 1 its last: a goal), the point in the environment's
units [m]::

    {"box": [2.0, 3.5], "bin": [7.1, 1.2], "via": [{"phase": 0.5, "point": [5.0, 4.0]}]}

The tube is then conditioned on them (:mod:`learner.conditioning`). Without ``"via"`` a
request is exactly an environment.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from learner.conditioning import ViaPoint, via_points_from_obj
from learner.demonstration import Environment
from learner.errors import EnvironmentFileError, TubeConstructionError
from learner.io import safe_json
from learner.io.environment_file import (
    DEFAULT_MAX_BYTES,
    VIA_KEY,
    environment_from_obj,
    read_capped,
)
from learner.io.safe_json import json_kind

__all__ = ["EnvironmentRequest", "read_request", "request_from_json", "request_from_obj"]


@dataclass(frozen=True)
class EnvironmentRequest:
    """An environment and the via-points its tube must pass.

    Attributes:
        environment: the scene.
        via: the via-points, in the order given (empty: none).
    """

    environment: Environment
    via: list[ViaPoint] = field(default_factory=list)


def request_from_obj(
    obj: object, source: str = "<environment>", *, allow_empty: bool = False
) -> EnvironmentRequest:
    """Check a parsed request (module docstring).

    Args:
        obj: the parsed JSON value.
        source: names the input in messages (a file path, a Zenoh key).
        allow_empty: accept an environment without points.

    Returns:
        The request; the via-points have the environment's dimension (or, for an empty
        environment, that of the first via-point).

    Raises:
        EnvironmentFileError: the environment is invalid (see
            :func:`learner.io.environment_file.environment_from_obj`), or ``"via"`` is not a
            list of valid via-points; the message names ``source`` and the entry.
    """
    if not isinstance(obj, dict) or VIA_KEY not in obj:
        return EnvironmentRequest(environment_from_obj(obj, source, allow_empty=allow_empty))
    rest = {k: v for k, v in obj.items() if k != VIA_KEY}
    env = environment_from_obj(rest, source, allow_empty=allow_empty)
    raw = obj[VIA_KEY]
    dim = env.dim
    if dim == 0 and isinstance(raw, list) and raw and isinstance(raw[0], dict):
        first = raw[0].get("point")
        dim = len(first) if isinstance(first, list) and len(first) in (2, 3) else 2
    if dim == 0:
        dim = 2
    if not isinstance(raw, list):
        raise EnvironmentFileError(
            f'{source}: {VIA_KEY}: must be a list of {{"phase": T, "point": [...]}} objects, '
            f"got {json_kind(raw)}"
        )
    try:
        via = via_points_from_obj(raw, dim, f"{source}: {VIA_KEY}")
    except TubeConstructionError as exc:
        raise EnvironmentFileError(str(exc)) from exc
    return EnvironmentRequest(env, via)


def request_from_json(
    data: bytes | str,
    source: str = "<environment>",
    *,
    allow_empty: bool = False,
    max_bytes: int = DEFAULT_MAX_BYTES,
) -> EnvironmentRequest:
    """Parse request JSON text (a Zenoh payload or a file's content).

    Raises:
        EnvironmentFileError: not JSON (with line and column), too large, or not a valid
            request (:func:`request_from_obj`).
    """
    obj = safe_json.load_json(
        data, source, max_bytes=max_bytes, error=EnvironmentFileError, allow_nan=True
    )
    return request_from_obj(obj, source, allow_empty=allow_empty)


def read_request(
    path: str | Path, *, allow_empty: bool = True, max_bytes: int = DEFAULT_MAX_BYTES
) -> EnvironmentRequest:
    """Read a request file (an environment file, optionally with ``"via"``).

    Args:
        path: the file.
        allow_empty: accept an environment without points (default: yes, as ``pft learn``).
        max_bytes: reject larger files [bytes].

    Raises:
        EnvironmentFileError: the file cannot be read or is not a valid request; the
            message starts with the path.
    """
    data = read_capped(path, max_bytes)
    return request_from_json(data, str(path), allow_empty=allow_empty, max_bytes=max_bytes)
