"""The tube: a probabilistic flow tube as data, and its JSON format ``pft.tube/1``.

A tube is what the learner hands to the executor: at each of ``N`` steps ``dt`` seconds apart,
the Gaussian ``N(mean[k], covariance[k])`` of the effector position, whether the effector
holds an object, the key steps (first, last and every change of contact), the motion variables
it was made from and the environment it was made for.

The JSON format is described by ``learner/io/schemas/tube.schema.json`` (JSON Schema draft
2020-12). :func:`tube_from_json` parses, validates against the schema and then checks what the
schema cannot express (shapes across fields, finiteness, symmetric positive definite
covariances, key steps), naming the JSON path or step index of the first defect. The same
bytes are a file (:func:`write_tube`, :func:`read_tube`) and the Zenoh payload of
``pft/<robot>/tube``.

A :class:`Tube` is checked when it is made, holds read-only copies of its arrays, and so is
valid for its whole life; :meth:`Tube.id` is a short hash of its content.
"""

from __future__ import annotations

import copy
import functools
import hashlib
import json
import math
import re
from collections.abc import Callable
from dataclasses import dataclass
from datetime import UTC, datetime
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from learner.demonstration import Environment, FloatArray
from learner.errors import EnvironmentFileError, LearnerError, TubeError
from learner.io.atomic import atomic_write
from learner.io.environment_file import environment_from_obj, environment_to_obj
from learner.io.safe_json import clip_repr, finite_float, float_array, load_json

SCHEMA = "pft.tube/1"
"""The value of the ``schema`` member of every tube this module writes and reads."""

DEFAULT_MAX_BYTES = 64 * 1024 * 1024
"""Largest tube payload accepted by default [bytes]: 64 MiB, about 250 000 steps of a 3-D tube
(a step of full-precision floats takes about 265 bytes of JSON)."""

SYMMETRY_RTOL = 1e-9
"""Relative tolerance of the symmetry check: ``max|C - C^T| <= SYMMETRY_RTOL * max|C|``."""

MIN_EIGENVALUE_RATIO = 1e-12
"""Conditioning floor of a tube covariance: its smallest eigenvalue must be > 0 and more than
``MIN_EIGENVALUE_RATIO`` times its largest (condition number below 10^12). A Cholesky
factorisation alone is not enough: it succeeds on the singular ``[[2, 2], [2, 2]]``
(eigenvalues 0 and 4) through rounding, and the executor inverts these matrices."""

UNIT_QUATERNION_TOL = 1e-6
"""Largest accepted ``| |q| - 1 |`` of the quaternions of an orientation tube."""

VARIABLE_KINDS = ("abs", "relobj", "relmot")
VARIABLE_QUANTITIES = ("position", "orientation")
_VARIABLE_KEYS = ("kind", "quantity", "key", "ref_key", "object", "mean", "covariance")
_ORIENTATION_SHAPES = {"yaw": (1, 1), "quaternion": (4, 3)}  # kind -> (mean size, cov size)
_CREATED = re.compile(
    r"[0-9]{4}-[0-9]{2}-[0-9]{2}T[0-9]{2}:[0-9]{2}:[0-9]{2}(\.[0-9]{1,6})?(Z|\+00:00)"
)
_MAX_MESSAGE = 240


def utc_now_iso() -> str:
    """The current time as ISO 8601 UTC with milliseconds, e.g. ``2025-01-31T12:00:00.000Z``."""
    return datetime.now(UTC).isoformat(timespec="milliseconds").replace("+00:00", "Z")


# --------------------------------------------------------------------------------------------
# covariance helpers


