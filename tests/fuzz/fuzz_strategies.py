"""Fuzz cases for every decoder of the project, and the verdict of running one.

Shared by ``tests/fuzz/test_fuzz_decoders.py`` (a few hundred cases per decoder) and
``benchmarks/bench_fuzz.py`` (at least 10 000 per decoder). Nothing here is a stand-in: every
case is fed to the real decoder (files are written to disk for the CSV and LASA readers).

A :class:`Case` is one input and what the decoder must do with it:

* ``"valid"``: a document made by a generator (a random valid tube with SPD covariances, a
  random push, ...); the decoder must accept it and give back the generated value exactly
  (round trip).
* ``"invalid"``: a mutation that the decoder's contract rejects (truncated JSON, NaN, a
  non-SPD covariance, times going backwards, an unknown schema version, ...); the decoder
  must raise its documented error.
* ``"any"``: a mutation the contract may accept (a wrong type at a nullable path, random
  bytes, flipped bytes in a MATLAB file); the decoder must accept it or raise its
  documented error.

In every case an exception other than the documented one (``KeyError``, ``TypeError``,
``OverflowError``, ``RecursionError``, a numpy ``RuntimeWarning``, which is turned into an
error while the decoder runs) is a finding, and so is a documented error whose message does
not name the source or the field (:func:`run_case`).

Each decoder has a table of mutation strategies (:attr:`Decoder.mutations`, keyed by the
mutation's name) so that tests and the benchmark can report per mutation.
"""

from __future__ import annotations

import functools
import io
import json
import math
import struct
import traceback
import warnings
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from datetime import datetime
from pathlib import Path
from typing import Any, Literal

import numpy as np
import scipy.io
from hypothesis import assume
from hypothesis import strategies as st

from executor.state import MODES, Command, RobotState, Status
from learner import tube
from learner.demonstration import Environment
from learner.errors import (
    DatasetError,
    DemonstrationError,
    EnvironmentFileError,
    LearnerError,
    TubeError,
)
from learner.io import environment_file
from learner.io.demo_files import read_demonstration
from learner.io.lasa import read_lasa
from pft import codec
from pft.errors import PftError
from pft.sim import disturbance as dist

Expect = Literal["valid", "invalid", "any"]
JsonPath = tuple[str | int, ...]

PROJECT_ROOT = Path(__file__).resolve().parents[2]
LASA_DIR = PROJECT_ROOT.parent / "shared" / "datasets" / "lasa"
"""The shared LASA subset; its files are truncated and corrupted by the LASA mutations."""

TUBE_SOURCE = "fuzz:pft/athlete/tube"
ENVIRONMENT_SOURCE = "fuzz:pft/athlete/environment"

NESTING_DEPTHS = (2, 64, 1_000, 100_000)
"""Depths of the deeply nested JSON put in place of a value (10^5 levels is the issue's)."""

NON_FINITE_LITERALS = ("NaN", "Infinity", "-Infinity", "1e400", "-1e400", "1E999")
"""JSON number tokens Python parses to NaN or an infinity (the first three are not JSON)."""

HUGE_INTEGER_LITERALS = ("1" + "0" * 400, "-" + "9" * 400, "7" * 5000)
"""Integers no float64 holds; the last has more digits than Python converts by default."""

BAD_UTF8 = (
    b"\xff",  # never valid
    b"\x80",  # a lone continuation byte
    b"\xc0\xaf",  # overlong encoding of '/'
    b"\xe2\x82",  # a truncated 3-byte sequence
    b"\xed\xa0\x80",  # a UTF-16 surrogate (U+D800) encoded as UTF-8
    b"\xf4\x90\x80\x80",  # beyond U+10FFFF
)

TYPE_SAMPLES: tuple[Any, ...] = (
    None,
    True,
    False,
    0,
    -7,
    0.5,
    -1e300,
    "",
    "x",
    "\u0000",
    "y" * 10_000,
    [],
    [0.0],
    [[1.0, 0.0], [0.0, 1.0]],
    {},
    {"a": 1},
)
"""Values put in place of a value of another JSON type (one of each type, a few shapes)."""

_DELETE = object()
"""Marker: delete the member instead of setting it."""


# --------------------------------------------------------------------------------------------
# cases and verdicts


@dataclass(frozen=True)
class Case:
    """One fuzz input and what the decoder must do with it.

    Attributes:
        mutation: the name of the mutation that made it (``"valid"`` for generated documents).
        payload: the bytes handed to the decoder (written to a file for file readers).
        expect: ``"valid"``, ``"invalid"`` or ``"any"`` (module docstring).
        expected: for ``"valid"``, the value the decoder must give back.
        note: what the mutation did, e.g. ``"$.mean[1][0] := NaN"``.
        kwargs: extra keyword arguments of the decoder (``max_bytes``, ``nq``, ...).
    """

    mutation: str
    payload: bytes
    expect: Expect
    expected: Any = None
    note: str = ""
    kwargs: Mapping[str, Any] = field(default_factory=dict)

    def excerpt(self, limit: int = 160) -> str:
        """The payload's first ``limit`` bytes as a Python literal, with its length."""
        head = repr(self.payload[:limit])
        more = f" ... ({len(self.payload)} bytes)" if len(self.payload) > limit else ""
        return head + more

    def _repr_pretty_(self, printer: Any, cycle: bool) -> None:
        """Hypothesis prints falsifying examples with this (the payload may be 64 MiB)."""
        printer.text(repr(self))

    def __repr__(self) -> str:
        return (
            f"Case(mutation={self.mutation!r}, expect={self.expect!r}, note={self.note!r}, "
            f"kwargs={dict(self.kwargs)!r}, payload={self.excerpt()})"
        )


Verdict = Literal[
    "accepted",
    "rejected",
    "uncaught",
    "unclear",
    "wrongly_accepted",
    "wrongly_rejected",
    "wrong_value",
]
GOOD_VERDICTS: tuple[Verdict, ...] = ("accepted", "rejected")


@dataclass(frozen=True)
class Outcome:
    """What a decoder did with a case.

    Attributes:
        verdict: ``accepted`` / ``rejected`` (with a clear documented error) are the good ones;
            ``uncaught`` (another exception), ``unclear`` (the documented error, but its
            message names neither source nor field), ``wrongly_accepted`` (an invalid case
            accepted), ``wrongly_rejected`` (a valid one rejected) and ``wrong_value`` (a
            valid one decoded to something else) are findings.
        exception: the exception's type name, or "".
        message: the exception's message, or a description of the wrong value.
        where: ``file:line in function`` of the innermost frame in the project, or "".
        trace: the formatted traceback of an uncaught exception, or "".
    """

    verdict: Verdict
    exception: str = ""
    message: str = ""
    where: str = ""
    trace: str = ""

    @property
    def ok(self) -> bool:
        """True for the verdicts that meet the contract."""
        return self.verdict in GOOD_VERDICTS

    def describe(self, case: Case) -> str:
        """A report of the outcome and its input, for an assertion message."""
        text = f"{self.verdict}: {self.exception} {self.message[:500]}\n  at {self.where}\n"
        text += f"  input: {case!r}"
        if self.trace:
            text += "\n" + self.trace
        return text


@dataclass(frozen=True)
class Decoder:
    """A decoder under fuzzing.

    Attributes:
        name: short name used in tables (``"tube"``).
        function: the decoder's dotted name (``"learner.tube.tube_from_json"``).
        error: the documented error class.
        root: the package's root error class (``error`` is a subclass of it).
        decode: runs the decoder on a case (``workdir`` holds files for file readers).
        names_where: whether a rejection's message names the source or the field.
        same: whether a decoded value equals the case's ``expected``.
        mutations: mutation name -> strategy of cases.
    """

    name: str
    function: str
    error: type[Exception]
    root: type[Exception]
    decode: Callable[[Case, Path], object]
    names_where: Callable[[Exception, Case, Path], bool]
    same: Callable[[object, Case], bool]
    mutations: Mapping[str, st.SearchStrategy[Case]]


def _where(exc: BaseException) -> str:
    frames = traceback.extract_tb(exc.__traceback__)
    ours = [f for f in frames if "/learner/" in f.filename or "/executor/" in f.filename]
    chosen = ours or frames
    if not chosen:
        return ""
    frame = chosen[-1]
    return f"{Path(frame.filename).name}:{frame.lineno} in {frame.name}"


def run_case(decoder: Decoder, case: Case, workdir: Path) -> Outcome:
    """Feed one case to its decoder and judge what happened.

    The decoder runs with numpy's (and every other) ``RuntimeWarning`` turned into an error,
    so a decoder that lets an overflow or a complex-to-real cast through is caught.

    Args:
        decoder: the decoder.
        case: the input.
        workdir: a folder for the files of file readers.

    Returns:
        The outcome; ``outcome.ok`` is False for a finding.
    """
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("error", RuntimeWarning)
            result = decoder.decode(case, workdir)
    except decoder.error as exc:
        message = str(exc)
        where = _where(exc)
        name = type(exc).__name__
        if not message.strip() or not decoder.names_where(exc, case, workdir):
            return Outcome("unclear", name, message, where)
        if case.expect == "valid":
            return Outcome("wrongly_rejected", name, message, where)
        return Outcome("rejected", name, message, where)
    except Exception as exc:  # every other exception is what the fuzzing looks for
        trace = "".join(traceback.format_exception(exc, limit=-8))
        return Outcome("uncaught", type(exc).__name__, str(exc)[:2000], _where(exc), trace)
    if case.expect == "invalid":
        return Outcome("wrongly_accepted", message=f"decoded to {type(result).__name__}")
    if case.expect == "valid" and not decoder.same(result, case):
        return Outcome("wrong_value", message=f"decoded to {result!r}"[:2000])
    return Outcome("accepted")


