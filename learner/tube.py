"""The tube: a probabilistic flow tube as data.

A tube is what the learner hands to the executor: at each of ``N`` steps ``dt`` seconds apart,
the Gaussian ``N(mean[k], covariance[k])`` of the effector position, whether the effector
holds an object, the key steps (first, last and every change of contact), the motion variables
it was made from and the environment it was made for.

A :class:`Tube` is checked when it is made, holds read-only copies of its arrays, and so is
valid for its whole life; :meth:`Tube.id` is a short hash of its content. Its JSON format,
``pft.tube/1``, is :mod:`learner.io.tube_file`.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import re
from dataclasses import dataclass
from datetime import UTC, datetime
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learner.covariance import (
    MAX_POSITION_STD,
    MIN_POSITION_STD,
    SYMMETRY_RTOL,
    check_covariances,
)
from learner.demonstration import Environment, FloatArray
from learner.errors import EnvironmentFileError, TubeError
from learner.io.environment_file import environment_from_obj, environment_to_obj
from learner.io.safe_json import clip_repr, finite_float, float_array

SCHEMA = "pft.tube/1"
"""The value of the ``schema`` member of every tube JSON (:mod:`learner.io.tube_file`)."""

MAX_STEPS = 10_000
"""Most steps a tube may have (the schema's ``maxItems`` of ``mean``, ``covariance``,
``contact``, ``key_steps`` and the orientation's arrays): 1,000 s at 0.1 s a step. It bounds
the work a tube costs every reader, parsing and precomputing for execution included."""

UNIT_QUATERNION_TOL = 1e-6
"""Largest accepted ``| |q| - 1 |`` of the quaternions of an orientation tube."""

VARIABLE_KINDS = ("abs", "relobj", "relmot")
VARIABLE_QUANTITIES = ("position", "orientation")
_VARIABLE_KEYS = ("kind", "quantity", "key", "ref_key", "object", "mean", "covariance")
_ORIENTATION_SHAPES = {"yaw": (1, 1), "quaternion": (4, 3)}  # kind -> (mean size, cov size)
_CREATED = re.compile(
    r"[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}(\.[0-9]{1,6})?(Z|\+00:00)"
)


def utc_now_iso() -> str:
    """The current time as ISO 8601 UTC with milliseconds, e.g. ``2025-01-31T12:00:00.000Z``."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


# --------------------------------------------------------------------------------------------
# the tube


def _jsonable(value: Any) -> Any:
    """A deep copy of ``value`` with numpy arrays and scalars as plain Python values."""
    if isinstance(value, np.ndarray):
        return value.tolist()
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return copy.deepcopy(value)


def _read_only(a: NDArray[Any]) -> NDArray[Any]:
    a.flags.writeable = False
    return a


def _is_int(value: object) -> bool:
    return isinstance(value, int | np.integer) and not isinstance(value, bool)


@dataclass(frozen=True, eq=False)
class Tube:
    """A probabilistic flow tube made for one environment.

    Made only from valid content: the constructor checks every field (raising
    :class:`~learner.errors.TubeError` naming the field and step) and stores read-only copies
    of the arrays and deep copies of the JSON objects (``variables`` and ``orientation`` hold
    plain lists and floats; treat them as read-only too). Two tubes are equal when their JSON
    is.

    Attributes:
        label: the motion label.
        dt: time per step [s], > 0.
        frame: the frame positions are expressed in, e.g. ``"world"``.
        mean: tube centre, shape (N, d), 2 <= N <= :data:`MAX_STEPS`, d in {2, 3} [m].
        covariance: position covariance per step, shape (N, d, d), symmetric positive
            definite, standard deviations within [:data:`~learner.covariance.MIN_POSITION_STD`,
            :data:`~learner.covariance.MAX_POSITION_STD`] [m^2].
        contact: 1 while the effector holds an object, shape (N,), int8.
        key_steps: 0-based step indices of the key times, strictly increasing, first 0, last
            N - 1.
        variables: the motion variables used, JSON objects ``{"kind": "abs" | "relobj" |
            "relmot", "quantity": "position" | "orientation", "key": i, "ref_key": j or None,
            "object": name or None, "mean": [m values], "covariance": [[m x m]]}``; ``key``
            and ``ref_key`` index ``key_steps``; ``object`` is set for relobj only (and is a
            point of ``environment``), ``ref_key`` for relmot only (and differs from
            ``key``); position variables have m = d; covariances are symmetric positive
            semi-definite.
        environment: the environment the tube was made for (may be empty; same dimension).
        n_demonstrations: number of demonstrations used, >= 1.
        created: creation time, ISO 8601 UTC (see :func:`utc_now_iso`).
        orientation: optional Gaussian of the effector orientation per step:
            ``{"kind": "yaw", "mean": [N][1] rad, "covariance": [N][1][1] rad^2}`` or
            ``{"kind": "quaternion", "mean": [N][4] unit (w, x, y, z), "covariance":
            [N][3][3]}`` (rotation vector in the tangent space at the mean, rad^2).
    """

    label: str
    dt: float
    frame: str
    mean: FloatArray
    covariance: FloatArray
    contact: NDArray[np.int8]
    key_steps: list[int]
    variables: list[dict[str, Any]]
    environment: Environment
    n_demonstrations: int
    created: str
    orientation: dict[str, Any] | None = None

    def __post_init__(self) -> None:
        put = functools.partial(object.__setattr__, self)
        if not isinstance(self.label, str) or not self.label:
            raise TubeError(f"label must be a non-empty string, got {clip_repr(self.label)}")
        if not isinstance(self.frame, str) or not self.frame:
            raise TubeError(f"frame must be a non-empty string, got {clip_repr(self.frame)}")
        if not isinstance(self.dt, int | float | np.floating) or isinstance(self.dt, bool):
            raise TubeError(f"dt must be a number of seconds, got {clip_repr(self.dt)}")
        dt = finite_float(self.dt, "", lambda reason: TubeError(f"dt must be finite: {reason}"))
        if not dt > 0:
            raise TubeError(f"dt must be finite and > 0 [s], got {clip_repr(self.dt)}")
        put("dt", dt)
        if not _is_int(self.n_demonstrations) or self.n_demonstrations < 1:
            raise TubeError(
                f"n_demonstrations must be an integer >= 1, got {clip_repr(self.n_demonstrations)}"
            )
        put("n_demonstrations", int(self.n_demonstrations))
        if not isinstance(self.created, str) or _CREATED.fullmatch(self.created) is None:
            raise TubeError(
                "created must be ISO 8601 UTC like 2025-01-31T12:00:00.000Z, got "
                f"{clip_repr(self.created)}"
            )
        try:
            datetime.fromisoformat(self.created)
        except ValueError as exc:
            raise TubeError(f"created {self.created!r} is not a valid date and time") from exc

        mean = float_array(self.mean, "mean", TubeError)
        if mean.ndim != 2 or mean.shape[1] not in (2, 3) or mean.shape[0] < 2:
            raise TubeError(
                f"mean has shape {mean.shape}, expected (N, d) with N >= 2 and d in {{2, 3}}"
            )
        n, d = mean.shape
        if n > MAX_STEPS:
            raise TubeError(f"mean has {n} steps, more than the limit of {MAX_STEPS}")
        finite = np.isfinite(mean).all(axis=1)
        if not finite.all():
            k = int(np.flatnonzero(~finite)[0])
            raise TubeError(f"mean[{k}] holds non-finite values {clip_repr(mean[k].tolist())}")
        cov = float_array(self.covariance, "covariance", TubeError)
        if cov.shape != (n, d, d):
            raise TubeError(f"covariance has shape {cov.shape}, expected ({n}, {d}, {d})")
        check_covariances(cov, "covariance", std_range=(MIN_POSITION_STD, MAX_POSITION_STD))
        try:
            contact = np.array(self.contact)
        except (TypeError, ValueError) as exc:
            raise TubeError(f"contact must be an array of 0 and 1 ({exc})") from exc
        if contact.shape != (n,):
            raise TubeError(f"contact has shape {contact.shape}, expected ({n},)")
        off = np.flatnonzero((contact != 0) & (contact != 1))
        if off.size:
            k = int(off[0])
            raise TubeError(f"contact[{k}] is {clip_repr(contact[k].item())}, expected 0 or 1")
        put("mean", _read_only(mean))
        put("covariance", _read_only(cov))
        put("contact", _read_only(contact.astype(np.int8)))

        keys = list(self.key_steps)
        for i, k in enumerate(keys):
            if not _is_int(k):
                raise TubeError(f"key_steps[{i}] is {clip_repr(k)}, expected an integer step index")
        keys = [int(k) for k in keys]
        if len(keys) < 2 or keys[0] != 0 or keys[-1] != n - 1:
            raise TubeError(
                f"key_steps {clip_repr(keys)} must start at 0 and end at the last step {n - 1}"
            )
        for i in range(1, len(keys)):
            if keys[i] <= keys[i - 1]:
                raise TubeError(
                    f"key_steps[{i}] = {clip_repr(keys[i])} does not come after "
                    f"key_steps[{i - 1}] = {clip_repr(keys[i - 1])}; key steps must be strictly "
                    "increasing"
                )
        put("key_steps", keys)

        if not isinstance(self.environment, Environment):
            raise TubeError(
                f"environment must be an Environment, got {type(self.environment).__name__}"
            )
        try:
            env = environment_from_obj(
                environment_to_obj(self.environment), "environment", allow_empty=True
            )
        except EnvironmentFileError as exc:
            raise TubeError(str(exc).replace("<environment>", "environment")) from exc
        if env.positions and env.dim != d:
            raise TubeError(f"environment is {env.dim}-D but the tube is {d}-D")
        put("environment", env)

        if not isinstance(self.variables, list | tuple):
            raise TubeError(f"variables must be a list, got {type(self.variables).__name__}")
        variables = [_jsonable(v) for v in self.variables]
        for i, var in enumerate(variables):
            _check_variable(var, f"variables[{i}]", len(keys), d, env)
        put("variables", variables)

        if self.orientation is not None:
            orientation = _jsonable(self.orientation)
            _check_orientation(orientation, n)
            put("orientation", orientation)

    @property
    def n_steps(self) -> int:
        """Number of steps N."""
        return int(self.mean.shape[0])

    @property
    def dim(self) -> int:
        """Spatial dimension d (2 or 3)."""
        return int(self.mean.shape[1])

    @property
    def duration(self) -> float:
        """Time from the first to the last step, ``(N - 1) * dt`` [s]."""
        return (self.n_steps - 1) * self.dt

    def id(self) -> str:
        """A short stable hash of the content: 12 hex digits of SHA-256 of canonical JSON.

        Everything but ``created`` is hashed, so the same tube learned twice has the same id
        and any change of content (a number, a label, the environment) gives another one.
        """
        obj = tube_to_obj(self)
        del obj["created"]
        canonical = json.dumps(obj, sort_keys=True, separators=(",", ":"), allow_nan=False)
        return hashlib.sha256(canonical.encode("utf-8")).hexdigest()[:12]

    def __eq__(self, other: object) -> bool:
        if not isinstance(other, Tube):
            return NotImplemented
        return tube_to_obj(self) == tube_to_obj(other)

    def __hash__(self) -> int:
        return hash(self.id())


def tube_to_obj(tube: Tube) -> dict[str, Any]:
    """The JSON value of a tube (a new dict; members in the order the file format writes them).

    The tube's identity (:meth:`Tube.id`, ``==``) is this value; :mod:`learner.io.tube_file`
    writes it as bytes.
    """
    obj: dict[str, Any] = {
        "schema": SCHEMA,
        "label": tube.label,
        "dt": tube.dt,
        "dimension": tube.dim,
        "frame": tube.frame,
        "n_demonstrations": tube.n_demonstrations,
        "created": tube.created,
        "key_steps": list(tube.key_steps),
        "variables": copy.deepcopy(tube.variables),
        "environment": environment_to_obj(tube.environment),
    }
    if tube.orientation is not None:
        obj["orientation"] = copy.deepcopy(tube.orientation)
    obj["contact"] = tube.contact.astype(int).tolist()
    obj["mean"] = tube.mean.tolist()
    obj["covariance"] = tube.covariance.tolist()
    return obj


def _check_variable(var: Any, where: str, n_keys: int, d: int, env: Environment) -> None:
    """Check one motion-variable JSON object in place (converting its numbers to floats)."""
    if not isinstance(var, dict):
        raise TubeError(f"{where} must be an object, got {type(var).__name__}")
    missing = [k for k in _VARIABLE_KEYS if k not in var]
    extra = sorted(str(k) for k in set(var) - set(_VARIABLE_KEYS))
    if missing or extra:
        raise TubeError(
            f"{where} must have exactly the keys {list(_VARIABLE_KEYS)}; missing {missing}, "
            f"unknown {clip_repr(extra)}"
        )
    kind, quantity = var["kind"], var["quantity"]
    if not isinstance(kind, str) or kind not in VARIABLE_KINDS:
        raise TubeError(
            f"{where}.kind is {clip_repr(kind)}, expected one of {list(VARIABLE_KINDS)}"
        )
    if not isinstance(quantity, str) or quantity not in VARIABLE_QUANTITIES:
        raise TubeError(
            f"{where}.quantity is {clip_repr(quantity)}, expected one of "
            f"{list(VARIABLE_QUANTITIES)}"
        )
    key = var["key"]
    if not _is_int(key) or not 0 <= key < n_keys:
        raise TubeError(
            f"{where}.key is {clip_repr(key)}, expected a key-time index in [0, {n_keys - 1}]"
        )
    var["key"] = int(key)
    ref = var["ref_key"]
    if kind == "relmot":
        if not _is_int(ref) or not 0 <= ref < n_keys or ref == key:
            raise TubeError(
                f"{where}.ref_key is {clip_repr(ref)}, expected a key-time index in "
                f"[0, {n_keys - 1}] other than key {key}"
            )
        var["ref_key"] = int(ref)
    elif ref is not None:
        raise TubeError(f"{where}.ref_key is {clip_repr(ref)}, expected null for a {kind} variable")
    obj = var["object"]
    if kind == "relobj":
        if not isinstance(obj, str) or obj not in env.positions:
            raise TubeError(
                f"{where}.object is {clip_repr(obj)}, expected a point of the environment "
                f"{clip_repr(sorted(env.positions))}"
            )
    elif obj is not None:
        raise TubeError(f"{where}.object is {clip_repr(obj)}, expected null for a {kind} variable")
    mean = float_array(var["mean"], f"{where}.mean", TubeError)
    cov = float_array(var["covariance"], f"{where}.covariance", TubeError)
    m = mean.shape[0] if mean.ndim == 1 else -1
    if mean.ndim != 1 or not 1 <= m <= 4 or (quantity == "position" and m != d):
        size = f"{d}" if quantity == "position" else "1 to 4"
        raise TubeError(f"{where}.mean has shape {mean.shape}, expected ({size},) for {quantity}")
    if cov.shape != (m, m):
        raise TubeError(f"{where}.covariance has shape {cov.shape}, expected ({m}, {m})")
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        raise TubeError(f"{where} holds non-finite values")
    scale = float(np.abs(cov).max())
    with np.errstate(over="ignore"):  # an overflow to inf reads as asymmetric
        asym = float(np.abs(cov - cov.T).max())
    if asym > SYMMETRY_RTOL * scale:
        raise TubeError(f"{where}.covariance is not symmetric: {clip_repr(cov.tolist())}")
    eig = np.linalg.eigvalsh(cov)
    if eig[0] < -SYMMETRY_RTOL * float(np.abs(eig).max()):
        raise TubeError(
            f"{where}.covariance is not positive semi-definite (eigenvalues {eig.tolist()})"
        )
    var["mean"] = mean.tolist()
    var["covariance"] = cov.tolist()


def _check_orientation(ori: Any, n: int) -> None:
    """Check the orientation JSON object in place (converting its numbers to floats)."""
    if not isinstance(ori, dict):
        raise TubeError(f"orientation must be an object, got {type(ori).__name__}")
    if set(ori) != {"kind", "mean", "covariance"}:
        raise TubeError(
            f"orientation must have exactly the keys ['kind', 'mean', 'covariance'], got "
            f"{clip_repr(sorted(str(key) for key in ori))}"
        )
    kind = ori["kind"]
    if not isinstance(kind, str) or kind not in _ORIENTATION_SHAPES:
        raise TubeError(f"orientation.kind is {clip_repr(kind)}, expected 'yaw' or 'quaternion'")
    m, k = _ORIENTATION_SHAPES[kind]
    mean = float_array(ori["mean"], "orientation.mean", TubeError)
    cov = float_array(ori["covariance"], "orientation.covariance", TubeError)
    if mean.shape != (n, m):
        raise TubeError(f"orientation.mean has shape {mean.shape}, expected ({n}, {m}) for {kind}")
    if cov.shape != (n, k, k):
        raise TubeError(
            f"orientation.covariance has shape {cov.shape}, expected ({n}, {k}, {k}) for {kind}"
        )
    finite = np.isfinite(mean).all(axis=1)
    if not finite.all():
        s = int(np.flatnonzero(~finite)[0])
        raise TubeError(
            f"orientation.mean[{s}] holds non-finite values {clip_repr(mean[s].tolist())}"
        )
    if kind == "quaternion":
        with np.errstate(over="ignore"):  # |q| of [1e300, 0, 0, 0] overflows: not unit
            norms = np.linalg.norm(mean, axis=1)
        off = np.flatnonzero(np.abs(norms - 1.0) > UNIT_QUATERNION_TOL)
        if off.size:
            s = int(off[0])
            raise TubeError(
                f"orientation.mean[{s}] = {mean[s].tolist()} is not a unit quaternion "
                f"(norm {norms[s]:.9g})"
            )
    check_covariances(cov, "orientation.covariance")
    ori["mean"] = mean.tolist()
    ori["covariance"] = cov.tolist()


__all__ = [
    "MAX_STEPS",
    "UNIT_QUATERNION_TOL",
    "VARIABLE_KINDS",
    "VARIABLE_QUANTITIES",
    "Tube",
    "utc_now_iso",
]