def regularize_covariances(cov: FloatArray, floor: float) -> FloatArray:
    """Make covariances symmetric with every eigenvalue at least ``floor``.

    Each matrix is symmetrised, ``(C + C^T) / 2``; where its smallest eigenvalue is below
    ``floor`` it is rebuilt from its eigendecomposition with the eigenvalues below ``floor``
    raised to ``floor`` (eigenvectors kept). Matrices already at or above the floor are only
    symmetrised. The tube maker uses this so that the covariance of steps where every
    demonstration agrees (e.g. the common end point of LASA shapes) is a small ball instead
    of a singular matrix, which a tube must not hold.

    Args:
        cov: covariances, shape (N, d, d) or (d, d) [m^2]; not modified.
        floor: smallest eigenvalue to keep [m^2], finite and > 0.

    Returns:
        A new array of the shape of ``cov``, symmetric positive definite.

    Raises:
        TubeError: ``floor`` is not a positive finite number, or ``cov`` is not square or
            holds non-finite values.
    """
    if not (isinstance(floor, int | float) and math.isfinite(floor) and floor > 0):
        raise TubeError(f"regularize_covariances: floor must be a finite number > 0, got {floor}")
    c = np.asarray(cov, dtype=np.float64)
    if c.ndim not in (2, 3) or c.shape[-1] != c.shape[-2]:
        raise TubeError(
            f"regularize_covariances: cov has shape {c.shape}, expected (N, d, d) or (d, d)"
        )
    if not np.all(np.isfinite(c)):
        raise TubeError("regularize_covariances: cov holds non-finite values")
    batch = c.reshape((-1, *c.shape[-2:]))
    sym = 0.5 * (batch + np.swapaxes(batch, -1, -2))
    w, v = np.linalg.eigh(sym)
    low = w[:, 0] < floor
    if np.any(low):
        lifted = np.maximum(w[low], floor)
        rebuilt = (v[low] * lifted[:, None, :]) @ np.swapaxes(v[low], -1, -2)
        sym[low] = 0.5 * (rebuilt + np.swapaxes(rebuilt, -1, -2))
    return sym.reshape(c.shape)


def check_covariances(cov: NDArray[np.float64], name: str) -> None:
    """Check a stack of covariances: finite, symmetric, positive definite and well conditioned.

    A matrix passes when it is finite, ``max|C - C^T| <= SYMMETRY_RTOL * max|C|``, and its
    eigenvalues ``w_min <= ... <= w_max`` (of its lower triangle) satisfy ``w_min > 0`` and
    ``w_min > MIN_EIGENVALUE_RATIO * w_max``.

    Args:
        cov: covariances, shape (N, k, k).
        name: the field's name in messages, e.g. ``"covariance"``.

    Raises:
        TubeError: naming ``name[step]`` and what is wrong, e.g.
            ``covariance[17] is not positive definite (eigenvalues [...])`` or
            ``covariance[3] is nearly singular: ...``.
    """
    finite = np.isfinite(cov).all(axis=(1, 2))
    if not finite.all():
        k = int(np.flatnonzero(~finite)[0])
        raise TubeError(f"{name}[{k}] holds non-finite values {clip_repr(cov[k].tolist())}")
    with np.errstate(over="ignore"):  # 1e308 - (-1e308) is inf: asymmetric, as it should be
        asym = np.abs(cov - np.swapaxes(cov, 1, 2)).max(axis=(1, 2), initial=0.0)
    scale = np.abs(cov).max(axis=(1, 2), initial=0.0)
    bad = np.flatnonzero(asym > SYMMETRY_RTOL * scale)
    if bad.size:
        k = int(bad[0])
        raise TubeError(
            f"{name}[{k}] is not symmetric: max |C - C^T| = {asym[k]:.3g} exceeds "
            f"{SYMMETRY_RTOL:g} x max |C| = {scale[k]:.3g}"
        )
    if cov.shape[0] == 0 or cov.shape[-1] == 0:
        return
    # ascending, shape (N, k); from the lower triangle (symmetric to SYMMETRY_RTOL, checked above)
    eig = np.linalg.eigvalsh(cov)
    low, high = eig[:, 0], eig[:, -1]
    indefinite = np.flatnonzero(~(low > 0.0))
    if indefinite.size:
        k = int(indefinite[0])
        raise TubeError(
            f"{name}[{k}] is not positive definite (eigenvalues "
            f"{np.array2string(eig[k], precision=6, separator=', ')})"
        )
    singular = np.flatnonzero(~(low > MIN_EIGENVALUE_RATIO * high))
    if singular.size:
        k = int(singular[0])
        raise TubeError(
            f"{name}[{k}] is nearly singular: its smallest eigenvalue {low[k]:.3g} is not above "
            f"{MIN_EIGENVALUE_RATIO:g} x its largest {high[k]:.3g}"
        )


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
        mean: tube centre, shape (N, d), N >= 2, d in {2, 3} [m].
        covariance: position covariance per step, shape (N, d, d), symmetric positive
            definite [m^2].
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
        finite = np.isfinite(mean).all(axis=1)
        if not finite.all():
            k = int(np.flatnonzero(~finite)[0])
            raise TubeError(f"mean[{k}] holds non-finite values {clip_repr(mean[k].tolist())}")
        cov = float_array(self.covariance, "covariance", TubeError)
        if cov.shape != (n, d, d):
            raise TubeError(f"covariance has shape {cov.shape}, expected ({n}, {d}, {d})")
        check_covariances(cov, "covariance")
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