# --------------------------------------------------------------------------------------------
# JSON helpers


def json_kind(value: object) -> str:
    """The JSON type of a parsed value: null, boolean, number, string, array or object."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "boolean"
    if isinstance(value, int | float):
        return "number"
    if isinstance(value, str):
        return "string"
    if isinstance(value, list):
        return "array"
    return "object"


def json_paths(value: object, prefix: JsonPath = ()) -> list[JsonPath]:
    """Every path into a parsed JSON value, the root ``()`` first, depth first."""
    out = [prefix]
    if isinstance(value, dict):
        for key, item in value.items():
            out.extend(json_paths(item, (*prefix, key)))
    elif isinstance(value, list):
        for index, item in enumerate(value):
            out.extend(json_paths(item, (*prefix, index)))
    return out


def get_at(value: Any, path: JsonPath) -> Any:
    """The value at ``path``."""
    for step in path:
        value = value[step]
    return value


def set_at(value: Any, path: JsonPath, new: Any) -> Any:
    """A copy of ``value`` with the value at ``path`` replaced (or deleted, for ``_DELETE``).

    Only the containers along the path are copied; the input is not modified.
    """
    if not path:
        return new
    head, rest = path[0], path[1:]
    out: Any = dict(value) if isinstance(value, dict) else list(value)
    if new is _DELETE and not rest:
        del out[head]
    else:
        out[head] = set_at(value[head], rest, new)
    return out


def path_text(path: JsonPath) -> str:
    """A JSON path as text: ``$.mean[1][0]``."""
    return "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in path)


def dumps(value: object, raw: Mapping[str, str] | None = None) -> bytes:
    """UTF-8 JSON of ``value``; string values equal to a key of ``raw`` become its raw text.

    ``raw`` is how tokens that no Python value serialises to (``1e400``, 10^5 nested
    brackets, a 5000-digit integer) are put into a document.
    """
    text = json.dumps(value, ensure_ascii=False, allow_nan=True)
    for token, literal in (raw or {}).items():
        text = text.replace(json.dumps(token), literal)
    return text.encode("utf-8")


def _token(k: int = 0) -> str:
    return f"\x00raw{k}\x00"


def nested(depth: int, kind: str) -> str:
    """JSON text of ``depth`` nested arrays (``kind`` "array") or objects around a null."""
    if kind == "array":
        return "[" * depth + "null" + "]" * depth
    return '{"a":' * depth + "null" + "}" * depth


json_scalars = (
    st.none()
    | st.booleans()
    | st.integers(-(2**63), 2**63)
    | st.floats(allow_nan=False, allow_infinity=False)
    | st.text(max_size=8)
)
json_values = st.recursive(
    json_scalars,
    lambda inner: (
        st.lists(inner, max_size=4) | st.dictionaries(st.text(max_size=6), inner, max_size=4)
    ),
    max_leaves=12,
)
"""Arbitrary strict-JSON values (finite numbers)."""


@dataclass(frozen=True)
class Doc:
    """A valid document: its parsed JSON value, its bytes and the decoded value it stands for.

    Attributes:
        obj: the JSON value (plain dicts, lists, numbers, strings).
        payload: the bytes of a valid encoding of ``obj``.
        expected: what the decoder must return for ``payload``.
        kwargs: decoder keyword arguments that go with it.
    """

    obj: Any
    payload: bytes
    expected: Any
    kwargs: Mapping[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class JsonRules:
    """What a JSON decoder's contract says about the generic mutations.

    Attributes:
        schema_key: the member naming the format (``"schema"``), or None when there is none.
        schema_value: its only accepted value.
        finite_only: every number must be finite (NaN/Infinity anywhere is invalid).
        duplicates_rejected: duplicate keys in an object are invalid.
        cap: the documented default size cap [bytes], or None when there is none.
        oversize: builds a valid document padded past ``cap`` (only when ``cap`` is set).
        deep_any: paths where arbitrary nested JSON is allowed (e.g. status ``extra``).
    """

    schema_key: str | None
    schema_value: str | None
    finite_only: bool
    duplicates_rejected: bool
    cap: int | None = None
    oversize: Callable[[], bytes] | None = None
    deep_any: Callable[[JsonPath], bool] = lambda path: False


def _from_docs(
    docs: st.SearchStrategy[Doc], make: Callable[[st.DrawFn, Doc], Case]
) -> st.SearchStrategy[Case]:
    @st.composite
    def cases(draw: st.DrawFn) -> Case:
        return make(draw, draw(docs))

    return cases()


def _valid(draw: st.DrawFn, doc: Doc) -> Case:
    return Case("valid", doc.payload, "valid", doc.expected, "generated", doc.kwargs)


def _truncated(draw: st.DrawFn, doc: Doc) -> Case:
    # A proper prefix of a JSON object text that stops before its closing brace is never JSON.
    body = doc.payload.rstrip()
    cut = draw(st.integers(0, len(body) - 1))
    return Case("truncated", doc.payload[:cut], "invalid", note=f"first {cut} bytes")


def _invalid_utf8(draw: st.DrawFn, doc: Doc) -> Case:
    at = draw(st.integers(0, len(doc.payload)))
    bad = draw(st.sampled_from(BAD_UTF8))
    payload = doc.payload[:at] + bad + doc.payload[at:]
    return Case("invalid_utf8", payload, "invalid", note=f"{bad!r} inserted at byte {at}")


def _random_bytes(draw: st.DrawFn, doc: Doc) -> Case:
    return Case("random_bytes", draw(st.binary(max_size=2048)), "any", note="random bytes")


def _wrong_type(draw: st.DrawFn, doc: Doc) -> Case:
    path = draw(st.sampled_from(json_paths(doc.obj)))
    kind = json_kind(get_at(doc.obj, path))
    value = draw(st.sampled_from([v for v in TYPE_SAMPLES if json_kind(v) != kind]))
    shown = repr(value) if len(repr(value)) < 40 else f"{json_kind(value)} of {len(value)}"
    return Case(
        "wrong_type",
        dumps(set_at(doc.obj, path, value)),
        "any",
        note=f"{path_text(path)} := {shown}",
    )


def _wrong_shape_generic(draw: st.DrawFn, doc: Doc) -> Case:
    paths = [p for p in json_paths(doc.obj) if isinstance(get_at(doc.obj, p), list)]
    if not paths:
        return _wrong_type(draw, doc)
    path = draw(st.sampled_from(paths))
    items = list(get_at(doc.obj, path))
    op = draw(st.sampled_from(["drop_last", "repeat_last", "append_zero", "wrap", "empty"]))
    if op == "drop_last":
        new: Any = items[:-1]
    elif op == "repeat_last":
        new = [*items, items[-1]] if items else [0]
    elif op == "append_zero":
        new = [*items, 0.0]
    elif op == "wrap":
        new = [items]
    else:
        new = []
    return Case(
        "wrong_shape", dumps(set_at(doc.obj, path, new)), "any", note=f"{path_text(path)}: {op}"
    )


def _unknown_schema(key: str, known: str) -> Callable[[st.DrawFn, Doc], Case]:
    """A mutation setting member ``key`` (whose only accepted value is ``known``) otherwise."""
    stem, _, version = known.rpartition("/")
    others = [
        f"{stem}/{int(version) + 1}",
        f"{stem}/0",
        f"{stem}/{version}.1",
        f"{stem}/{version}0",
        known.upper(),
        known + " ",
        "",
        None,
        1,
        [known],
        _DELETE,
    ]

    def make(draw: st.DrawFn, doc: Doc) -> Case:
        value = draw(st.sampled_from(others))
        shown = "deleted" if value is _DELETE else repr(value)
        payload = dumps(set_at(doc.obj, (key,), value))
        return Case("unknown_schema", payload, "invalid", note=f"{key} := {shown}")

    return make


def _json_mutations(
    docs: st.SearchStrategy[Doc], rules: JsonRules
) -> dict[str, st.SearchStrategy[Case]]:
    """The mutations every JSON decoder gets, with verdicts from ``rules``."""

    def non_finite(draw: st.DrawFn, doc: Doc) -> Case:
        paths = [p for p in json_paths(doc.obj) if json_kind(get_at(doc.obj, p)) == "number"]
        path = draw(st.sampled_from(paths or [()]))
        huge = draw(st.booleans())
        literal = draw(st.sampled_from(HUGE_INTEGER_LITERALS if huge else NON_FINITE_LITERALS))
        # A huge integer is finite: a reader may take it where an integer is meant.
        expect: Expect = "invalid" if rules.finite_only and not huge else "any"
        shown = literal if len(literal) < 20 else f"{literal[:6]}...({len(literal)} digits)"
        return Case(
            "non_finite",
            dumps(set_at(doc.obj, path, _token()), {_token(): literal}),
            expect,
            note=f"{path_text(path)} := {shown}",
        )

    def deep_nesting(draw: st.DrawFn, doc: Doc) -> Case:
        path = draw(st.sampled_from(json_paths(doc.obj)))
        depth = draw(st.sampled_from(NESTING_DEPTHS))
        kind = draw(st.sampled_from(["array", "object"]))
        expect: Expect = "any" if rules.deep_any(path) else "invalid"
        payload = dumps(set_at(doc.obj, path, _token()), {_token(): nested(depth, kind)})
        return Case(
            "deep_nesting", payload, expect, note=f"{path_text(path)} := {depth} nested {kind}s"
        )

    def duplicate_key(draw: st.DrawFn, doc: Doc) -> Case:
        if not isinstance(doc.obj, dict) or not doc.obj:
            return _truncated(draw, doc)
        key = draw(st.sampled_from(sorted(doc.obj)))
        other = draw(st.sampled_from([*TYPE_SAMPLES[:10], doc.obj[key]]))
        text = dumps(doc.obj)
        first = json.dumps({key: other}, ensure_ascii=False)[:-1].encode("utf-8")
        payload = first + b", " + text[1:]
        expect: Expect = "invalid" if rules.duplicates_rejected else "any"
        return Case("duplicate_key", payload, expect, note=f"{key!r} given twice, first {other!r}")

    def random_json(draw: st.DrawFn, doc: Doc) -> Case:
        value = draw(json_values)
        if rules.schema_key is not None and draw(st.booleans()):
            value = {
                rules.schema_key: rules.schema_value,
                **(value if isinstance(value, dict) else {}),
            }
        return Case("random_json", dumps(value), "any", note="random JSON value")

    out = {
        "valid": _from_docs(docs, _valid),
        "truncated": _from_docs(docs, _truncated),
        "invalid_utf8": _from_docs(docs, _invalid_utf8),
        "random_bytes": _from_docs(docs, _random_bytes),
        "random_json": _from_docs(docs, random_json),
        "wrong_type": _from_docs(docs, _wrong_type),
        "wrong_shape": _from_docs(docs, _wrong_shape_generic),
        "non_finite": _from_docs(docs, non_finite),
        "deep_nesting": _from_docs(docs, deep_nesting),
        "duplicate_key": _from_docs(docs, duplicate_key),
    }
    if rules.schema_key is not None and rules.schema_value is not None:
        out["unknown_schema"] = _from_docs(
            docs, _unknown_schema(rules.schema_key, rules.schema_value)
        )
    if rules.cap is not None and rules.oversize is not None:
        padded = rules.oversize

        def small_cap(draw: st.DrawFn, doc: Doc) -> Case:
            cap = draw(st.integers(0, len(doc.payload) - 1))
            return Case(
                "oversize",
                doc.payload,
                "invalid",
                note=f"{len(doc.payload)} bytes, max_bytes={cap}",
                kwargs={**doc.kwargs, "max_bytes": cap},
            )

        def default_cap(draw: st.DrawFn, doc: Doc) -> Case:
            payload = padded()
            return Case(
                "oversize",
                payload,
                "invalid",
                note=f"valid document padded to {len(payload)} bytes, default cap {rules.cap}",
            )

        out["oversize"] = st.one_of(
            _from_docs(docs, small_cap), _from_docs(st.just(Doc(None, b"", None)), default_cap)
        )
    return out


def _merge(
    base: dict[str, st.SearchStrategy[Case]], extra: Mapping[str, st.SearchStrategy[Case]]
) -> dict[str, st.SearchStrategy[Case]]:
    """``base`` with ``extra``'s strategies added (one_of where a name is in both)."""
    out = dict(base)
    for name, strategy in extra.items():
        out[name] = st.one_of(out[name], strategy) if name in out else strategy
    return out


