"""Fuzzing of the environment reader, :func:`learner.io.environment_file.environment_from_json`.

Valid documents are environments of 2-D or 3-D points in every entry form (a bare position,
a position with a yaw or a quaternion), in several layouts; besides the JSON mutations every
decoder gets, ``bad_entry`` breaks one point (a reserved or malformed name, a position of
the wrong length, mixed dimensions, a zero quaternion, an unknown key, ...).
"""

from __future__ import annotations

import functools
import json
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np
from fuzz_engine import (
    Case,
    Decoder,
    Doc,
    JsonRules,
    dumps,
    from_docs,
    json_mutations,
    merge,
    padded,
)
from fuzz_values import finite, point_names, quaternion_arrays, same_orientations, unit_rows
from hypothesis import strategies as st

from learner.demonstration import Environment
from learner.errors import EnvironmentFileError, LearnerError
from learner.io import environment_file

ENVIRONMENT_SOURCE = "fuzz:pft/athlete/environment"
"""The source name the decoder is given; every rejection must name it."""


@st.composite
def environment_objs(draw: st.DrawFn, dim: int, min_size: int = 1) -> dict[str, Any]:
    """A valid environment JSON object of ``dim``-D points (every entry form)."""
    names = draw(st.lists(point_names, min_size=min_size, max_size=4, unique=True))
    obj: dict[str, Any] = {}
    for name in names:
        coords = st.integers(-1000, 1000) | finite
        position = draw(st.lists(coords, min_size=dim, max_size=dim))
        form = draw(st.sampled_from(["bare", "position", "yaw", "quaternion"]))
        if form == "bare":
            obj[name] = position
        elif form == "position":
            obj[name] = {"position": position}
        elif form == "yaw":
            obj[name] = {"position": position, "yaw": draw(finite)}
        else:
            q = draw(quaternion_arrays(1))[0].tolist()
            obj[name] = {"position": position, "quaternion": q}
    return obj


def expected_environment(obj: Mapping[str, Any]) -> Environment:
    """The environment a valid JSON object stands for (computed without the decoder)."""
    positions: dict[str, np.ndarray] = {}
    orientations: dict[str, np.ndarray] = {}
    for name, entry in obj.items():
        if isinstance(entry, list):
            positions[name] = np.array(entry, dtype=np.float64)
            continue
        positions[name] = np.array(entry["position"], dtype=np.float64)
        if "yaw" in entry:
            orientations[name] = np.array(float(entry["yaw"]))
        elif "quaternion" in entry:
            orientations[name] = unit_rows(np.array(entry["quaternion"]))[0]
    return Environment(positions=positions, orientations=orientations)


def same_environment(a: Environment, b: Environment) -> bool:
    """Equal points, positions exactly, orientations to 1e-12 (quaternions are normalised)."""
    if list(a.positions) != list(b.positions) or set(a.orientations) != set(b.orientations):
        return False
    if any(not np.array_equal(a.positions[k], b.positions[k]) for k in a.positions):
        return False
    return same_orientations(a.orientations, b.orientations)


@st.composite
def environment_docs(draw: st.DrawFn) -> Doc:
    """A valid environment document (or ``{}`` with ``allow_empty=True``), in various layouts."""
    if draw(st.integers(0, 9)) == 0:
        return Doc({}, b"{}", Environment(positions={}), {"allow_empty": True})
    obj = draw(environment_objs(draw(st.sampled_from([2, 3]))))
    indent = draw(st.sampled_from([None, 0, 2]))
    payload = json.dumps(obj, indent=indent, ensure_ascii=draw(st.booleans())).encode("utf-8")
    if draw(st.booleans()):
        payload = b"\xef\xbb\xbf" + payload  # a byte-order mark is allowed
    return Doc(obj, payload, expected_environment(obj))


@functools.cache
def environment_oversize_payload() -> bytes:
    """A valid environment padded with spaces to one byte past the default cap."""
    obj = {"box": [2.0, 3.5], "bin": [7.1, 1.2]}
    return padded(json.dumps(obj).encode(), environment_file.DEFAULT_MAX_BYTES + 1)


def _environment_bad_entry(draw: st.DrawFn, doc: Doc) -> Case:
    obj = doc.obj if doc.obj else {"box": [1.0, 2.0]}
    name = draw(st.sampled_from(sorted(obj)))
    entry = obj[name]
    position = entry if isinstance(entry, list) else entry["position"]
    dim = len(position)
    problem = draw(
        st.sampled_from(
            [
                "effector",
                "bad_name",
                "short",
                "long",
                "mixed_dims",
                "zero_quaternion",
                "yaw_and_quaternion",
                "unknown_key",
                "no_position",
                "boolean",
                "empty",
            ]
        )
    )
    new: Any = dict(obj)
    if problem == "effector":
        new["effector"] = position
    elif problem == "bad_name":
        bad = draw(st.sampled_from(["1box", "a b", "", "a.b", "bö", "-a", "a/b"]))
        new[bad] = position
    elif problem == "short":
        new[name] = position[:1]
    elif problem == "long":
        new[name] = [*position, 0.0, 0.0][:4]
    elif problem == "mixed_dims":
        new["other_dimension"] = [0.0] * (5 - dim)
    elif problem == "zero_quaternion":
        new[name] = {"position": position, "quaternion": [0.0, 0.0, 0.0, draw(st.floats(0, 1e-7))]}
    elif problem == "yaw_and_quaternion":
        new[name] = {"position": position, "yaw": 0.1, "quaternion": [1.0, 0.0, 0.0, 0.0]}
    elif problem == "unknown_key":
        new[name] = {"position": position, draw(st.sampled_from(["pos", "Yaw", "frame"])): 1.0}
    elif problem == "no_position":
        new[name] = {"yaw": 0.1}
    elif problem == "boolean":
        new[name] = [True, *position[1:]]
    else:
        new = {}
    return Case("bad_entry", dumps(new), "invalid", note=f"entry {name!r}: {problem}")


def environment_decoder() -> Decoder:
    """:func:`learner.io.environment_file.environment_from_json` under fuzzing."""
    docs = environment_docs()
    rules = JsonRules(
        schema_key=None,
        schema_value=None,
        finite_only=True,
        duplicates_rejected=True,
        cap=environment_file.DEFAULT_MAX_BYTES,
        oversize=environment_oversize_payload,
    )
    mutations = merge(
        json_mutations(docs, rules), {"bad_entry": from_docs(docs, _environment_bad_entry)}
    )

    def decode(case: Case, workdir: Path) -> object:
        return environment_file.environment_from_json(
            case.payload, ENVIRONMENT_SOURCE, **case.kwargs
        )

    return Decoder(
        name="environment",
        function="learner.io.environment_file.environment_from_json",
        error=EnvironmentFileError,
        root=LearnerError,
        decode=decode,
        names_where=lambda exc, case, workdir: ENVIRONMENT_SOURCE in str(exc),
        same=lambda result, case: (
            isinstance(result, Environment) and same_environment(result, case.expected)
        ),
        mutations=mutations,
    )