# --------------------------------------------------------------------------------------------
# JSON


def tube_to_obj(tube: Tube) -> dict[str, Any]:
    """The JSON value of a tube (a new dict; members in the order they are written)."""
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


def tube_to_json(tube: Tube) -> bytes:
    """Serialise a tube as ``pft.tube/1`` JSON (UTF-8).

    One member per line, one step (or variable) per line inside ``mean``, ``covariance`` and
    ``variables``, floats in ``repr`` precision: :func:`tube_from_json` gives back the same
    numbers exactly, and the text diffs well. The output is validated against the schema.

    Returns:
        The bytes of the file / Zenoh payload, ending with a newline.
    """
    obj = tube_to_obj(tube)
    _schema_error(obj, "tube_to_json")  # a bug here, never the caller's: the Tube is valid
    # Numeric arrays are encoded in one call each, then split into one step per line at the
    # separators between steps ("], [" between rows of mean, "]], [[" between matrices);
    # brackets never occur inside numbers, so the split is exact.
    splits = {"mean": ("], [", "],\n    ["), "covariance": ("]], [[", "]],\n    [[")}
    parts = []
    for key, value in obj.items():
        if key in splits and value:
            sep, line_break = splits[key]
            body = json.dumps(value, allow_nan=False)[1:-1].replace(sep, line_break)
            text = f"[\n    {body}\n  ]"
        elif key == "variables" and value:
            rows = ",\n".join("    " + json.dumps(v, allow_nan=False) for v in value)
            text = f"[\n{rows}\n  ]"
        else:
            text = json.dumps(value, allow_nan=False)
        parts.append(f"  {json.dumps(key)}: {text}")
    return ("{\n" + ",\n".join(parts) + "\n}\n").encode("utf-8")


@functools.cache
def tube_schema() -> dict[str, Any]:
    """The JSON Schema of ``pft.tube/1`` (``learner/io/schemas/tube.schema.json``), parsed once.

    The returned dict is shared: do not modify it.
    """
    text = resources.files("learner.io").joinpath("schemas", "tube.schema.json").read_text("utf-8")
    schema: dict[str, Any] = json.loads(text)
    return schema


_Predicate = Callable[[Any], bool]
_COMPILED: dict[int, tuple[object, _Predicate | None]] = {}