def _padded(payload: bytes, size: int) -> bytes:
    """``payload`` (a JSON object) with spaces before its closing brace, ``size`` bytes long."""
    body = payload.rstrip()
    return body[:-1] + b" " * (size - len(body)) + body[-1:]


# --------------------------------------------------------------------------------------------
# numbers and names

finite = st.floats(allow_nan=False, allow_infinity=False)
"""Any finite float64, subnormals and -0.0 included."""
moderate = st.floats(-1e6, 1e6, allow_nan=False)
point_names = st.from_regex(r"[A-Za-z_][A-Za-z0-9_-]{0,7}", fullmatch=True).filter(
    lambda s: s != "effector"
)


SPECIAL_FLOATS = (
    0.0,
    -0.0,
    5e-324,
    -5e-324,
    2.2250738585072014e-308,
    1.7976931348623157e308,
    -1.7976931348623157e308,
    1e-300,
    1.0,
    -1.0,
    0.1,
    9007199254740993.0,
)
"""Finite doubles at the edges: signed zeros, subnormals, the largest, 2^53 + 1."""

FLOAT_STYLES = ("drawn", "normal", "wide", "integers", "special")


@st.composite
def float_arrays(draw: st.DrawFn, shape: tuple[int, ...]) -> np.ndarray:
    """A float64 array of finite numbers in one of :data:`FLOAT_STYLES`.

    ``drawn`` draws every element through hypothesis (its own edge cases, shrinkable);
    the other styles draw a seed and fill the array with a numpy generator, which keeps
    large documents fast to make: ``normal`` N(0, 1), ``wide`` N(0, 1) times 10^-300..10^299,
    ``integers`` -1000..1000, ``special`` picks from :data:`SPECIAL_FLOATS`.
    """
    size = math.prod(shape)
    style = draw(st.sampled_from(FLOAT_STYLES))
    if style == "drawn" or size == 0:
        values = draw(st.lists(finite, min_size=size, max_size=size))
        return np.array(values, dtype=np.float64).reshape(shape)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    if style == "normal":
        out = rng.standard_normal(size)
    elif style == "wide":
        out = rng.standard_normal(size) * 10.0 ** rng.integers(-300, 300, size)
    elif style == "integers":
        out = rng.integers(-1000, 1001, size).astype(np.float64)
    else:
        out = rng.choice(np.array(SPECIAL_FLOATS), size)
    return out.reshape(shape)


@st.composite
def spd_stacks(draw: st.DrawFn, n: int, k: int) -> np.ndarray:
    """n symmetric positive definite k x k matrices ``s (A A^T + e I)``, exactly symmetric.

    Entries of A in [-10, 10], e in [1e-3, 10], scales s from 1e-6 to 1e6.
    """
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    a = rng.uniform(-10.0, 10.0, (n, k, k))
    eps = rng.uniform(1e-3, 10.0, n)
    scale = 10.0 ** rng.integers(-6, 7, n)
    m = (a @ np.swapaxes(a, 1, 2) + eps[:, None, None] * np.eye(k)) * scale[:, None, None]
    return 0.5 * (m + np.swapaxes(m, 1, 2))


@st.composite
def quaternion_arrays(draw: st.DrawFn, n: int) -> np.ndarray:
    """n quaternions (w, x, y, z) to be normalised by a reader, norms above 1e-3.

    One in eight has components in any :data:`FLOAT_STYLES` (up to the largest double, whose
    norm overflows a naive computation); the others are N(0, 1).
    """
    if draw(st.integers(0, 7)) == 0:
        q = draw(float_arrays((n, 4)))
    else:
        q = np.random.default_rng(draw(st.integers(0, 2**32 - 1))).standard_normal((n, 4))
    assume(bool(np.all(true_norms(q) > 1e-3)))
    return q


def unit_rows(q: np.ndarray) -> np.ndarray:
    """Quaternions scaled to unit norm without overflow (the value a reader must return).

    Rows within 1e-12 of unit norm are kept (the readers keep them bit for bit).
    """
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    scaled = q / np.abs(q).max(axis=1, keepdims=True)
    unit = scaled / np.linalg.norm(scaled, axis=1, keepdims=True)
    with np.errstate(over="ignore"):
        direct = np.linalg.norm(q, axis=1, keepdims=True)
    return np.where(np.abs(direct - 1.0) <= 1e-12, q, unit)


def true_norms(q: np.ndarray) -> np.ndarray:
    """Euclidean norms of the rows of ``q`` without underflow (inf past the largest double)."""
    q = np.atleast_2d(np.asarray(q, dtype=np.float64))
    big = np.abs(q).max(axis=1)
    safe = np.where(big > 0, big, 1.0)
    with np.errstate(over="ignore"):
        return np.linalg.norm(q / safe[:, None], axis=1) * big


@st.composite
def psd_matrices(draw: st.DrawFn, k: int) -> list[list[float]]:
    """A k x k symmetric positive semi-definite matrix (possibly zero or rank-deficient)."""
    rank = draw(st.integers(0, k))
    b = np.array(draw(st.lists(st.floats(-10, 10), min_size=k * rank, max_size=k * rank)))
    m = b.reshape(k, rank) @ b.reshape(k, rank).T if rank else np.zeros((k, k))
    m = 0.5 * (m + m.T)
    return [[float(x) for x in row] for row in m]


