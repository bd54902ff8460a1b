"""Fuzzing of the tube reader, :func:`learner.io.tube_file.tube_from_json` (``pft.tube/1``).

Valid documents are random tubes (SPD covariances, key steps, motion variables, an
environment, an orientation part), written by the writer or re-encoded in another layout.
Besides the JSON mutations every decoder gets: ``wrong_shape`` (rows, steps or sizes that do
not agree), ``non_spd`` (a covariance asymmetric, negative or indefinite, zero or of rank
one), ``time_backwards`` (a step that is not positive, key steps out of order).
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
    JsonPath,
    JsonRules,
    dumps,
    from_docs,
    get_at,
    json_mutations,
    merge,
    padded,
    path_text,
    set_at,
)
from fuzz_environment import environment_objs, expected_environment
from fuzz_values import (
    float_arrays,
    iso_times,
    moderate,
    psd_matrices,
    spd_stacks,
    true_norms,
    unit_rows,
)
from hypothesis import assume
from hypothesis import strategies as st

from learner.demonstration import Environment
from learner.errors import LearnerError, TubeError
from learner.io import tube_file
from learner.io.environment_file import environment_from_json
from learner.tube import SCHEMA, Tube, tube_to_obj

TUBE_SOURCE = "fuzz:pft/athlete/tube"
"""The source name the decoder is given; every rejection must name it."""


@st.composite
def tubes(draw: st.DrawFn) -> Tube:
    """A random valid tube: SPD covariances, key steps, variables, environment, orientation."""
    n = draw(st.integers(2, 8))
    d = draw(st.sampled_from([2, 3]))
    mean = draw(float_arrays((n, d)))
    cov = draw(spd_stacks(n, d))
    contact = np.array(draw(st.lists(st.sampled_from([0, 1]), min_size=n, max_size=n)))
    inner = draw(st.sets(st.integers(1, n - 2), max_size=n)) if n > 2 else set()
    keys = [0, *sorted(inner), n - 1]
    env_obj = draw(environment_objs(d, min_size=0))
    environment = expected_environment(env_obj)
    variables = []
    for _ in range(draw(st.integers(0, 3))):
        kinds = ["abs", "relmot"] + (["relobj"] if env_obj else [])
        kind = draw(st.sampled_from(kinds))
        quantity = draw(st.sampled_from(["position", "orientation"]))
        m = d if quantity == "position" else draw(st.integers(1, 4))
        key = draw(st.integers(0, len(keys) - 1))
        ref = (key + draw(st.integers(1, len(keys) - 1))) % len(keys)  # any key but ``key``
        variables.append(
            {
                "kind": kind,
                "quantity": quantity,
                "key": key,
                "ref_key": ref if kind == "relmot" else None,
                "object": draw(st.sampled_from(sorted(env_obj))) if kind == "relobj" else None,
                "mean": draw(st.lists(moderate, min_size=m, max_size=m)),
                "covariance": draw(psd_matrices(m)),
            }
        )
    orientation: dict[str, Any] | None = None
    ori = draw(st.sampled_from([None, "yaw", "quaternion"]))
    if ori == "yaw":
        orientation = {
            "kind": "yaw",
            "mean": draw(float_arrays((n, 1))).tolist(),
            "covariance": draw(spd_stacks(n, 1)).tolist(),
        }
    elif ori == "quaternion":
        q = draw(float_arrays((n, 4)))
        assume(bool(np.all(true_norms(q) > 1e-3)))
        orientation = {
            "kind": "quaternion",
            "mean": unit_rows(q).tolist(),
            "covariance": draw(spd_stacks(n, 3)).tolist(),
        }
    return Tube(
        label=draw(st.text(min_size=1, max_size=12)),
        dt=draw(st.floats(1e-6, 10.0)),
        frame=draw(
            st.sampled_from(["world", "base_link", "tool"]) | st.text(min_size=1, max_size=6)
        ),
        mean=mean,
        covariance=cov,
        contact=contact,
        key_steps=keys,
        variables=variables,
        environment=environment,
        n_demonstrations=draw(st.integers(1, 10_000)),
        created=draw(iso_times()),
        orientation=orientation,
    )


@st.composite
def tube_docs(draw: st.DrawFn) -> Doc:
    """A valid tube document: the writer's layout, or the same object re-encoded."""
    made = draw(tubes())
    obj = tube_to_obj(made)
    layout = draw(st.sampled_from(["writer", "compact", "indented", "sorted"]))
    if layout == "writer":
        payload = tube_file.tube_to_json(made)
    elif layout == "compact":
        payload = json.dumps(obj, separators=(",", ":"), ensure_ascii=False).encode("utf-8")
    elif layout == "indented":
        payload = json.dumps(obj, indent=1).encode("utf-8")
    else:
        payload = json.dumps(obj, sort_keys=True).encode("utf-8")
    return Doc(obj, payload, made)