def _compile(schema: object) -> _Predicate | None:
    """A fast, sound test for the plain numeric-array subschemas of the tube schema.

    Handles only schemas made of ``type`` ("number", "integer" or "array"), ``minItems``,
    ``maxItems``, ``items`` (recursively), ``enum`` of integers, and ``description``; returns
    None for anything else. The predicate is sound one way: True means the JSON Schema
    semantics accept the instance; False only means "ask the real validator", which then
    reports the error. Exact ``int``/``float`` types are required (``bool`` is not a number).
    """
    if not isinstance(schema, dict) or not set(schema) <= {
        "type",
        "minItems",
        "maxItems",
        "items",
        "enum",
        "description",
    }:
        return None
    kind = schema.get("type")
    if "enum" in schema:
        values = schema["enum"]
        if kind is not None or "items" in schema or not all(type(v) is int for v in values):
            return None
        allowed = frozenset(values)
        return lambda x: type(x) is int and x in allowed
    if kind == "number":
        return lambda x: type(x) is float or type(x) is int
    if kind == "integer":
        return lambda x: type(x) is int
    if kind != "array":
        return None
    lo = schema.get("minItems", 0)
    hi = schema.get("maxItems", math.inf)
    inner = _compile(schema["items"]) if "items" in schema else (lambda x: True)
    if inner is None:
        return None
    check = inner
    return lambda x: type(x) is list and lo <= len(x) <= hi and all(map(check, x))


def _compiled(schema: object) -> _Predicate | None:
    """:func:`_compile` of ``schema``, cached by identity (the cache keeps ``schema`` alive)."""
    entry = _COMPILED.get(id(schema))
    if entry is None:
        entry = (schema, _compile(schema))
        _COMPILED[id(schema)] = entry
    return entry[1]


@functools.cache
def _validator() -> Any:
    """The schema validator, built (and the schema itself checked) on first use.

    It is the draft 2020-12 validator with a fast path for the ``items`` of the big numeric
    arrays (mean, covariance, contact): those are checked by a compiled predicate (about 60
    times faster than the standard keyword on a 1000-step 3-D tube), and only when it fails
    does the standard keyword run, to name the offending item.
    """
    from jsonschema import Draft202012Validator, validators

    standard_items = Draft202012Validator.VALIDATORS["items"]

    def items(validator: Any, items: Any, instance: Any, schema: dict[str, Any]) -> Any:
        if type(instance) is list and "prefixItems" not in schema:
            predicate = _compiled(items)
            if predicate is not None and all(map(predicate, instance)):
                return
        yield from standard_items(validator, items, instance, schema)

    schema = tube_schema()
    Draft202012Validator.check_schema(schema)
    return validators.extend(Draft202012Validator, {"items": items})(schema)


def _schema_error(obj: object, source: str) -> None:
    """Raise TubeError for the most relevant schema violation of ``obj``, if any."""
    from jsonschema.exceptions import best_match

    try:
        error = best_match(_validator().iter_errors(obj))
    except RecursionError as exc:
        raise TubeError(f"{source}: JSON nested too deeply to validate") from exc
    if error is None:
        return
    message = error.message
    if len(message) > _MAX_MESSAGE:
        message = message[:_MAX_MESSAGE] + " ..."
    raise TubeError(f"{source}: {error.json_path}: {message}")


def _check_rows(obj: dict[str, Any], source: str) -> None:
    """Per-step shape checks that name the step (the schema allows 2- or 3-long rows)."""
    d = obj["dimension"]
    n = len(obj["mean"])
    for k, row in enumerate(obj["mean"]):
        if len(row) != d:
            raise TubeError(f"{source}: mean[{k}] has {len(row)} values, expected dimension {d}")
    if len(obj["covariance"]) != n:
        raise TubeError(f"{source}: covariance has {len(obj['covariance'])} steps but mean has {n}")
    for k, mat in enumerate(obj["covariance"]):
        if len(mat) != d or any(len(r) != d for r in mat):
            cols = "x".join(str(len(r)) for r in mat)
            raise TubeError(
                f"{source}: covariance[{k}] has rows of {cols} values, expected {d} x {d}"
            )
    if len(obj["contact"]) != n:
        raise TubeError(f"{source}: contact has {len(obj['contact'])} steps but mean has {n}")


