"""Property-based fuzzing of every decoder: the test-suite share.

Each (decoder, mutation) pair runs EXAMPLES cases of ``fuzz_strategies`` (about 200-300 per
decoder, deterministic: ``derandomize=True``); ``benchmarks/bench_fuzz.py`` runs the same
strategies with at least 10 000 cases per decoder and prints the table. A case passes when
the decoder accepts a valid document and gives back exactly what was generated, or rejects
with its documented error (a subclass of the package root) whose message names the source
or the field; anything else (another exception, a numpy RuntimeWarning, a wrong value, an
invalid document accepted) fails with the input and the traceback.

The pinned cases at the end are inputs the fuzzing found, written out by hand.
"""

import json
import math
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TypeVar

import numpy as np
import pytest
import scipy.io
from fuzz_strategies import (
    LASA_DIR,
    TUBE_SOURCE,
    Case,
    Decoder,
    decoders,
    dumps,
    environment_oversize_payload,
    json_paths,
    lasa_seed_files,
    nested,
    path_text,
    run_case,
    savemat_bytes,
    set_at,
    tube_oversize_payload,
    unit_rows,
)
from hypothesis import HealthCheck, Phase, given, settings

from learner.errors import DatasetError, DemonstrationError, EnvironmentFileError
from learner.io.demo_files import read_demonstration
from learner.io.environment_file import DEFAULT_MAX_BYTES as ENVIRONMENT_CAP
from learner.io.environment_file import environment_from_json
from learner.io.lasa import read_lasa
from learner.io.tube_file import DEFAULT_MAX_BYTES as TUBE_CAP
from learner.io.tube_file import tube_from_json, tube_to_json, tube_to_obj
from learner.tube import Tube

T = TypeVar("T")

EXAMPLES = 20
"""Cases per (decoder, mutation) pair in the test suite."""

DECODERS = decoders()
PAIRS = [(d.name, m) for d in DECODERS.values() for m in d.mutations]

FUZZ = settings(
    max_examples=EXAMPLES,
    derandomize=True,
    # No shrinking: a failure reports the case as generated (the pinned tests below hold the
    # minimal inputs), which keeps a failing run as fast as a passing one.
    phases=[Phase.explicit, Phase.generate],
    database=None,
    deadline=None,
    suppress_health_check=[
        HealthCheck.too_slow,
        HealthCheck.data_too_large,
        HealthCheck.filter_too_much,
        HealthCheck.large_base_example,
    ],
)


@pytest.fixture(scope="module")
def workdir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return tmp_path_factory.mktemp("fuzz")


@pytest.mark.parametrize(("decoder", "mutation"), PAIRS, ids=[f"{d}-{m}" for d, m in PAIRS])
def test_decoder_accepts_or_rejects_clearly(decoder: str, mutation: str, workdir: Path) -> None:
    spec = DECODERS[decoder]

    @FUZZ
    @given(spec.mutations[mutation])
    def check(case: Case) -> None:
        outcome = run_case(spec, case, workdir)
        assert outcome.ok, outcome.describe(case)

    check()


def test_every_decoder_is_fuzzed_with_the_issue_mutations() -> None:
    assert list(DECODERS) == [
        "tube",
        "environment",
        "state",
        "command",
        "status",
        "disturbance",
        "demonstration_csv",
        "lasa",
    ]
    for spec in DECODERS.values():
        assert issubclass(spec.error, spec.root)
        assert "valid" in spec.mutations and "truncated" in spec.mutations
    for name in ("tube", "environment", "status", "disturbance"):
        assert {"wrong_type", "non_finite", "deep_nesting", "invalid_utf8", "random_bytes"} <= set(
            DECODERS[name].mutations
        )
    assert {"non_spd", "time_backwards", "unknown_schema", "oversize", "wrong_shape"} <= set(
        DECODERS["tube"].mutations
    )
    assert {"times_backwards", "non_finite", "ragged"} <= set(
        DECODERS["demonstration_csv"].mutations
    )


# --------------------------------------------------------------------------------------------
# the helpers, by hand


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


def test_oversize_payloads_are_valid_documents_just_too_large() -> None:
    env = environment_oversize_payload()
    assert len(env) == ENVIRONMENT_CAP + 1
    assert json.loads(env) == {"box": [2.0, 3.5], "bin": [7.1, 1.2]}
    padded = tube_oversize_payload()
    assert len(padded) == TUBE_CAP + 1
    assert padded.startswith(b'{\n  "schema": "pft.tube/1"') and padded.rstrip().endswith(b"}")
    body = padded.replace(b" " * 1000, b"")
    assert isinstance(tube_from_json(body, "trimmed"), Tube)  # valid once the padding is gone


def test_lasa_mutations_start_from_the_shared_dataset() -> None:
    names = [name for name, _ in lasa_seed_files()]
    assert "GShape.mat" in names, f"the LASA dataset is expected at {LASA_DIR}"


def _tube(label: str = "by_hand") -> Tube:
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


def test_run_case_verdicts_by_hand(workdir: Path) -> None:
    spec = DECODERS["tube"]
    made = _tube()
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
    other = _tube("someone_else")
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


# --------------------------------------------------------------------------------------------
# pinned inputs the fuzzing found (each must be rejected with the documented error)


def _tube_obj(**change: object) -> dict[str, object]:
    obj = tube_to_obj(_tube())
    obj.update(change)
    return obj


def _tube_text(obj: dict[str, object], path: tuple[str | int, ...], literal: str) -> bytes:
    token = "\x00raw0\x00"
    return dumps(set_at(obj, path, token), {token: literal})


