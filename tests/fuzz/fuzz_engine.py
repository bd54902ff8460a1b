"""The fuzzing engine: cases, verdicts, and the mutations every JSON decoder gets.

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

A :class:`Decoder` holds a table of mutation strategies (:attr:`Decoder.mutations`, keyed by
the mutation's name) so that tests and campaigns can report per mutation. The decoders
themselves are in ``fuzz_<decoder>.py``, one module each, collected by
:func:`fuzz_strategies.decoders`. Nothing is a stand-in: every case is fed to the real decoder.
"""

from __future__ import annotations

import json
import os
import traceback
import warnings
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, TypeVar

from hypothesis import strategies as st

Expect = Literal["valid", "invalid", "any"]
JsonPath = tuple[str | int, ...]
D = TypeVar("D")

NESTING_DEPTHS = (2, 64, 1_000, 100_000)
"""Depths of the deeply nested JSON put in place of a value (up to 10^5 levels)."""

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

DELETE = object()
"""Marker for :func:`set_at`: delete the member instead of setting it."""

PROJECT_PACKAGES = tuple(
    f"{Path(__file__).resolve().parents[2] / name}{os.sep}"
    for name in ("learner", "executor", "robot_models", "pft")
)
"""Folders of the project's packages; an outcome's ``where`` is its innermost frame in them."""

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
        function: the decoder's dotted name (``"learner.io.tube_file.tube_from_json"``).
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
    ours = [f for f in frames if f.filename.startswith(PROJECT_PACKAGES)]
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


def file_reader(
    filename: str, read: Callable[[Path], object]
) -> tuple[Callable[[Case, Path], object], Callable[[Exception, Case, Path], bool]]:
    """The ``decode`` and ``names_where`` of a :class:`Decoder` that reads files.

    Args:
        filename: the file each case's payload is written to, inside the run's ``workdir``.
        read: the reader, called with that file's path.

    Returns:
        ``decode`` (write the payload, read the file) and ``names_where`` (the message names
        the file's path).
    """

    def decode(case: Case, workdir: Path) -> object:
        path = workdir / filename
        path.write_bytes(case.payload)
        return read(path)

    def names_where(exc: Exception, case: Case, workdir: Path) -> bool:
        return str(workdir / filename) in str(exc)

    return decode, names_where


# --------------------------------------------------------------------------------------------
# JSON paths and documents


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
    """A copy of ``value`` with the value at ``path`` replaced (or deleted, for ``DELETE``).

    Only the containers along the path are copied; the input is not modified.
    """
    if not path:
        return new
    head, rest = path[0], path[1:]
    out: Any = dict(value) if isinstance(value, dict) else list(value)
    if new is DELETE and not rest:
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


def from_docs(
    docs: st.SearchStrategy[D], make: Callable[[st.DrawFn, D], Case]
) -> st.SearchStrategy[Case]:
    """Cases made by ``make`` from a valid document drawn from ``docs``."""

    @st.composite
    def cases(draw: st.DrawFn) -> Case:
        return make(draw, draw(docs))

    return cases()


def valid_case(draw: st.DrawFn, doc: Doc) -> Case:
    """The valid document itself, which the decoder must give back exactly."""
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
        DELETE,
    ]

    def make(draw: st.DrawFn, doc: Doc) -> Case:
        value = draw(st.sampled_from(others))
        shown = "deleted" if value is DELETE else repr(value)
        payload = dumps(set_at(doc.obj, (key,), value))
        return Case("unknown_schema", payload, "invalid", note=f"{key} := {shown}")

    return make


def json_mutations(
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
        "valid": from_docs(docs, valid_case),
        "truncated": from_docs(docs, _truncated),
        "invalid_utf8": from_docs(docs, _invalid_utf8),
        "random_bytes": from_docs(docs, _random_bytes),
        "random_json": from_docs(docs, random_json),
        "wrong_type": from_docs(docs, _wrong_type),
        "wrong_shape": from_docs(docs, _wrong_shape_generic),
        "non_finite": from_docs(docs, non_finite),
        "deep_nesting": from_docs(docs, deep_nesting),
        "duplicate_key": from_docs(docs, duplicate_key),
    }
    if rules.schema_key is not None and rules.schema_value is not None:
        out["unknown_schema"] = from_docs(
            docs, _unknown_schema(rules.schema_key, rules.schema_value)
        )
    if rules.cap is not None and rules.oversize is not None:
        make_oversize = rules.oversize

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
            payload = make_oversize()
            return Case(
                "oversize",
                payload,
                "invalid",
                note=f"valid document padded to {len(payload)} bytes, default cap {rules.cap}",
            )

        out["oversize"] = st.one_of(
            from_docs(docs, small_cap), from_docs(st.just(Doc(None, b"", None)), default_cap)
        )
    return out


def merge(
    base: dict[str, st.SearchStrategy[Case]], extra: Mapping[str, st.SearchStrategy[Case]]
) -> dict[str, st.SearchStrategy[Case]]:
    """``base`` with ``extra``'s strategies added (one_of where a name is in both)."""
    out = dict(base)
    for name, strategy in extra.items():
        out[name] = st.one_of(out[name], strategy) if name in out else strategy
    return out


def padded(payload: bytes, size: int) -> bytes:
    """``payload`` (a JSON object) with spaces before its closing brace, ``size`` bytes long."""
    body = payload.rstrip()
    return body[:-1] + b" " * (size - len(body)) + body[-1:]