@st.composite
def increasing_times(draw: st.DrawFn, n: int, start: float = 0.0) -> np.ndarray:
    """n strictly increasing times [s] from ``start``, steps from 1 ms to 100 s."""
    if draw(st.booleans()):
        steps = np.array(draw(st.lists(st.floats(1e-3, 100.0), min_size=n - 1, max_size=n - 1)))
    else:
        rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
        steps = 10.0 ** rng.uniform(-3.0, 2.0, n - 1)
    t = start + np.concatenate([[0.0], np.cumsum(steps)])
    assume(bool(np.all(np.diff(t) > 0)))
    return t


@st.composite
def iso_times(draw: st.DrawFn) -> str:
    """A creation time in the tube's ISO 8601 UTC form."""
    when = draw(st.datetimes(datetime(1970, 1, 1), datetime(9999, 12, 31)))
    text = when.strftime("%Y-%m-%dT%H:%M:%S")
    digits = draw(st.sampled_from([0, 3, 6]))
    if digits:
        text += "." + f"{when.microsecond:06d}"[:digits]
    return text + draw(st.sampled_from(["Z", "+00:00"]))


# --------------------------------------------------------------------------------------------
# environment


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
    return all(
        a.orientations[k].shape == b.orientations[k].shape
        and np.allclose(a.orientations[k], b.orientations[k], rtol=1e-12, atol=1e-15)
        for k in a.orientations
    )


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
    return _padded(json.dumps(obj).encode(), environment_file.DEFAULT_MAX_BYTES + 1)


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
    mutations = _merge(
        _json_mutations(docs, rules), {"bad_entry": _from_docs(docs, _environment_bad_entry)}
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


# --------------------------------------------------------------------------------------------
# tube


@st.composite
def tubes(draw: st.DrawFn) -> tube.Tube:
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
    return tube.Tube(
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
    obj = tube.tube_to_obj(made)
    layout = draw(st.sampled_from(["writer", "compact", "indented", "sorted"]))
    if layout == "writer":
        payload = tube.tube_to_json(made)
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
    made = tube.Tube(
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
    return _padded(tube.tube_to_json(made), tube.DEFAULT_MAX_BYTES + 1)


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
    return isinstance(result, tube.Tube) and result == case.expected


def tube_decoder() -> Decoder:
    """:func:`learner.tube.tube_from_json` under fuzzing."""
    docs = tube_docs()
    rules = JsonRules(
        schema_key="schema",
        schema_value=tube.SCHEMA,
        finite_only=True,
        duplicates_rejected=True,
        cap=tube.DEFAULT_MAX_BYTES,
        oversize=tube_oversize_payload,
    )
    mutations = _merge(
        _json_mutations(docs, rules),
        {
            "wrong_shape": _from_docs(docs, _tube_wrong_shape),
            "non_spd": _from_docs(docs, _tube_non_spd),
            "time_backwards": _from_docs(docs, _tube_time_backwards),
        },
    )

    def decode(case: Case, workdir: Path) -> object:
        return tube.tube_from_json(case.payload, TUBE_SOURCE, **case.kwargs)

    return Decoder(
        name="tube",
        function="learner.tube.tube_from_json",
        error=TubeError,
        root=LearnerError,
        decode=decode,
        names_where=lambda exc, case, workdir: TUBE_SOURCE in str(exc),
        same=same_tube,
        mutations=mutations,
    )


# --------------------------------------------------------------------------------------------
# disturbance


joint_names = st.text(min_size=1, max_size=10)


@st.composite
def disturbances(draw: st.DrawFn) -> dist.Disturbance:
    """A random valid push of any of the three kinds."""
    kind = draw(st.sampled_from(["joint_impulse", "tool_force", "chassis_push"]))
    duration = st.floats(0.0, 1e6, exclude_min=True)
    if kind == "joint_impulse":
        joints = draw(st.lists(joint_names, min_size=1, max_size=6, unique=True))
        dv = draw(st.lists(finite, min_size=len(joints), max_size=len(joints)))
        return dist.JointImpulse(joints=tuple(joints), delta_v=tuple(dv))
    three = st.tuples(finite, finite, finite)
    if kind == "tool_force":
        return dist.ToolForce(force=draw(three), duration=draw(duration))
    return dist.ChassisPush(linear=draw(three), angular=draw(three), duration=draw(duration))


@st.composite
def disturbance_docs(draw: st.DrawFn) -> Doc:
    """A valid push document (the encoder's bytes, or the same object re-encoded)."""
    push = draw(disturbances())
    obj = dist.to_dict(push)
    if draw(st.booleans()):
        payload = dist.encode(push)
    else:
        payload = json.dumps(obj, indent=draw(st.sampled_from([None, 2])), sort_keys=True).encode()
    return Doc(obj, payload, push)


def _disturbance_bad_value(draw: st.DrawFn, doc: Doc) -> Case:
    obj = doc.obj
    kind = obj["type"]
    choices = ["unknown_type", "unknown_key", "missing_key"]
    if kind == "joint_impulse":
        choices += ["no_joints", "duplicate_joint", "lengths_differ", "empty_name", "joints_string"]
    else:
        choices += ["duration_zero", "duration_negative", "vector_short", "vector_long", "boolean"]
    problem = draw(st.sampled_from(choices))
    new: dict[str, Any] = dict(obj)
    vector = "force" if kind == "tool_force" else "linear"
    if problem == "unknown_type":
        new["type"] = draw(st.sampled_from(["kick", "JOINT_IMPULSE", "", "tool-force"]))
    elif problem == "unknown_key":
        new[draw(st.sampled_from(["frame", "Duration", "t"]))] = 1.0
    elif problem == "missing_key":
        del new[draw(st.sampled_from(sorted(set(obj) - {"schema"})))]
    elif problem == "no_joints":
        new["joints"], new["delta_v"] = [], []
    elif problem == "duplicate_joint":
        new["joints"] = [obj["joints"][0], *obj["joints"]]
        new["delta_v"] = [0.0, *obj["delta_v"]]
    elif problem == "lengths_differ":
        new["delta_v"] = [*obj["delta_v"], 0.0]
    elif problem == "empty_name":
        new["joints"] = ["", *obj["joints"][1:]]
    elif problem == "joints_string":
        new["joints"] = "limb1_hp"
    elif problem == "duration_zero":
        new["duration"] = 0.0
    elif problem == "duration_negative":
        new["duration"] = -abs(obj["duration"])
    elif problem == "vector_short":
        new[vector] = obj[vector][:2]
    elif problem == "vector_long":
        new[vector] = [*obj[vector], 0.0]
    else:
        new[vector] = [True, *obj[vector][1:]]
    return Case("bad_value", dumps(new), "invalid", note=f"{kind}: {problem}")


def disturbance_decoder() -> Decoder:
    """:func:`pft.sim.disturbance.decode` under fuzzing."""
    docs = disturbance_docs()
    rules = JsonRules(
        schema_key="schema", schema_value=dist.SCHEMA, finite_only=True, duplicates_rejected=False
    )
    mutations = _merge(
        _json_mutations(docs, rules), {"bad_value": _from_docs(docs, _disturbance_bad_value)}
    )
    return Decoder(
        name="disturbance",
        function="pft.sim.disturbance.decode",
        error=dist.DisturbanceError,
        root=PftError,
        decode=lambda case, workdir: dist.decode(case.payload),
        names_where=lambda exc, case, workdir: str(exc).startswith("disturbance"),
        same=lambda result, case: result == case.expected,
        mutations=mutations,
    )


# --------------------------------------------------------------------------------------------
# status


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
        path, value = (draw(st.sampled_from(required)),), _DELETE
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
    shown = "deleted" if value is _DELETE else repr(value)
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
    mutations = _merge(
        _json_mutations(docs, rules), {"bad_value": _from_docs(docs, _status_bad_value)}
    )
    return Decoder(
        name="status",
        function="pft.codec.decode_status",
        error=codec.CodecError,
        root=PftError,
        decode=lambda case, workdir: codec.decode_status(case.payload),
        names_where=lambda exc, case, workdir: (
            isinstance(exc, codec.CodecError) and exc.payload == "status" and bool(exc.field)
        ),
        same=same_status,
        mutations=mutations,
    )


# --------------------------------------------------------------------------------------------
# state and command (binary)

NAN_PATTERNS = (
    0x7FF8000000000000,  # quiet NaN
    0xFFF8000000000000,  # negative quiet NaN
    0x7FF0000000000001,  # signalling NaN
    0x7FF8DEADBEEF0001,  # NaN with a payload
    0x7FF0000000000000,  # +inf
    0xFFF0000000000000,  # -inf
)
"""IEEE 754 bit patterns of the non-finite doubles put into binary payloads."""


def _as_container(payload: bytes, container: str) -> bytes | bytearray | memoryview:
    if container == "bytearray":
        return bytearray(payload)
    if container == "memoryview":
        return memoryview(payload)
    return payload


@st.composite
def state_docs(draw: st.DrawFn) -> Doc:
    """A valid state payload (any sizes up to 48), with or without the robot's sizes."""
    nq, nv = draw(st.integers(0, 48)), draw(st.integers(0, 48))
    state = RobotState(
        stamp=draw(finite),
        q=draw(float_arrays((nq,))),
        v=draw(float_arrays((nv,))),
    )
    kwargs: dict[str, Any] = {
        "container": draw(st.sampled_from(["bytes", "bytearray", "memoryview"]))
    }
    if draw(st.booleans()):
        kwargs.update(nq=nq, nv=nv)
    return Doc({"nq": nq, "nv": nv}, codec.encode_state(state), state, kwargs)


@st.composite
def command_docs(draw: st.DrawFn) -> Doc:
    """A valid command payload (up to 48 joints), with or without the robot's joint count."""
    n = draw(st.integers(0, 48))
    command = Command(
        stamp=draw(finite),
        q_target=draw(float_arrays((n,))),
        v_target=draw(float_arrays((n,))),
        gripper_closed=draw(st.booleans()),
    )
    kwargs: dict[str, Any] = {
        "container": draw(st.sampled_from(["bytes", "bytearray", "memoryview"]))
    }
    if draw(st.booleans()):
        kwargs["n_joints"] = n
    return Doc({"nq": n, "nv": n}, codec.encode_command(command), command, kwargs)


def _binary_mutations(
    docs: st.SearchStrategy[Doc], magic: bytes, command: bool
) -> dict[str, st.SearchStrategy[Case]]:
    """Mutations of a ``pft.state/1`` or ``pft.command/1`` payload (layout in pft.codec)."""

    def plain(doc: Doc) -> dict[str, Any]:
        return {k: v for k, v in doc.kwargs.items() if k != "container"}

    def truncated(draw: st.DrawFn, doc: Doc) -> Case:
        cut = draw(st.integers(0, len(doc.payload) - 1))
        return Case("truncated", doc.payload[:cut], "invalid", note=f"first {cut} bytes")

    def extended(draw: st.DrawFn, doc: Doc) -> Case:
        tail = draw(st.binary(min_size=1, max_size=64))
        return Case(
            "extended",
            doc.payload + tail,
            "invalid",
            note=f"{len(tail)} bytes appended",
            kwargs=plain(doc),
        )

    def unknown_schema(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        if draw(st.booleans()):
            other = draw(st.binary(min_size=4, max_size=4).filter(lambda m: m != magic))
            data[0:4] = other
            note = f"magic {other!r}"
        else:
            version = draw(st.integers(0, 0xFFFF).filter(lambda v: v != codec.VERSION))
            data[4:6] = struct.pack("<H", version)
            note = f"version {version}"
        return Case("unknown_schema", bytes(data), "invalid", note=note, kwargs=plain(doc))

    def bad_sizes(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        offset = 16 if command else draw(st.sampled_from([16, 18]))
        old = struct.unpack_from("<H", data, offset)[0]
        new = draw(st.integers(0, 0xFFFF).filter(lambda v: v != old))
        struct.pack_into("<H", data, offset, new)
        name = "n_joints" if command else ("nq" if offset == 16 else "nv")
        return Case("bad_sizes", bytes(data), "invalid", note=f"{name} {old} -> {new}")

    def non_finite(draw: st.DrawFn, doc: Doc) -> Case:
        count = doc.obj["nq"] + doc.obj["nv"]
        slot = draw(st.integers(-1, count - 1))
        offset = 8 if slot < 0 else codec.HEADER_SIZE + 8 * slot
        bits = draw(st.sampled_from(NAN_PATTERNS))
        data = bytearray(doc.payload)
        struct.pack_into("<Q", data, offset, bits)
        what = "stamp" if slot < 0 else f"float slot {slot}"
        return Case("non_finite", bytes(data), "invalid", note=f"{what} := 0x{bits:016x}")

    def wrong_robot(draw: st.DrawFn, doc: Doc) -> Case:
        delta = draw(st.integers(1, 5)) * draw(st.sampled_from([-1, 1]))
        if command:
            kwargs = {"n_joints": max(0, doc.obj["nq"] + delta)}
            if kwargs["n_joints"] == doc.obj["nq"]:
                kwargs["n_joints"] += 1
        else:
            which = draw(st.sampled_from(["nq", "nv"]))
            kwargs = {which: doc.obj[which] + abs(delta)}
        return Case(
            "wrong_robot", doc.payload, "invalid", note=f"decoded with {kwargs}", kwargs=kwargs
        )

    def byte_flip(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        flips = draw(
            st.lists(
                st.tuples(st.integers(0, len(data) - 1), st.integers(1, 255)),
                min_size=1,
                max_size=8,
            )
        )
        for at, mask in flips:
            data[at] ^= mask
        return Case("byte_flip", bytes(data), "any", note=f"xor at {flips}", kwargs=plain(doc))

    def random_bytes(draw: st.DrawFn, doc: Doc) -> Case:
        data = draw(st.binary(max_size=1024))
        if draw(st.booleans()):
            data = magic + struct.pack("<H", codec.VERSION) + data
        return Case("random_bytes", data, "any", note="random bytes")

    def reserved(draw: st.DrawFn, doc: Doc) -> Case:
        data = bytearray(doc.payload)
        slots = [6, 7, 19, 20, 21, 22, 23] if command else [6, 7, 20, 21, 22, 23]
        at = draw(st.sampled_from(slots))
        data[at] = draw(st.integers(1, 255))
        return Case("reserved_bytes", bytes(data), "any", note=f"byte {at} = {data[at]}")

    out = {
        "valid": _from_docs(docs, _valid),
        "truncated": _from_docs(docs, truncated),
        "extended": _from_docs(docs, extended),
        "unknown_schema": _from_docs(docs, unknown_schema),
        "bad_sizes": _from_docs(docs, bad_sizes),
        "non_finite": _from_docs(docs, non_finite),
        "wrong_robot": _from_docs(docs, wrong_robot),
        "byte_flip": _from_docs(docs, byte_flip),
        "random_bytes": _from_docs(docs, random_bytes),
        "reserved_bytes": _from_docs(docs, reserved),
    }
    if command:

        def gripper(draw: st.DrawFn, doc: Doc) -> Case:
            data = bytearray(doc.payload)
            data[18] = draw(st.integers(2, 255))
            return Case("bad_gripper", bytes(data), "invalid", note=f"gripper byte {data[18]}")

        out["bad_gripper"] = _from_docs(docs, gripper)
    return out


def _same_bits(a: np.ndarray, b: np.ndarray) -> bool:
    return a.shape == b.shape and a.tobytes() == b.tobytes()


def _codec_names_where(payload: str) -> Callable[[Exception, Case, Path], bool]:
    def check(exc: Exception, case: Case, workdir: Path) -> bool:
        return isinstance(exc, codec.CodecError) and exc.payload == payload and bool(exc.field)

    return check


def state_decoder() -> Decoder:
    """:func:`pft.codec.decode_state` under fuzzing."""

    def decode(case: Case, workdir: Path) -> object:
        kwargs = dict(case.kwargs)
        container = kwargs.pop("container", "bytes")
        return codec.decode_state(_as_container(case.payload, container), **kwargs)

    def same(result: object, case: Case) -> bool:
        e = case.expected
        return (
            isinstance(result, RobotState)
            and struct.pack("<d", result.stamp) == struct.pack("<d", e.stamp)
            and _same_bits(result.q, e.q)
            and _same_bits(result.v, e.v)
        )

    return Decoder(
        name="state",
        function="pft.codec.decode_state",
        error=codec.CodecError,
        root=PftError,
        decode=decode,
        names_where=_codec_names_where("state"),
        same=same,
        mutations=_binary_mutations(state_docs(), codec.STATE_MAGIC, command=False),
    )


def command_decoder() -> Decoder:
    """:func:`pft.codec.decode_command` under fuzzing."""

    def decode(case: Case, workdir: Path) -> object:
        kwargs = dict(case.kwargs)
        container = kwargs.pop("container", "bytes")
        return codec.decode_command(_as_container(case.payload, container), **kwargs)

    def same(result: object, case: Case) -> bool:
        e = case.expected
        return (
            isinstance(result, Command)
            and struct.pack("<d", result.stamp) == struct.pack("<d", e.stamp)
            and _same_bits(result.q_target, e.q_target)
            and _same_bits(result.v_target, e.v_target)
            and result.gripper_closed == e.gripper_closed
        )

    return Decoder(
        name="command",
        function="pft.codec.decode_command",
        error=codec.CodecError,
        root=PftError,
        decode=decode,
        names_where=_codec_names_where("command"),
        same=same,
        mutations=_binary_mutations(command_docs(), codec.COMMAND_MAGIC, command=True),
    )


# --------------------------------------------------------------------------------------------
# demonstration CSV


@dataclass(frozen=True)
class CsvDoc:
    """A valid demonstration as cells, and what reading it must give.

    Attributes:
        header: the column names.
        rows: the data rows, cells as text.
        t: times [s], shape (n,).
        positions: point -> positions, shape (n, dim).
        orientations: point -> yaw (n,) or unit quaternions (n, 4).
        contact: shape (n,), 0 or 1.
    """

    header: tuple[str, ...]
    rows: tuple[tuple[str, ...], ...]
    t: np.ndarray
    positions: Mapping[str, np.ndarray]
    orientations: Mapping[str, np.ndarray]
    contact: np.ndarray


def render_csv(
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    *,
    newline: str = "\n",
    bom: bool = False,
    blank_lines: bool = False,
    pad: str = "",
    quote: bool = False,
    final_newline: bool = True,
) -> bytes:
    """CSV text of a header and rows (cells are written as given, optionally quoted)."""

    def cell(c: str) -> str:
        return f'"{c}"' if quote else f"{pad}{c}{pad}"

    lines = [",".join(cell(c) for c in header)]
    for row in rows:
        if blank_lines:
            lines.append("")
        lines.append(",".join(cell(c) for c in row))
    text = newline.join(lines) + (newline if final_newline else "")
    return (b"\xef\xbb\xbf" if bom else b"") + text.encode("utf-8")


@st.composite
def csv_docs(draw: st.DrawFn) -> CsvDoc:
    """A random valid demonstration: 2-D or 3-D points, yaw and quaternions, any column order."""
    dim = draw(st.sampled_from([2, 3]))
    points = ["effector", *draw(st.lists(point_names, max_size=3, unique=True))]
    n = draw(st.integers(2, 12))
    t = draw(increasing_times(n, draw(moderate)))
    columns: dict[str, list[str]] = {"t": [repr(float(x)) for x in t]}
    positions: dict[str, np.ndarray] = {}
    orientations: dict[str, np.ndarray] = {}
    for p in points:
        values = draw(float_arrays((n, dim)))
        positions[p] = values
        for axis, col in zip("xyz", values.T, strict=False):
            columns[f"{p}.{axis}"] = [repr(float(x)) for x in col]
        kind = draw(st.sampled_from([None, "yaw", "quaternion"]))
        if kind == "yaw":
            yaw = draw(float_arrays((n,)))
            orientations[p] = yaw
            columns[f"{p}.yaw"] = [repr(float(x)) for x in yaw]
        elif kind == "quaternion":
            q = draw(quaternion_arrays(n))
            orientations[p] = unit_rows(q)
            for c, col in zip(("qw", "qx", "qy", "qz"), q.T, strict=True):
                columns[f"{p}.{c}"] = [repr(float(x)) for x in col]
    contact = np.array(draw(st.lists(st.sampled_from([0, 1]), min_size=n, max_size=n)))
    style = draw(st.sampled_from(["{}", "{}.0"]))
    columns["contact"] = [style.format(c) for c in contact]
    header = draw(st.permutations(list(columns)))
    rows = tuple(tuple(columns[h][r] for h in header) for r in range(n))
    return CsvDoc(tuple(header), rows, t, positions, orientations, contact)


def _csv_case(
    mutation: str,
    doc: CsvDoc,
    header: Sequence[str],
    rows: Sequence[Sequence[str]],
    expect: Expect,
    note: str,
) -> Case:
    return Case(
        mutation, render_csv(header, rows), expect, doc if expect == "valid" else None, note
    )


def _csv_from_docs(make: Callable[[st.DrawFn, CsvDoc], Case]) -> st.SearchStrategy[Case]:
    @st.composite
    def cases(draw: st.DrawFn) -> Case:
        return make(draw, draw(csv_docs()))

    return cases()


def _csv_cell(
    draw: st.DrawFn, doc: CsvDoc, columns: Sequence[str] | None = None
) -> tuple[int, int]:
    """A random (row, column) of a data cell, optionally within the named columns."""
    r = draw(st.integers(0, len(doc.rows) - 1))
    choices = [i for i, h in enumerate(doc.header) if columns is None or h in columns]
    return r, draw(st.sampled_from(choices))


def _replace_cell(rows: Sequence[Sequence[str]], r: int, c: int, value: str) -> list[list[str]]:
    out = [list(row) for row in rows]
    out[r][c] = value
    return out


def _csv_mutations() -> dict[str, st.SearchStrategy[Case]]:
    def valid(draw: st.DrawFn, doc: CsvDoc) -> Case:
        return _csv_case("valid", doc, doc.header, doc.rows, "valid", "generated")

    def layout(draw: st.DrawFn, doc: CsvDoc) -> Case:
        options: dict[str, Any] = {
            "newline": draw(st.sampled_from(["\n", "\r\n"])),
            "bom": draw(st.booleans()),
            "blank_lines": draw(st.booleans()),
            "final_newline": draw(st.booleans()),
        }
        if draw(st.booleans()):
            options["quote"] = True
        else:
            options["pad"] = draw(st.sampled_from(["", " ", "\t", "  "]))
        payload = render_csv(doc.header, doc.rows, **options)
        return Case("layout", payload, "valid", doc, note=f"{options}")

    def truncated(draw: st.DrawFn, doc: CsvDoc) -> Case:
        payload = render_csv(doc.header, doc.rows)
        cut = draw(st.integers(0, len(payload) - 1))
        return Case("truncated", payload[:cut], "any", note=f"first {cut} bytes")

    def times_backwards(draw: st.DrawFn, doc: CsvDoc) -> Case:
        c = doc.header.index("t")
        r = draw(st.integers(1, len(doc.rows) - 1))
        how = draw(st.sampled_from(["equal", "earlier", "swap_rows", "reversed"]))
        rows = [list(row) for row in doc.rows]
        if how == "equal":
            rows[r][c] = rows[r - 1][c]
        elif how == "earlier":
            rows[r][c] = repr(float(doc.t[r - 1]) - draw(st.floats(1e-3, 1e6)))
        elif how == "swap_rows":
            rows[r - 1], rows[r] = rows[r], rows[r - 1]
        else:
            rows = rows[::-1]
        return _csv_case("times_backwards", doc, doc.header, rows, "invalid", f"row {r}: {how}")

    def non_finite(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r, c = _csv_cell(draw, doc)
        value = draw(
            st.sampled_from(
                ["nan", "NaN", "-nan", "inf", "-inf", "Infinity", "1e400", "-1e999", "9" * 400]
            )
        )
        rows = _replace_cell(doc.rows, r, c, value)
        note = f"row {r}, {doc.header[c]} := {value[:12]}"
        return _csv_case("non_finite", doc, doc.header, rows, "invalid", note)

    def ragged(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r = draw(st.integers(0, len(doc.rows) - 1))
        how = draw(
            st.sampled_from(
                ["drop_last", "drop_first", "extra_cell", "empty_extra", "header_extra"]
            )
        )
        rows = [list(row) for row in doc.rows]
        header = list(doc.header)
        if how == "drop_last":
            rows[r] = rows[r][:-1]
        elif how == "drop_first":
            rows[r] = rows[r][1:]
        elif how == "extra_cell":
            rows[r] = [*rows[r], "0.5"]
        elif how == "empty_extra":
            rows[r] = [*rows[r], ""]
        else:
            header = [*doc.header, "extra_point.x", "extra_point.y"]
        return _csv_case("ragged", doc, header, rows, "invalid", f"row {r}: {how}")

    def wrong_type(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r, c = _csv_cell(draw, doc)
        if draw(st.integers(0, 3)) == 0:
            # Spellings Python or numpy may read as numbers: the reader may accept them.
            value = draw(
                st.sampled_from(["1_000", "+1", ".5", "5.", "1E5", "\u0661\u0662", "0001"])
            )
            expect: Expect = "any"
        else:
            value = draw(
                st.sampled_from(
                    ["abc", "", "1.2.3", "--1", "0x1F", "true", "1e", "1 2", "None", "[1]"]
                )
            )
            expect = "invalid"
        rows = _replace_cell(doc.rows, r, c, value)
        return _csv_case(
            "wrong_type", doc, doc.header, rows, expect, f"row {r}, {doc.header[c]} := {value!r}"
        )

    def bad_contact(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r, c = _csv_cell(draw, doc, ["contact"])
        value = draw(st.sampled_from(["2", "-1", "0.5", "1.0000001", "-0.5", "10"]))
        rows = _replace_cell(doc.rows, r, c, value)
        return _csv_case(
            "bad_contact", doc, doc.header, rows, "invalid", f"row {r}: contact := {value}"
        )

    def bad_header(draw: st.DrawFn, doc: CsvDoc) -> Case:
        header = list(doc.header)
        rows = [list(row) for row in doc.rows]
        problem = draw(
            st.sampled_from(
                [
                    "missing",
                    "duplicate",
                    "unknown",
                    "empty_cell",
                    "no_header",
                    "z_for_one",
                    "incomplete_quaternion",
                    "yaw_and_quaternion",
                ]
            )
        )
        if problem == "missing":
            gone = draw(st.sampled_from(["t", "contact", "effector.x", "effector.y"]))
            k = header.index(gone)
            header.pop(k)
            for row in rows:
                row.pop(k)
            problem += f" {gone}"
        elif problem == "duplicate":
            a, b = draw(
                st.lists(st.integers(0, len(header) - 1), min_size=2, max_size=2, unique=True)
            )
            header[b] = header[a]
        elif problem == "unknown":
            k = draw(st.integers(0, len(header) - 1))
            header[k] = draw(
                st.sampled_from(
                    ["foo", "effector.w", "effector.", ".x", "effector.X", "T", "1a.x", "a b.x"]
                )
            )
        elif problem == "empty_cell":
            header[draw(st.integers(0, len(header) - 1))] = ""
        elif problem == "no_header":
            header = list(rows[0])
            rows = rows[1:]
        elif problem == "z_for_one":
            # effector without z next to a 3-D point
            if "effector.z" in header:
                k = header.index("effector.z")
                header.pop(k)
                for row in rows:
                    row.pop(k)
            header.extend(["extra_point.x", "extra_point.y", "extra_point.z"])
            for row in rows:
                row.extend(["0.0", "0.0", "0.0"])
        elif problem == "incomplete_quaternion":
            header.extend(["extra_point.x", "extra_point.y", "extra_point.qw", "extra_point.qx"])
            if any(h.endswith(".z") for h in doc.header):
                header.append("extra_point.z")
            for row in rows:
                row.extend(["0.0"] * (len(header) - len(row)))
        else:
            header.extend(["extra_point.x", "extra_point.y", "extra_point.yaw"])
            header.extend(["extra_point.qw", "extra_point.qx", "extra_point.qy", "extra_point.qz"])
            if any(h.endswith(".z") for h in doc.header):
                header.append("extra_point.z")
            for row in rows:
                row.extend(["1.0"] * (len(header) - len(row)))
        return _csv_case("bad_header", doc, header, rows, "invalid", problem)

    def too_few(draw: st.DrawFn, doc: CsvDoc) -> Case:
        how = draw(st.sampled_from(["one_row", "header_only", "empty", "blank_lines"]))
        if how == "one_row":
            payload = render_csv(doc.header, doc.rows[:1])
        elif how == "header_only":
            payload = render_csv(doc.header, [])
        elif how == "empty":
            payload = b""
        else:
            payload = b"\n \n\r\n\t\n"
        return Case("too_few_rows", payload, "invalid", note=how)

    def quoting(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r, c = _csv_cell(draw, doc)
        how = draw(st.sampled_from(["unterminated", "inner_quote", "quoted_comma"]))
        cell = doc.rows[r][c]
        value = {
            "unterminated": f'"{cell}',
            "inner_quote": f'{cell[:1]}"{cell[1:]}',
            "quoted_comma": f'"{cell},1"',
        }[how]
        rows = _replace_cell(doc.rows, r, c, value)
        return _csv_case(
            "quoting", doc, doc.header, rows, "invalid", f"row {r}, {doc.header[c]}: {how}"
        )

    def invalid_utf8(draw: st.DrawFn, doc: CsvDoc) -> Case:
        payload = render_csv(doc.header, doc.rows)
        at = draw(st.integers(0, len(payload)))
        bad = draw(st.sampled_from(BAD_UTF8))
        return Case(
            "invalid_utf8",
            payload[:at] + bad + payload[at:],
            "invalid",
            note=f"{bad!r} at byte {at}",
        )

    def random_bytes(draw: st.DrawFn, doc: CsvDoc) -> Case:
        data = draw(st.binary(max_size=2048))
        if draw(st.booleans()):
            data = render_csv(doc.header, [])[:-1] + data
        return Case("random_bytes", data, "any", note="random bytes")

    def huge_cell(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r, c = _csv_cell(draw, doc)
        size = draw(st.sampled_from([5_000, 200_000]))
        char = draw(st.sampled_from(["1", "a"]))
        rows = _replace_cell(doc.rows, r, c, char * size)
        return _csv_case(
            "huge_cell",
            doc,
            doc.header,
            rows,
            "invalid",
            f"row {r}, {doc.header[c]}: {size} x {char!r}",
        )

    def nul(draw: st.DrawFn, doc: CsvDoc) -> Case:
        r, c = _csv_cell(draw, doc)
        rows = _replace_cell(doc.rows, r, c, doc.rows[r][c] + "\x00")
        return _csv_case("nul_byte", doc, doc.header, rows, "invalid", f"row {r}, {doc.header[c]}")

    makers: dict[str, Callable[[st.DrawFn, CsvDoc], Case]] = {
        "valid": valid,
        "layout": layout,
        "truncated": truncated,
        "times_backwards": times_backwards,
        "non_finite": non_finite,
        "ragged": ragged,
        "wrong_type": wrong_type,
        "bad_contact": bad_contact,
        "bad_header": bad_header,
        "too_few_rows": too_few,
        "quoting": quoting,
        "invalid_utf8": invalid_utf8,
        "random_bytes": random_bytes,
        "huge_cell": huge_cell,
        "nul_byte": nul,
    }
    return {name: _csv_from_docs(make) for name, make in makers.items()}


def same_demonstration(result: object, case: Case) -> bool:
    """The demonstration read holds exactly the generated numbers (quaternions to 1e-12)."""
    from learner.demonstration import Demonstration

    doc: CsvDoc = case.expected
    if not isinstance(result, Demonstration):
        return False
    if not np.array_equal(result.t, doc.t) or not np.array_equal(result.contact, doc.contact):
        return False
    if set(result.positions) != set(doc.positions) or set(result.orientations) != set(
        doc.orientations
    ):
        return False
    if any(not np.array_equal(result.positions[p], doc.positions[p]) for p in doc.positions):
        return False
    return all(
        result.orientations[p].shape == doc.orientations[p].shape
        and np.allclose(result.orientations[p], doc.orientations[p], rtol=1e-12, atol=1e-15)
        for p in doc.orientations
    )


def demonstration_decoder() -> Decoder:
    """:func:`learner.io.demo_files.read_demonstration` under fuzzing (bytes written to a file)."""

    def path_of(workdir: Path) -> Path:
        return workdir / "fuzz_demo.csv"

    def decode(case: Case, workdir: Path) -> object:
        path = path_of(workdir)
        path.write_bytes(case.payload)
        return read_demonstration(path, label="fuzz")

    return Decoder(
        name="demonstration_csv",
        function="learner.io.demo_files.read_demonstration",
        error=DemonstrationError,
        root=LearnerError,
        decode=decode,
        names_where=lambda exc, case, workdir: str(path_of(workdir)) in str(exc),
        same=same_demonstration,
        mutations=_csv_mutations(),
    )


# --------------------------------------------------------------------------------------------
# LASA .mat files


def savemat_bytes(mdict: Mapping[str, Any]) -> bytes:
    """The bytes of a MATLAB 5 file holding ``mdict`` (``scipy.io.savemat``)."""
    buffer = io.BytesIO()
    scipy.io.savemat(buffer, dict(mdict))
    return buffer.getvalue()


def cells(items: Sequence[Any]) -> np.ndarray:
    """A 1 x k MATLAB cell array of ``items``."""
    out = np.empty((1, len(items)), dtype=object)
    for k, item in enumerate(items):
        out[0, k] = item
    return out


@functools.cache
def lasa_seed_files() -> tuple[tuple[str, bytes], ...]:
    """(name, bytes) of the shared LASA files, or of one synthetic file shaped like them."""
    found = sorted(LASA_DIR.glob("*.mat"))
    if found:
        return tuple((p.name, p.read_bytes()) for p in found)
    n = 1000
    s = np.linspace(0.0, 1.0, n)
    demos = [
        {
            "pos": np.vstack([np.cos(3 * s + k), np.sin(2 * s)]) * 30.0,
            "t": s[None, :] * 4.0,
            "dt": 0.004,
        }
        for k in range(7)
    ]
    return (("synthetic.mat", savemat_bytes({"demos": cells(demos), "dt": 0.004})),)


@dataclass(frozen=True)
class LasaDoc:
    """A valid LASA-shaped file and what reading it must give.

    Attributes:
        mdict: the MATLAB variables written.
        payload: the file's bytes.
        demos: (positions (n, 2), times (n,)) per demonstration, in file order.
    """

    mdict: Mapping[str, Any]
    payload: bytes
    demos: tuple[tuple[np.ndarray, np.ndarray], ...]


@st.composite
def lasa_demo(draw: st.DrawFn) -> dict[str, Any]:
    """One demonstration struct: pos (2, n), t (1, n) strictly increasing, dt."""
    n = draw(st.integers(2, 30))
    pos = draw(float_arrays((2, n)))
    t = draw(increasing_times(n))
    demo: dict[str, Any] = {"pos": pos, "t": t[None, :], "dt": draw(st.floats(1e-4, 1.0))}
    if draw(st.booleans()):
        demo["vel"] = np.zeros((2, n))
        demo["acc"] = np.zeros((2, n))
    return demo


@st.composite
def lasa_docs(draw: st.DrawFn) -> LasaDoc:
    """A random valid LASA-shaped file of 1 to 4 demonstrations."""
    demos = draw(st.lists(lasa_demo(), min_size=1, max_size=4))
    mdict: dict[str, Any] = {"demos": cells(demos), "dt": draw(st.floats(1e-4, 1.0))}
    expected = tuple((d["pos"].T.copy(), d["t"].reshape(-1).copy()) for d in demos)
    return LasaDoc(mdict, savemat_bytes(mdict), expected)


def _lasa_from_docs(make: Callable[[st.DrawFn, LasaDoc], Case]) -> st.SearchStrategy[Case]:
    @st.composite
    def cases(draw: st.DrawFn) -> Case:
        return make(draw, draw(lasa_docs()))

    return cases()


def _lasa_seed(draw: st.DrawFn) -> tuple[str, bytes]:
    return draw(st.sampled_from(lasa_seed_files()))


def _lasa_mutations() -> dict[str, st.SearchStrategy[Case]]:
    def valid(draw: st.DrawFn, doc: LasaDoc) -> Case:
        return Case("valid", doc.payload, "valid", doc.demos, "generated")

    def with_demo(doc: LasaDoc, k: int, demo: Mapping[str, Any], **top: Any) -> bytes:
        demos = [dict(d) for d in doc.mdict["demos"][0]]
        demos[k] = dict(demo)
        mdict = {"demos": cells(demos), "dt": doc.mdict["dt"], **top}
        return savemat_bytes({k2: v for k2, v in mdict.items() if v is not None})

    def wrong_fields(draw: st.DrawFn, doc: LasaDoc) -> Case:
        problem = draw(
            st.sampled_from(
                [
                    "no_demos",
                    "demos_number",
                    "demos_string",
                    "demos_empty",
                    "demo_number",
                    "demo_no_pos",
                    "demos_matrix",
                ]
            )
        )
        if problem == "no_demos":
            payload = savemat_bytes({"dt": 0.1, "Demos": cells([{"pos": np.zeros((2, 3))}])})
        elif problem == "demos_number":
            payload = savemat_bytes({"demos": 5.0})
        elif problem == "demos_string":
            payload = savemat_bytes({"demos": "GShape"})
        elif problem == "demos_empty":
            payload = savemat_bytes({"demos": np.empty((1, 0), dtype=object)})
        elif problem == "demo_number":
            payload = savemat_bytes({"demos": cells([3.0, 4.0])})
        elif problem == "demo_no_pos":
            payload = with_demo(
                doc, 0, {"t": doc.mdict["demos"][0][0]["t"], "position": np.zeros((2, 3))}
            )
        else:
            payload = savemat_bytes({"demos": np.ones((2, 5))})
        return Case("wrong_fields", payload, "invalid", note=problem)

    def wrong_shape(draw: st.DrawFn, doc: LasaDoc) -> Case:
        k = draw(st.integers(0, len(doc.demos) - 1))
        demo = dict(doc.mdict["demos"][0][k])
        n = demo["pos"].shape[1]
        shape = draw(
            st.sampled_from(
                [(3, n), (1, n), (2, 1), (2 * n,), (2, n, 2), (n + 3, 2), (0, 0), (2, 0)]
            )
        )
        demo["pos"] = np.arange(float(np.prod(shape))).reshape(shape)
        return Case(
            "wrong_shape", with_demo(doc, k, demo), "invalid", note=f"demos[{k}].pos shape {shape}"
        )

    def wrong_type(draw: st.DrawFn, doc: LasaDoc) -> Case:
        k = draw(st.integers(0, len(doc.demos) - 1))
        demo = dict(doc.mdict["demos"][0][k])
        n = demo["pos"].shape[1]
        kind = draw(
            st.sampled_from(
                [
                    "string",
                    "cell_of_strings",
                    "struct",
                    "complex",
                    "boolean",
                    "int32",
                    "float32",
                    "cell_of_numbers",
                ]
            )
        )
        expect: Expect = "invalid"
        if kind == "string":
            demo["pos"] = "x" * n
        elif kind == "cell_of_strings":
            demo["pos"] = cells(["a", "b"])
        elif kind == "struct":
            demo["pos"] = {"x": np.zeros(n), "y": np.zeros(n)}
        elif kind == "complex":
            demo["pos"] = demo["pos"] + 1j
        elif kind == "boolean":
            demo["pos"] = demo["pos"] > 0
            expect = "any"
        elif kind == "int32":
            demo["pos"] = np.clip(demo["pos"], -1e9, 1e9).astype(np.int32)
            expect = "any"
        elif kind == "float32":
            demo["pos"] = np.clip(demo["pos"], -1e38, 1e38).astype(np.float32)
            expect = "any"
        else:
            demo["pos"] = cells([np.zeros(n), np.ones(n)])
            expect = "any"
        return Case("wrong_type", with_demo(doc, k, demo), expect, note=f"demos[{k}].pos: {kind}")

    def non_finite(draw: st.DrawFn, doc: LasaDoc) -> Case:
        k = draw(st.integers(0, len(doc.demos) - 1))
        demo = dict(doc.mdict["demos"][0][k])
        pos = demo["pos"].copy()
        i, j = draw(st.integers(0, 1)), draw(st.integers(0, pos.shape[1] - 1))
        value = draw(st.sampled_from([math.nan, math.inf, -math.inf]))
        pos[i, j] = value
        demo["pos"] = pos
        return Case(
            "non_finite",
            with_demo(doc, k, demo),
            "invalid",
            note=f"demos[{k}].pos[{i}, {j}] = {value}",
        )

    def times(draw: st.DrawFn, doc: LasaDoc) -> Case:
        k = draw(st.integers(0, len(doc.demos) - 1))
        demo = dict(doc.mdict["demos"][0][k])
        t = demo["t"].reshape(-1).copy()
        problem = draw(st.sampled_from(["backwards", "nan", "short", "missing", "constant"]))
        if problem == "backwards":
            t = t[::-1].copy()
        elif problem == "nan":
            t[-1] = math.nan
        elif problem == "short":
            t = t[:-1]
        elif problem == "constant":
            t = np.zeros_like(t)
        if problem == "missing":
            del demo["t"]
        else:
            demo["t"] = t[None, :]
        dt = draw(st.sampled_from(["kept", "bad_demo_dt_no_file_dt", "no_dt"]))
        bad_dt = draw(
            st.sampled_from([0.0, -0.1, math.nan, math.inf, "fast", np.array([0.1, 0.2])])
        )
        top: dict[str, Any] = {}
        expect: Expect = "any"
        if dt != "kept":
            if dt == "no_dt":
                demo.pop("dt", None)
            else:
                demo["dt"] = bad_dt
            top["dt"] = None
            expect = "invalid"
        payload = with_demo(doc, k, demo, **top)
        return Case("times", payload, expect, note=f"demos[{k}].t {problem}, dt {dt} ({bad_dt!r})")

    def truncated(draw: st.DrawFn, doc: LasaDoc) -> Case:
        name, data = _lasa_seed(draw)
        cut = draw(st.integers(0, len(data) - 1))
        return Case(
            "truncated", data[:cut], "any", note=f"{name} cut to {cut} of {len(data)} bytes"
        )

    def flipped(draw: st.DrawFn, doc: LasaDoc) -> Case:
        name, data = _lasa_seed(draw)
        buf = bytearray(data)
        flips = draw(
            st.lists(
                st.tuples(st.integers(0, len(buf) - 1), st.integers(1, 255)), min_size=1, max_size=8
            )
        )
        for at, mask in flips:
            buf[at] ^= mask
        return Case("byte_flip", bytes(buf), "any", note=f"{name} xor at {flips}")

    def header_only(draw: st.DrawFn, doc: LasaDoc) -> Case:
        name, data = _lasa_seed(draw)
        tail = draw(st.binary(max_size=256))
        return Case(
            "header_only",
            data[:128] + tail,
            "any",
            note=f"{name} header + {len(tail)} random bytes",
        )

    def random_bytes(draw: st.DrawFn, doc: LasaDoc) -> Case:
        return Case("random_bytes", draw(st.binary(max_size=2048)), "invalid", note="random bytes")

    makers: dict[str, Callable[[st.DrawFn, LasaDoc], Case]] = {
        "valid": valid,
        "truncated": truncated,
        "byte_flip": flipped,
        "header_only": header_only,
        "wrong_fields": wrong_fields,
        "wrong_shape": wrong_shape,
        "wrong_type": wrong_type,
        "non_finite": non_finite,
        "times": times,
        "random_bytes": random_bytes,
    }
    return {name: _lasa_from_docs(make) for name, make in makers.items()}


def same_lasa(result: object, case: Case) -> bool:
    """The demonstrations read hold exactly the generated positions and times."""
    if not isinstance(result, list) or len(result) != len(case.expected):
        return False
    for demo, (pos, t) in zip(result, case.expected, strict=True):
        if not (np.array_equal(demo.effector, pos) and np.array_equal(demo.t, t)):
            return False
        if demo.objects or demo.orientations or np.any(demo.contact != 0):
            return False
    return True


def lasa_decoder() -> Decoder:
    """:func:`learner.io.lasa.read_lasa` under fuzzing (bytes written to ``Fuzz.mat``)."""

    def path_of(workdir: Path) -> Path:
        return workdir / "Fuzz.mat"

    def decode(case: Case, workdir: Path) -> object:
        path = path_of(workdir)
        path.write_bytes(case.payload)
        return read_lasa(path)

    return Decoder(
        name="lasa",
        function="learner.io.lasa.read_lasa",
        error=DatasetError,
        root=LearnerError,
        decode=decode,
        names_where=lambda exc, case, workdir: str(path_of(workdir)) in str(exc),
        same=same_lasa,
        mutations=_lasa_mutations(),
    )


# --------------------------------------------------------------------------------------------


def decoders() -> dict[str, Decoder]:
    """Every decoder under fuzzing, by name, in the order of the issue."""
    made = [
        tube_decoder(),
        environment_decoder(),
        state_decoder(),
        command_decoder(),
        status_decoder(),
        disturbance_decoder(),
        demonstration_decoder(),
        lasa_decoder(),
    ]
    return {d.name: d for d in made}
