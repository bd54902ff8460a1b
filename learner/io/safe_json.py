r"""Defensive JSON decoding shared by every JSON reader of the project.

The tube (``pft.tube/1``), environment, status (``pft.status/1``) and disturbance
(``pft.disturbance/1``) decoders all read untrusted bytes from files and Zenoh. The standard
library's :func:`json.loads` is not enough on its own: it lets ``RecursionError`` (deep
nesting) and ``ValueError`` (integers of more than 4300 digits) escape, decodes bytes with
``surrogatepass`` (so the invalid UTF-8 ``b"\xed\xa0\x80"`` becomes a string that cannot be
encoded again), accepts ``NaN`` and ``Infinity`` (not JSON) and keeps the last of duplicate
keys. :func:`load_json` closes those holes and turns every failure into one exception of the
caller's choosing whose message names the input.

The helpers that go with it check the parsed values:

* :func:`finite_float`: a number a float64 holds finitely (booleans, strings, integers beyond
  the range of a double, NaN and infinities are refused);
* :func:`float_array`: nested lists or an array of real numbers as a float64 array (complex,
  strings, ``None``, booleans and overflowing integers are refused, naming the first bad
  element);
* :func:`clip_repr`: the ``repr`` of an offending value cut to :data:`MESSAGE_VALUE_CHARS`
  characters, so that a 10 kB string does not make a 10 kB message.

Every function takes ``error``, a callable that makes the exception from a message (an
exception class whose constructor takes one message, such as
:class:`~learner.errors.TubeError`, or a ``lambda`` for a class with more fields), so each
package keeps its own root exception.
"""

from __future__ import annotations

import codecs
import json
import math
import numbers
import re
import reprlib
from collections.abc import Callable
from typing import Any, TypeGuard

import numpy as np

from learner.demonstration import FloatArray

ErrorFactory = Callable[[str], Exception]
"""Makes the exception to raise from a message (e.g. ``TubeError``)."""

MESSAGE_VALUE_CHARS = 80
"""Characters of an offending value's ``repr`` kept in a message (:func:`clip_repr`)."""

_ESCAPE = re.compile(r"\\(?:u([0-9a-fA-F]{4})|.)", re.DOTALL)
"""One backslash escape of a JSON string: ``\\uXXXX`` (hex digits captured) or ``\\c``."""


# --------------------------------------------------------------------------------------------
# messages


class _ShortRepr(reprlib.Repr):
    """``reprlib`` limits for messages; integers too long for ``str`` are described."""

    def __init__(self, limit: int) -> None:
        super().__init__()
        self.maxlevel = 3
        self.maxlist = self.maxtuple = self.maxset = self.maxdict = 6
        self.maxstring = self.maxother = self.maxlong = limit

    def repr_int(self, x: int, level: int) -> str:
        return _int_text(x, self.maxlong)


def _int_text(x: int, limit: int) -> str:
    """The digits of ``x``, cut to ``limit`` with the number of digits when longer."""
    try:
        text = str(x)
    except ValueError:  # more digits than Python converts (sys.get_int_max_str_digits())
        return f"<an integer of {x.bit_length()} bits>"
    if len(text) <= limit:
        return text
    digits = len(text) - (text[0] == "-")
    return f"{text[:limit]}...({digits} digits)"


def clip_repr(value: object, limit: int = MESSAGE_VALUE_CHARS) -> str:
    """The ``repr`` of ``value`` for a message, at most about ``limit`` characters.

    Strings, numbers and small containers read as ``repr`` would show them; a longer text is
    cut to ``limit`` characters followed by ``...`` and its full length (``'yyy...'...(10002
    characters)``). Containers are shown to a depth of 3 and 6 items per level (``reprlib``),
    so a large or deeply nested value costs little to describe. Integers with more digits than
    Python converts to text are described by their size in bits.

    Args:
        value: any value (a parsed JSON value, an array, a header cell).
        limit: characters kept, >= 1.

    Returns:
        The text to put in a message.
    """
    if isinstance(value, bool) or value is None or isinstance(value, float):
        return repr(value)
    if isinstance(value, int):
        return _int_text(value, limit)
    try:
        if isinstance(value, str | bytes):
            text = repr(value)
        else:
            text = _ShortRepr(limit).repr(value)
    except (RecursionError, ValueError) as exc:  # a pathological __repr__
        return f"<{type(value).__name__}: {type(exc).__name__} while describing it>"
    if len(text) <= limit:
        return text
    return f"{text[:limit]}...({len(text)} characters)"


