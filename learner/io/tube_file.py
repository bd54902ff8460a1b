"""The tube file format ``pft.tube/1``: JSON of a :class:`~learner.tube.Tube`.

The format is described by ``learner/io/schemas/tube.schema.json`` (JSON Schema draft
2020-12). :func:`tube_from_json` parses, validates against the schema and then checks what the
schema cannot express (shapes across fields, finiteness, symmetric positive definite
covariances, key steps), naming the JSON path or step index of the first defect. The same
bytes are a file (:func:`write_tube`, :func:`read_tube`) and the Zenoh payload of
``pft/<robot>/tube``.
"""

from __future__ import annotations

import functools
import json
import math
from collections.abc import Callable
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np

from learner.errors import LearnerError, TubeError
from learner.io.atomic import atomic_write
from learner.io.environment_file import environment_from_obj
from learner.io.safe_json import clip_repr, float_array, load_json
from learner.tube import SCHEMA, Tube, tube_to_obj

DEFAULT_MAX_BYTES = 64 * 1024 * 1024
"""Largest tube payload accepted by default [bytes]: 64 MiB, about 250 000 steps of a 3-D tube
(a step of full-precision floats takes about 265 bytes of JSON)."""

_MAX_MESSAGE = 240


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
    arrays (mean, covariance, contact): those are checked by a compiled predicate, and only
    when it fails does the standard keyword run, to name the offending item. Its speed-up is
    measured in ``docs/learner.md`` (The tube file).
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
    if error.validator == "maxItems" and isinstance(error.instance, list):
        # jsonschema's message quotes the whole (long) array: say how long it is instead
        message = f"{len(error.instance)} items, more than the limit of {error.validator_value}"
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
            :func:`learner.covariance.check_covariances`), bad key steps, dt <= 0.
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
    "SCHEMA",
    "read_tube",
    "tube_from_json",
    "tube_from_obj",
    "tube_schema",
    "tube_to_json",
    "tube_to_obj",
    "write_tube",
]