BIG = "1" + "0" * 400  # 10^400: a JSON integer no float64 holds
DIGITS = "7" * 5000  # more digits than Python converts to int by default

PINNED_REJECTIONS = [
    ("tube", "dt_10e400", _tube_text(_tube_obj(), ("dt",), BIG)),
    ("tube", "mean_10e400", _tube_text(_tube_obj(), ("mean", 0, 0), BIG)),
    ("tube", "covariance_10e400", _tube_text(_tube_obj(), ("covariance", 1, 0, 0), BIG)),
    (
        "tube",
        "singular_covariance",
        dumps(
            _tube_obj(covariance=[np.eye(2).tolist(), [[2.0, 2.0], [2.0, 2.0]], np.eye(2).tolist()])
        ),
    ),
    ("status", "nested_1e5", nested(100_000, "array").encode()),
    ("status", "digits_5000", f'{{"schema": "pft.status/1", "stamp": {DIGITS}}}'.encode()),
    (
        "status",
        "mahalanobis_10e400",
        b'{"schema": "pft.status/1", "stamp": 1.0, "mode": "idle", "tube_id": "", "progress": 0, '
        b'"step": 0, "mahalanobis": ' + BIG.encode() + b', "inside": false, "slack": 0, '
        b'"solve_time_ms": 0, "iterations": 0, "last_error": null}',
    ),
    (
        "status",
        "surrogate_in_string",
        b'{"schema": "pft.status/1", "stamp": 1.0, "mode": "idle", "tube_id": "a\xed\xa0\x80", '
        b'"progress": 0, "step": 0, "mahalanobis": null, "inside": false, "slack": 0, '
        b'"solve_time_ms": 0, "iterations": 0, "last_error": null}',
    ),
    ("disturbance", "nested_1e5", nested(100_000, "object").encode()),
    (
        "disturbance",
        "digits_5000",
        f'{{"schema": "pft.disturbance/1", "duration": {DIGITS}}}'.encode(),
    ),
    (
        "disturbance",
        "force_10e400",
        f'{{"schema": "pft.disturbance/1", "type": "tool_force", "force": [{BIG}, 0, 0], '
        '"duration": 1}'.encode(),
    ),
    ("disturbance", "type_array", b'{"schema": "pft.disturbance/1", "type": []}'),
    ("disturbance", "type_object", b'{"schema": "pft.disturbance/1", "type": {}}'),
]


@pytest.mark.parametrize(
    ("decoder", "payload"),
    [(d, p) for d, _, p in PINNED_REJECTIONS],
    ids=[f"{d}-{name}" for d, name, _ in PINNED_REJECTIONS],
)
def test_pinned_inputs_are_rejected_clearly(decoder: str, payload: bytes, workdir: Path) -> None:
    case = Case("pinned", payload, "invalid")
    outcome = run_case(DECODERS[decoder], case, workdir)
    assert outcome.verdict == "rejected", outcome.describe(case)


def test_pinned_singular_covariance_is_exactly_singular() -> None:
    # The pinned tube's covariance[1] is [[2, 2], [2, 2]]: eigenvalues 0 and 4 by hand.
    np.testing.assert_array_equal(np.linalg.eigvalsh(np.array([[2.0, 2.0], [2.0, 2.0]])), [0, 4])


HUGE_QUATERNION = [1e308, 1e308, 0.0, 0.0]  # finite, norm sqrt(2) * 1e308 overflows a double


def _strict_call(fn: Callable[..., T], *args: object) -> T:
    """``fn(*args)`` with RuntimeWarnings (numpy overflow) raised as errors."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return fn(*args)


def test_pinned_huge_quaternion_in_environment_is_normalised_or_rejected() -> None:
    text = json.dumps({"box": {"position": [0, 0], "quaternion": HUGE_QUATERNION}})
    h = 1 / math.sqrt(2)
    try:
        env = _strict_call(environment_from_json, text, "pinned")
    except EnvironmentFileError as exc:
        assert "pinned: entry 'box'" in str(exc)
        return
    np.testing.assert_allclose(env.orientations["box"], [h, h, 0.0, 0.0])


def test_pinned_huge_quaternion_in_demonstration_is_normalised_or_rejected(tmp_path: Path) -> None:
    path = tmp_path / "huge_q.csv"
    path.write_text(
        "t,effector.x,effector.y,effector.qw,effector.qx,effector.qy,effector.qz,contact\n"
        "0.0,0.0,0.0,1e308,1e308,0.0,0.0,0\n"
        "0.1,0.0,0.0,1.0,0.0,0.0,0.0,0\n"
    )
    h = 1 / math.sqrt(2)
    try:
        demo = _strict_call(read_demonstration, path)
    except DemonstrationError as exc:
        assert str(path) in str(exc) and exc.line == 2
        return
    np.testing.assert_allclose(demo.orientations["effector"][0], [h, h, 0.0, 0.0])


def test_pinned_complex_lasa_positions_are_rejected(tmp_path: Path) -> None:
    path = tmp_path / "Complex.mat"
    demo = {
        "pos": np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]]) + 1j,
        "t": np.array([[0.0, 0.1, 0.2]]),
    }
    cells = np.empty((1, 1), dtype=object)
    cells[0, 0] = demo
    path.write_bytes(savemat_bytes({"demos": cells, "dt": 0.1}))
    assert np.iscomplexobj(scipy.io.loadmat(path, simplify_cells=True)["demos"]["pos"])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # judged by the result alone here
        with pytest.raises(DatasetError, match=r"Complex\.mat: demos\[0\]\.pos"):
            read_lasa(path)