@functools.cache
def tube_oversize_payload() -> bytes:
    """A valid tube padded with spaces to one byte past the default cap (64 MiB + 1)."""
    made = Tube(
        label="padded",
        dt=0.1,
        frame="world",
        mean=np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]),
        covariance=np.array([np.eye(3), np.eye(3)]),
        contact=np.array([0, 0]),
        key_steps=[0, 1],
        variables=[],
        environment=Environment(positions={}),
        n_demonstrations=1,
        created="2025-01-31T12:00:00.000Z",
    )
    return padded(tube_file.tube_to_json(made), tube_file.DEFAULT_MAX_BYTES + 1)


def _covariance_paths(obj: Mapping[str, Any]) -> list[tuple[JsonPath, bool]]:
    """(path, must be positive definite) of every covariance matrix of a tube object."""
    out: list[tuple[JsonPath, bool]] = [(("covariance", k), True) for k in range(len(obj["mean"]))]
    out += [(("variables", i, "covariance"), False) for i in range(len(obj["variables"]))]
    if "orientation" in obj:
        out += [(("orientation", "covariance", k), True) for k in range(len(obj["mean"]))]
    return out


def _tube_non_spd(draw: st.DrawFn, doc: Doc) -> Case:
    path, definite = draw(st.sampled_from(_covariance_paths(doc.obj)))
    c = np.array(get_at(doc.obj, path), dtype=np.float64)
    k = c.shape[0]
    scale = float(np.abs(c).max()) or 1.0
    choices = ["asymmetric", "negative_definite", "indefinite"]
    if definite:
        choices += ["zero", "rank_one"]
    if k == 1:
        choices = [c for c in choices if c not in ("asymmetric", "indefinite", "rank_one")]
    defect = draw(st.sampled_from(choices))
    if defect == "asymmetric":
        c = c.copy()
        c[0, 1] += 1e-3 * scale
    elif defect == "negative_definite":
        c = -(scale + 1.0) * np.eye(k)
    elif defect == "indefinite":
        c = scale * np.eye(k)
        c[0, 0] = -scale
    elif defect == "zero":
        c = np.zeros((k, k))
    else:
        c = np.ones((k, k)) * scale
    new = set_at(doc.obj, path, c.tolist())
    return Case("non_spd", dumps(new), "invalid", note=f"{path_text(path)}: {defect}")


def _tube_out_of_bounds(draw: st.DrawFn, doc: Doc) -> Case:
    """Beyond the format's bounds: more than MAX_STEPS steps, or a position covariance whose
    standard deviation is under 1e-4 m or over 1e3 m along some axis (otherwise valid)."""
    from learner.tube import MAX_STEPS

    obj = doc.obj
    n, d = len(obj["mean"]), obj["dimension"]
    which = draw(st.sampled_from(["steps", "tiny", "huge"]))
    if which == "steps":
        reps = MAX_STEPS // n + 1
        new = dict(obj)
        for key in ("mean", "covariance", "contact"):
            new[key] = obj[key] * reps
        return Case("out_of_bounds", dumps(new), "invalid", note=f"{n * reps} steps")
    k = draw(st.integers(0, n - 1))
    std = draw(st.floats(1e-9, 9e-5)) if which == "tiny" else draw(st.floats(1.1e3, 1e6))
    c = np.eye(d) * std**2
    c[0, 0] = 1e-2  # one axis within the bounds: the other(s) out
    new = set_at(obj, ("covariance", k), c.tolist())
    return Case("out_of_bounds", dumps(new), "invalid", note=f"covariance[{k}]: std {std:g} m")