def tube_from_obj(obj: object, source: str = "<tube>") -> Tube:
    """Build a tube from a parsed JSON value: schema, then shapes and numbers.

    Args:
        obj: the value parsed from ``pft.tube/1`` JSON.
        source: names the input in messages.

    Returns:
        The tube.

    Raises:
        TubeError: naming ``source`` and the JSON path or step at fault.
    """
    if not isinstance(obj, dict):
        raise TubeError(f"{source}: a tube must be a JSON object, got {type(obj).__name__}")
    if "schema" not in obj:
        raise TubeError(f"{source}: not a pft tube: no 'schema' member (expected {SCHEMA!r})")
    if obj["schema"] != SCHEMA:
        raise TubeError(
            f"{source}: unknown tube schema {clip_repr(obj['schema'])}; this reader understands "
            f"{SCHEMA!r}"
        )
    _schema_error(obj, source)
    _check_rows(obj, source)
    try:
        environment = environment_from_obj(obj["environment"], "environment", allow_empty=True)
        return Tube(
            label=obj["label"],
            dt=obj["dt"],
            frame=obj["frame"],
            mean=float_array(obj["mean"], "mean", TubeError),
            covariance=float_array(obj["covariance"], "covariance", TubeError),
            contact=np.array(obj["contact"], dtype=np.int8),
            key_steps=obj["key_steps"],
            variables=obj["variables"],
            environment=environment,
            n_demonstrations=obj["n_demonstrations"],
            created=obj["created"],
            orientation=obj.get("orientation"),
        )
    except LearnerError as exc:
        raise TubeError(f"{source}: {exc}") from exc


def tube_from_json(
    data: bytes | str, source: str = "<tube>", *, max_bytes: int = DEFAULT_MAX_BYTES
) -> Tube:
    """Parse and check ``pft.tube/1`` JSON (a file's content or a Zenoh payload).

    Args:
        data: UTF-8 JSON bytes or text.
        source: names the input in messages (a path, a Zenoh key).
        max_bytes: payloads larger than this are rejected before parsing [bytes].

    Returns:
        The tube.

    Raises:
        TubeError: too large, not UTF-8, not JSON (line, column), nested too deeply,
            duplicate keys, a lone surrogate escape, an unknown schema version, a schema
            violation (JSON path), inconsistent shapes, non-finite numbers (NaN, Infinity,
            ``1e400``, an integer beyond a double), a covariance that is not symmetric,
            positive definite and well conditioned (step index, see
            :func:`check_covariances`), bad key steps, dt <= 0.
    """
    # NaN and Infinity literals parse here so that the checks name the step at fault.
    obj = load_json(data, source, max_bytes=max_bytes, error=TubeError, allow_nan=True)
    return tube_from_obj(obj, source)


def write_tube(path: str | Path, tube: Tube) -> None:
    """Write a tube file atomically (:func:`learner.io.atomic.atomic_write`; parents created)."""
    atomic_write(path, tube_to_json(tube))


def read_tube(path: str | Path, *, max_bytes: int = DEFAULT_MAX_BYTES) -> Tube:
    """Read and check a tube file.

    Args:
        path: the file.
        max_bytes: larger files are rejected without being read [bytes].

    Raises:
        TubeError: the file cannot be read or is not a valid tube (message starts with path).
    """
    p = Path(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise TubeError(f"{path}: {size} bytes is more than the limit of {max_bytes} bytes")
        data = p.read_bytes()
    except OSError as exc:
        raise TubeError(f"{path}: cannot read the file: {exc.strerror or exc}") from exc
    return tube_from_json(data, str(path), max_bytes=max_bytes)


__all__ = [
    "DEFAULT_MAX_BYTES",
    "MIN_EIGENVALUE_RATIO",
    "SCHEMA",
    "Tube",
    "check_covariances",
    "read_tube",
    "regularize_covariances",
    "tube_from_json",
    "tube_from_obj",
    "tube_schema",
    "tube_to_json",
    "tube_to_obj",
    "utc_now_iso",
    "write_tube",
]
