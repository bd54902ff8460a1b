"""Fuzzing of the status decoder, :func:`pft.codec.decode_status` (``pft.status/1``).

Valid documents are statuses with daemon facts (``extra``, any JSON), as the executor
publishes them. Besides the JSON mutations every decoder gets (numbers may be NaN here, and
``extra`` may nest deeply), ``bad_value`` breaks one member (an unknown mode, a float or a
boolean for the iteration count, a non-boolean ``inside``, a missing member, ...).
"""

from __future__ import annotations

import json
import math
from typing import Any

from fuzz_codec import codec_names_where
from fuzz_engine import (
    DELETE,
    Case,
    Decoder,
    Doc,
    JsonPath,
    JsonRules,
    dumps,
    from_docs,
    json_mutations,
    json_values,
    merge,
    set_at,
)
from fuzz_values import finite
from hypothesis import strategies as st

from executor.state import MODES, Status
from pft import codec
from pft.errors import PftError


@st.composite
def statuses(draw: st.DrawFn) -> codec.StatusMessage:
    """A random status with daemon facts, as the executor publishes it."""
    status = Status(
        stamp=draw(finite),
        mode=draw(st.sampled_from(MODES)),  # type: ignore[arg-type]
        tube_id=draw(st.text(max_size=12)),
        progress=draw(st.floats(0.0, 1.0)),
        step=draw(st.floats(0.0, 1e4)),
        mahalanobis=draw(st.floats(0.0, 1e6) | st.just(math.nan)),
        inside=draw(st.booleans()),
        slack=draw(st.floats(0.0, 1e3)),
        solve_time_ms=draw(st.floats(0.0, 1e3)),
        iterations=draw(st.integers(0, 10_000)),
        last_error=draw(st.none() | st.text(max_size=40)),
        gripper_closed=draw(st.booleans()),
        tick_time_ms=draw(st.floats(0.0, 1e3)),
    )
    extra = draw(st.dictionaries(st.text(max_size=10), json_values, max_size=4))
    return codec.StatusMessage(status=status, extra=extra)


@st.composite
def status_docs(draw: st.DrawFn) -> Doc:
    """A valid status document as :func:`pft.codec.encode_status` writes it."""
    message = draw(statuses())
    payload = codec.encode_status(message.status, message.extra)
    return Doc(json.loads(payload), payload, message)


def same_status(result: object, case: Case) -> bool:
    """Equal status fields (NaN equal to NaN) and equal daemon facts."""
    if not isinstance(result, codec.StatusMessage):
        return False
    a, b = result.status.to_dict(), case.expected.status.to_dict()
    return a == b and dict(result.extra) == dict(case.expected.extra)


def _status_bad_value(draw: st.DrawFn, doc: Doc) -> Case:
    required = ["mode", "tube_id", "iterations", "inside", "stamp", "progress", "step", "slack"]
    problem = draw(
        st.sampled_from(
            [
                "mode_unknown",
                "iterations_float",
                "iterations_boolean",
                "inside_not_boolean",
                "stamp_null",
                "tube_id_number",
                "extra_not_object",
                "missing",
                "number_boolean",
            ]
        )
    )
    value: Any
    path: JsonPath
    if problem == "missing":
        path, value = (draw(st.sampled_from(required)),), DELETE
    elif problem == "mode_unknown":
        path, value = ("mode",), draw(st.sampled_from(["running", "IDLE", "", "done "]))
    elif problem == "iterations_float":
        path, value = ("iterations",), 1.5
    elif problem == "iterations_boolean":
        path, value = ("iterations",), True
    elif problem == "inside_not_boolean":
        path, value = ("inside",), draw(st.sampled_from([1, 0, "true", None]))
    elif problem == "stamp_null":
        path, value = ("stamp",), None
    elif problem == "tube_id_number":
        path, value = ("tube_id",), 5
    elif problem == "extra_not_object":
        path, value = ("extra",), draw(st.sampled_from([[], "x", 1]))
    else:
        path, value = (draw(st.sampled_from(["progress", "slack", "solve_time_ms"])),), False
    shown = "deleted" if value is DELETE else repr(value)
    return Case(
        "bad_value", dumps(set_at(doc.obj, path, value)), "invalid", note=f"{path[0]} := {shown}"
    )


def status_decoder() -> Decoder:
    """:func:`pft.codec.decode_status` under fuzzing."""
    docs = status_docs()
    rules = JsonRules(
        schema_key="schema",
        schema_value=codec.STATUS_SCHEMA,
        finite_only=False,
        duplicates_rejected=False,
        deep_any=lambda path: bool(path) and path[0] == "extra",
    )
    mutations = merge(
        json_mutations(docs, rules), {"bad_value": from_docs(docs, _status_bad_value)}
    )
    return Decoder(
        name="status",
        function="pft.codec.decode_status",
        error=codec.CodecError,
        root=PftError,
        decode=lambda case, workdir: codec.decode_status(case.payload),
        names_where=codec_names_where("status"),
        same=same_status,
        mutations=mutations,
    )