def _tube_wrong_shape(draw: st.DrawFn, doc: Doc) -> Case:
    obj = doc.obj
    n, d = len(obj["mean"]), obj["dimension"]
    k = draw(st.integers(0, n - 1))
    other = 5 - d
    change = draw(
        st.sampled_from(
            [
                "mean_row_dropped",
                "covariance_step_dropped",
                "contact_step_dropped",
                "contact_step_added",
                "mean_row_other_dimension",
                "covariance_other_size",
                "covariance_row_short",
                "dimension_field_other",
            ]
        )
    )
    if change == "mean_row_dropped":
        new = set_at(obj, ("mean",), obj["mean"][:-1] if n > 2 else obj["mean"][:1] * 3)
    elif change == "covariance_step_dropped":
        new = set_at(obj, ("covariance",), obj["covariance"][:-1])
    elif change == "contact_step_dropped":
        new = set_at(obj, ("contact",), obj["contact"][:-1])
    elif change == "contact_step_added":
        new = set_at(obj, ("contact",), [*obj["contact"], 0])
    elif change == "mean_row_other_dimension":
        new = set_at(obj, ("mean", k), [0.0] * other)
    elif change == "covariance_other_size":
        new = set_at(obj, ("covariance", k), np.eye(other).tolist())
    elif change == "covariance_row_short":
        new = set_at(obj, ("covariance", k, d - 1), [1.0] * (d - 1))
    else:
        new = set_at(obj, ("dimension",), other)
    return Case("wrong_shape", dumps(new), "invalid", note=f"{change} (step {k})")


def _tube_time_backwards(draw: st.DrawFn, doc: Doc) -> Case:
    obj = doc.obj
    keys = list(obj["key_steps"])
    n = len(obj["mean"])
    change = draw(
        st.sampled_from(
            [
                "dt_zero",
                "dt_negative",
                "dt_negative_zero",
                "keys_reversed",
                "key_repeated",
                "keys_swapped",
                "first_key_not_zero",
                "last_key_not_last_step",
                "key_negative",
            ]
        )
    )
    if change.startswith("dt"):
        value = {"dt_zero": 0.0, "dt_negative": -obj["dt"], "dt_negative_zero": -0.0}[change]
        new = set_at(obj, ("dt",), value)
    else:
        if change == "keys_reversed":
            keys = keys[::-1]
        elif change == "key_repeated":
            keys.insert(1, keys[0])
        elif change == "keys_swapped":
            keys[0], keys[1] = keys[1], keys[0]
        elif change == "first_key_not_zero":
            keys[0] = 1
        elif change == "last_key_not_last_step":
            keys[-1] = n
        else:
            keys = [-1, *keys]
        new = set_at(obj, ("key_steps",), keys)
    return Case("time_backwards", dumps(new), "invalid", note=change)


def same_tube(result: object, case: Case) -> bool:
    """Equal tubes (their JSON objects are equal, numbers exactly)."""
    return isinstance(result, Tube) and result == case.expected


def tube_decoder() -> Decoder:
    """:func:`learner.io.tube_file.tube_from_json` under fuzzing."""
    docs = tube_docs()
    rules = JsonRules(
        schema_key="schema",
        schema_value=SCHEMA,
        finite_only=True,
        duplicates_rejected=True,
        cap=tube_file.DEFAULT_MAX_BYTES,
        oversize=tube_oversize_payload,
    )
    mutations = merge(
        json_mutations(docs, rules),
        {
            "wrong_shape": from_docs(docs, _tube_wrong_shape),
            "non_spd": from_docs(docs, _tube_non_spd),
            "time_backwards": from_docs(docs, _tube_time_backwards),
            "out_of_bounds": from_docs(docs, _tube_out_of_bounds),
        },
    )

    def decode(case: Case, workdir: Path) -> object:
        return tube_file.tube_from_json(case.payload, TUBE_SOURCE, **case.kwargs)

    return Decoder(
        name="tube",
        function="learner.io.tube_file.tube_from_json",
        error=TubeError,
        root=LearnerError,
        decode=decode,
        names_where=lambda exc, case, workdir: TUBE_SOURCE in str(exc),
        same=same_tube,
        mutations=mutations,
    )


def small_tube(label: str = "by_hand") -> Tube:
    """A valid three-step 2-D tube written out by hand (for tests that need one tube)."""
    return Tube(
        label=label,
        dt=0.5,
        frame="world",
        mean=np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
        covariance=np.array([np.eye(2) * 0.1, np.eye(2) * 0.2, np.eye(2) * 0.3]),
        contact=np.array([0, 1, 0]),
        key_steps=[0, 1, 2],
        variables=[],
        environment=environment_from_json('{"box": [1.0, 0.0]}'),
        n_demonstrations=3,
        created="2025-01-31T12:00:00.000Z",
    )