def json_kind(value: object) -> str:
    """The JSON type of a parsed value with its article, for messages.

    Returns:
        ``"null"``, ``"a boolean"``, ``"a number"``, ``"a string"``, ``"an array"``,
        ``"an object"``, or ``"a <Python type>"`` for a value JSON does not produce.
    """
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "a boolean"
    if isinstance(value, int | float):
        return "a number"
    if isinstance(value, str):
        return "a string"
    if isinstance(value, list):
        return "an array"
    if isinstance(value, dict):
        return "an object"
    return f"a {type(value).__name__}"


def _prefixed(where: str, reason: str) -> str:
    return f"{where}: {reason}" if where else reason


# --------------------------------------------------------------------------------------------
# numbers


def _is_real(value: object) -> TypeGuard[numbers.Real]:
    """A real number that is not a boolean (Python or numpy)."""
    return isinstance(value, numbers.Real) and not isinstance(value, bool | np.bool_)


def finite_float(value: object, where: str, error: ErrorFactory) -> float:
    """``value`` as a finite float, or ``error`` naming ``where``.

    Accepts Python and numpy integers and floats. Refuses booleans (``true`` is not a number
    here), every other type, integers beyond the range of a double (``10^400`` is a valid
    JSON integer), NaN and infinities.

    Args:
        value: the value to check (e.g. a member of parsed JSON).
        where: what the value is, put before the reason (``"dt"``, ``"scene.json: yaw"``);
            ``""`` when ``error`` names it itself.
        error: makes the exception from the message.

    Returns:
        The float.

    Raises:
        Exception: ``error(message)``, e.g. ``"dt: expected a number, got str 'fast'"``,
            ``"expected a finite number, got inf"``.
    """
    if not _is_real(value):
        got = "None" if value is None else f"{type(value).__name__} {clip_repr(value)}"
        raise error(_prefixed(where, f"expected a number, got {got}"))
    try:
        out = float(value)
    except (OverflowError, TypeError, ValueError) as exc:
        raise error(
            _prefixed(
                where,
                f"expected a finite number, got {clip_repr(value)} (out of the range of a float64)",
            )
        ) from exc
    if not math.isfinite(out):
        raise error(_prefixed(where, f"expected a finite number, got {out}"))
    return out


def float_array(value: object, where: str, error: ErrorFactory) -> FloatArray:
    """``value`` (nested lists or an array of real numbers) as a new float64 array.

    Integer and float arrays of any precision are converted; so are nested lists whose
    integers are too large for int64 (numpy gives them dtype object), after each element is
    checked. Refused: complex numbers (numpy would drop the imaginary part with a
    ``ComplexWarning``), booleans, strings (numpy would parse ``"1.5"``), ``None`` (numpy
    would make it NaN), ragged nesting, and integers beyond the range of a double. NaN and
    infinities pass: callers check finiteness where they can name the step.

    Args:
        value: the value to convert.
        where: what it is, e.g. ``"demos[0].pos"``; a bad element is named by its index after
            it (``"mean[3, 1]"``).
        error: makes the exception from the message.

    Returns:
        The array, of the shape of ``value``.

    Raises:
        Exception: ``error(message)`` naming ``where`` (and the element, when one is at fault).
    """
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError, OverflowError, RecursionError) as exc:
        raise error(_prefixed(where, f"not an array of numbers ({exc})")) from exc
    kind = arr.dtype.kind
    if kind in "iuf":
        return np.array(arr, dtype=np.float64)
    if kind == "c":
        raise error(
            _prefixed(where, f"not an array of real numbers: it holds complex values ({arr.dtype})")
        )
    if kind != "O":
        what = {"b": "booleans", "U": "strings", "S": "byte strings"}.get(kind, str(arr.dtype))
        raise error(_prefixed(where, f"not an array of numbers: it holds {what}"))
    for index, item in np.ndenumerate(arr):
        at = f"{where}[{', '.join(map(str, index))}]" if index else where
        if not _is_real(item):
            got = "None" if item is None else f"{type(item).__name__} {clip_repr(item)}"
            raise error(_prefixed(at, f"expected a number, got {got}"))
        try:
            float(item)
        except (OverflowError, TypeError, ValueError) as exc:
            raise error(
                _prefixed(
                    at,
                    f"expected a finite number, got {clip_repr(item)} (out of the range of a "
                    "float64)",
                )
            ) from exc
    return np.array(arr, dtype=np.float64)


