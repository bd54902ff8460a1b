"""The fuzzing engine by hand: JSON path helpers, raw tokens, unit quaternions, verdicts."""

import json
import math
from pathlib import Path

import numpy as np
from fuzz_engine import Case, Decoder, dumps, json_paths, nested, path_text, run_case, set_at
from fuzz_strategies import decoders
from fuzz_tube import TUBE_SOURCE, small_tube
from fuzz_values import unit_rows

from learner.io.tube_file import tube_to_json


def test_json_paths_and_set_at_by_hand() -> None:
    doc = {"a": [1, {"b": 2}], "c": None}
    assert json_paths(doc) == [(), ("a",), ("a", 0), ("a", 1), ("a", 1, "b"), ("c",)]
    assert path_text(("a", 1, "b")) == "$.a[1].b"
    changed = set_at(doc, ("a", 1, "b"), "x")
    assert changed == {"a": [1, {"b": "x"}], "c": None}
    assert doc == {"a": [1, {"b": 2}], "c": None}  # the input is not modified
    assert set_at(doc, (), 5) == 5


def test_raw_tokens_and_nesting_by_hand() -> None:
    token = "\x00raw0\x00"
    assert dumps({"x": token, "y": [1]}, {token: "1e400"}) == b'{"x": 1e400, "y": [1]}'
    assert nested(3, "array") == "[[[null]]]"
    assert nested(2, "object") == '{"a":{"a":null}}'
    deep = nested(100_000, "array")
    assert len(deep) == 200_004 and deep.startswith("[[[") and deep.endswith("]]]")


def test_unit_rows_does_not_overflow() -> None:
    h = 1 / math.sqrt(2)
    np.testing.assert_allclose(unit_rows(np.array([[1e308, 1e308, 0.0, 0.0]])), [[h, h, 0, 0]])
    np.testing.assert_allclose(unit_rows(np.array([[0.0, 3.0, 0.0, 4.0]])), [[0, 0.6, 0, 0.8]])
    q = np.array([[1.0, 0.0, 0.0, 0.0]])
    assert unit_rows(q).tobytes() == q.tobytes()  # unit rows are kept bit for bit


def test_run_case_verdicts_by_hand(workdir: Path) -> None:
    spec = decoders()["tube"]
    made = small_tube()
    good = tube_to_json(made)
    assert run_case(spec, Case("valid", good, "valid", made), workdir).verdict == "accepted"
    cut = run_case(spec, Case("truncated", good[:40], "invalid"), workdir)
    assert cut.verdict == "rejected"
    assert cut.exception == "TubeError" and cut.message.startswith(TUBE_SOURCE)
    # '{\n' + '  "schema": "pft.tube/1",\n' is 28 bytes; the next 12 are '  "label": "', so the cut
    # leaves a string open at line 3, column 12.
    assert good[:40].endswith(b'\n  "label": "')
    assert "invalid JSON at line 3, column 12" in cut.message
    assert run_case(spec, Case("x", good, "invalid"), workdir).verdict == "wrongly_accepted"
    assert run_case(spec, Case("x", good[:40], "valid", made), workdir).verdict == (
        "wrongly_rejected"
    )
    other = small_tube("someone_else")
    assert run_case(spec, Case("x", good, "valid", other), workdir).verdict == "wrong_value"


def test_run_case_reports_an_uncaught_exception_with_its_frame(workdir: Path) -> None:
    # The standard library's own JSON parser as the decoder: it lets RecursionError through.
    stdlib = Decoder(
        name="json",
        function="json.loads",
        error=json.JSONDecodeError,
        root=ValueError,
        decode=lambda case, _: json.loads(case.payload),
        names_where=lambda exc, case, _: "line" in str(exc),
        same=lambda result, case: result == case.expected,
        mutations={},
    )
    deep = run_case(stdlib, Case("deep", nested(100_000, "array").encode(), "invalid"), workdir)
    assert deep.verdict == "uncaught" and deep.exception == "RecursionError"
    assert "RecursionError" in deep.trace
    rejected = run_case(stdlib, Case("cut", b'{"a": ', "invalid"), workdir)
    assert rejected.verdict == "rejected" and "line 1 column 7" in rejected.message