# --------------------------------------------------------------------------------------------
# parsing


class _DuplicateKey(Exception):
    def __init__(self, key: str) -> None:
        self.key = key
        super().__init__(key)


class _Constant(Exception):
    def __init__(self, token: str) -> None:
        self.token = token
        super().__init__(token)


def _no_duplicates(pairs: list[tuple[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for key, value in pairs:
        if key in out:
            raise _DuplicateKey(key)
        out[key] = value
    return out


def _no_constant(token: str) -> float:
    raise _Constant(token)


def _line_column(text: str, pos: int) -> tuple[int, int]:
    """1-based line and column of character ``pos`` of ``text``."""
    line = text.count("\n", 0, pos) + 1
    return line, pos - (text.rfind("\n", 0, pos) + 1) + 1


def _lone_surrogate(text: str) -> int | None:
    r"""Offset of the first ``\uD800``-``\uDFFF`` escape not part of a surrogate pair, or None.

    Only called on text that parsed as JSON, where every backslash starts an escape inside a
    string, so scanning the escapes left to right sees exactly the parser's escapes.
    """
    if "\\u" not in text:
        return None
    high: tuple[int, int] | None = None  # (start, end) of a high surrogate awaiting its pair
    for m in _ESCAPE.finditer(text):
        code = int(m.group(1), 16) if m.group(1) is not None else -1
        if high is not None:
            if m.start() == high[1] and 0xDC00 <= code <= 0xDFFF:
                high = None
                continue
            return high[0]
        if 0xD800 <= code <= 0xDBFF:
            high = (m.start(), m.end())
        elif 0xDC00 <= code <= 0xDFFF:
            return m.start()
    return None if high is None else high[0]


def _text(
    data: bytes | bytearray | memoryview | str, source: str, max_bytes: int, error: ErrorFactory
) -> str:
    """The payload as text after the size cap and strict UTF-8 checks."""
    if isinstance(data, str):
        if len(data) > max_bytes:  # every character takes at least one byte
            raise error(
                _prefixed(
                    source,
                    f"{len(data)} characters is more than the limit of {max_bytes} bytes",
                )
            )
        try:
            size = len(data.encode("utf-8"))
        except UnicodeEncodeError as exc:
            line, column = _line_column(data, exc.start)
            raise error(
                _prefixed(
                    source,
                    f"not valid JSON: character {exc.start} (line {line}, column {column}) is "
                    f"the lone surrogate U+{ord(data[exc.start]):04X}, not Unicode text",
                )
            ) from exc
        if size > max_bytes:
            raise error(
                _prefixed(source, f"{size} bytes is more than the limit of {max_bytes} bytes")
            )
        return data
    if not isinstance(data, bytes | bytearray | memoryview):
        raise error(_prefixed(source, f"expected JSON bytes or str, got {type(data).__name__}"))
    size = data.nbytes if isinstance(data, memoryview) else len(data)
    if size > max_bytes:
        raise error(_prefixed(source, f"{size} bytes is more than the limit of {max_bytes} bytes"))
    raw = bytes(data)
    skip = len(codecs.BOM_UTF8) if raw.startswith(codecs.BOM_UTF8) else 0
    try:
        return raw[skip:].decode("utf-8")  # strict: no surrogates, no overlong forms
    except UnicodeDecodeError as exc:
        at = skip + exc.start
        line = raw.count(b"\n", 0, at) + 1
        raise error(
            _prefixed(
                source,
                f"not valid JSON: the payload is not UTF-8 (byte {at}, line {line}: {exc.reason})",
            )
        ) from exc


def load_json(
    data: bytes | bytearray | memoryview | str,
    source: str,
    *,
    max_bytes: int,
    error: ErrorFactory,
    allow_nan: bool = False,
) -> object:
    r"""Parse an untrusted JSON payload; every failure is one ``error`` naming ``source``.

    Checks, in order:

    1. the size: more than ``max_bytes`` bytes (UTF-8) is refused before anything else;
    2. the encoding: bytes must be strict UTF-8 (a leading byte-order mark is allowed;
       encoded UTF-16 surrogates such as ``b"\xed\xa0\x80"`` and overlong forms are not), a
       ``str`` must not hold lone surrogates;
    3. the JSON syntax (message with line, column and character offset), including nesting
       too deep for Python's recursion limit and integers with more digits than Python
       converts (``sys.get_int_max_str_digits()``, 4300 by default);
    4. duplicate keys in an object;
    5. the literals ``NaN``, ``Infinity`` and ``-Infinity`` (not JSON), unless ``allow_nan``;
    6. ``\uD800``-style escapes of lone surrogates (the string could not be encoded again).

    Numbers too large for a double in exponent form (``1e400``) parse to ``inf`` and huge
    integers stay Python integers: callers check their numbers (:func:`finite_float`,
    :func:`float_array`) where they can name the field.

    Args:
        data: UTF-8 JSON bytes (``bytes``, ``bytearray``, ``memoryview``) or text.
        source: names the input at the start of every message (a path, a Zenoh key); ``""``
            when ``error`` names the input itself.
        max_bytes: the size cap [bytes].
        error: makes the exception from the message (e.g. ``TubeError``).
        allow_nan: let ``NaN`` and ``Infinity`` parse as floats, for readers that report
            non-finite values themselves with the step or field at fault.

    Returns:
        The parsed value (dicts keep the document's key order).

    Raises:
        Exception: ``error(message)``, raised ``from`` the underlying exception.
    """
    text = _text(data, source, max_bytes, error)
    try:
        if allow_nan:
            obj = json.loads(text, object_pairs_hook=_no_duplicates)
        else:
            obj = json.loads(text, object_pairs_hook=_no_duplicates, parse_constant=_no_constant)
    except json.JSONDecodeError as exc:
        raise error(
            _prefixed(
                source,
                f"invalid JSON at line {exc.lineno}, column {exc.colno} (character {exc.pos}): "
                f"{exc.msg}",
            )
        ) from exc
    except _DuplicateKey as exc:
        raise error(
            _prefixed(source, f"duplicate key {clip_repr(exc.key)} in a JSON object")
        ) from exc
    except _Constant as exc:
        raise error(
            _prefixed(
                source, f"{exc.token} is not a JSON number (NaN and Infinity are not allowed)"
            )
        ) from exc
    except RecursionError as exc:
        raise error(_prefixed(source, "JSON nested too deeply")) from exc
    except ValueError as exc:  # an integer with more digits than Python converts
        reason = str(exc)
        if len(reason) > 200:
            reason = reason[:200] + "..."
        raise error(_prefixed(source, f"invalid JSON: {reason}")) from exc
    pos = _lone_surrogate(text)
    if pos is not None:
        line, column = _line_column(text, pos)
        raise error(
            _prefixed(
                source,
                f"invalid JSON at line {line}, column {column} (character {pos}): "
                f"{text[pos : pos + 6]} is a lone UTF-16 surrogate, not a character",
            )
        )
    return obj


__all__ = [
    "MESSAGE_VALUE_CHARS",
    "ErrorFactory",
    "clip_repr",
    "finite_float",
    "float_array",
    "json_kind",
    "load_json",
]
