"""learner.io.safe_json: the shared defensive JSON parser and its value checks, by hand."""

import json
import math

import numpy as np
import pytest

from learner.errors import LearnerError, TubeError
from learner.io.safe_json import (
    MESSAGE_VALUE_CHARS,
    clip_repr,
    finite_float,
    float_array,
    json_kind,
    load_json,
)


class Oops(Exception):
    """An error class with more than a message, made through a factory."""

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"{field}: {reason}")


def parse(data, **kw):
    kw.setdefault("max_bytes", 1_000_000)
    return load_json(data, "src", error=TubeError, **kw)


def rejected(data, **kw) -> str:
    with pytest.raises(TubeError) as info:
        parse(data, **kw)
    message = str(info.value)
    assert message.startswith("src: "), message
    return message


# --------------------------------------------------------------------------------------------
# load_json: what is accepted


@pytest.mark.parametrize("container", [bytes, bytearray, memoryview, lambda b: b.decode()])
def test_every_payload_container_parses(container):
    data = b'{"a": [1, 2.5, null, true], "b": {"c": "d"}}'
    assert parse(container(data)) == {"a": [1, 2.5, None, True], "b": {"c": "d"}}


def test_byte_order_mark_and_valid_escapes_are_accepted():
    assert parse(b'\xef\xbb\xbf{"a": 1}') == {"a": 1}
    # a surrogate pair is one character (U+1F600); an escaped backslash before "ud800" is text
    assert parse(b'["\\ud83d\\ude00", "\\\\ud800", "\\u00e9"]') == ["\U0001f600", "\\ud800", "é"]


def test_key_order_is_kept():
    assert list(parse(b'{"z": 1, "a": 2, "m": 3}')) == ["z", "a", "m"]


# --------------------------------------------------------------------------------------------
# load_json: what is refused, and how it is named


def test_size_cap_counts_utf8_bytes():
    assert parse(b"[1, 2]", max_bytes=6) == [1, 2]
    assert "7 bytes is more than the limit of 6 bytes" in rejected(b"[1, 2] ", max_bytes=6)
    # "é" is one character but two bytes: '["é"]' is 6 bytes
    assert parse('["é"]', max_bytes=6) == ["é"]
    assert "6 bytes is more than the limit of 5 bytes" in rejected('["é"]', max_bytes=5)
    assert "9 characters is more than the limit of 5 bytes" in rejected("[1, 2, 3]", max_bytes=5)
    # a memoryview of 8-byte items counts bytes, not items
    view = memoryview(np.zeros(2)).cast("B").cast("d")
    assert "16 bytes is more than the limit of 10 bytes" in rejected(view, max_bytes=10)


@pytest.mark.parametrize(
    ("payload", "byte"),
    [
        (b'["\xff"]', 2),  # never valid
        (b'["\x80"]', 2),  # a lone continuation byte
        (b'["\xc0\xaf"]', 2),  # overlong '/'
        (b'["a\xed\xa0\x80"]', 3),  # U+D800 encoded as UTF-8 (json.loads would accept it)
        (b'["\xf4\x90\x80\x80"]', 2),  # beyond U+10FFFF
        (b'\xef\xbb\xbf["\xff"]', 5),  # offsets count the byte-order mark
    ],
)
def test_invalid_utf8_is_refused_with_its_offset(payload, byte):
    message = rejected(payload)
    assert f"not valid JSON: the payload is not UTF-8 (byte {byte}, line 1:" in message


def test_invalid_utf8_names_the_line():
    # '[', '\n', '1', ',', '\n', ' ', ' ', '"' are bytes 0-7: 0xff is byte 8, on line 3
    assert "(byte 8, line 3:" in rejected(b'[\n1,\n  "\xff"]')


def test_lone_surrogates_are_refused():
    assert "character 2 (line 1, column 3) is the lone surrogate U+D800" in rejected('["\ud800"]')
    for escaped, column in (('["\\ud800"]', 3), ('["ab\\udc00"]', 5), ('["\\ud800\\ud800"]', 3)):
        message = rejected(escaped)
        assert f"invalid JSON at line 1, column {column}" in message
        assert "is a lone UTF-16 surrogate" in message
    # a high surrogate at the end of a string, then a pair in the next string
    message = rejected('["x\\udbff", "\\ud83d\\ude00"]')
    assert "column 4 (character 3): \\udbff is a lone UTF-16 surrogate" in message


def test_syntax_errors_give_line_column_and_offset():
    # line 3 is '  2,]' and starts at character 13: the ']' is character 17, column 5
    message = rejected(b'{\n  "a": [1,\n  2,]\n}')
    assert message == "src: invalid JSON at line 3, column 5 (character 17): Expecting value"
    assert "invalid JSON at line 1, column 1 (character 0)" in rejected(b"")


def test_deep_nesting_and_huge_integers_are_errors_not_crashes():
    assert rejected("[" * 100_000 + "]" * 100_000).endswith("JSON nested too deeply")
    assert rejected('{"a":' * 100_000 + "1" + "}" * 100_000).endswith("JSON nested too deeply")
    message = rejected("[" + "7" * 5000 + "]")
    assert message.startswith("src: invalid JSON: Exceeds the limit (4300 digits)")
    assert len(message) < 300
    # 400 digits is a valid JSON integer: it stays a Python int for the caller to judge
    assert parse("[" + "1" + "0" * 400 + "]") == [10**400]


def test_duplicate_keys_are_refused_at_any_depth():
    assert rejected(b'{"a": 1, "a": 1}') == "src: duplicate key 'a' in a JSON object"
    assert "duplicate key 'x'" in rejected(b'[{"b": {"x": 1, "y": 2, "x": 3}}]')
    long_key = "k" * 500
    message = rejected(json.dumps({long_key: 1})[:-1] + ", " + json.dumps(long_key) + ": 2}")
    assert len(message) < 200


@pytest.mark.parametrize("token", ["NaN", "Infinity", "-Infinity"])
def test_nan_and_infinity_literals(token):
    message = rejected(f"[1, {token}]")
    assert message == f"src: {token} is not a JSON number (NaN and Infinity are not allowed)"
    value = parse(f"[{token}]", allow_nan=True)[0]
    assert (
        math.isnan(value) if token == "NaN" else value == float(token.lower().replace("inity", ""))
    )


def test_exponent_overflow_parses_to_infinity_for_the_caller():
    assert parse(b"[1e400, -1E999, 1e-400]") == [math.inf, -math.inf, 0.0]


def test_wrong_input_type():
    with pytest.raises(TubeError, match="src: expected JSON bytes or str, got dict"):
        load_json({"a": 1}, "src", max_bytes=10, error=TubeError)  # type: ignore[arg-type]


def test_error_factory_and_cause():
    with pytest.raises(Oops) as info:
        load_json(b"{", "", max_bytes=10, error=lambda reason: Oops("json", reason))
    assert info.value.field == "json"
    assert info.value.reason.startswith("invalid JSON at line 1, column 2 (character 1)")
    assert isinstance(info.value.__cause__, json.JSONDecodeError)
    with pytest.raises(Oops) as info:
        load_json(b"[1]", "", max_bytes=2, error=lambda reason: Oops("json", reason))
    assert info.value.reason == "3 bytes is more than the limit of 2 bytes"


# --------------------------------------------------------------------------------------------
# finite_float


@pytest.mark.parametrize(
    ("value", "expected"),
    [(3, 3.0), (-2.5, -2.5), (np.float32(0.5), 0.5), (np.int64(-7), -7.0), (10**300, 1e300)],
)
def test_finite_float_accepts_real_numbers(value, expected):
    out = finite_float(value, "x", TubeError)
    assert type(out) is float and out == expected


@pytest.mark.parametrize(
    ("value", "message"),
    [
        (True, "x: expected a number, got bool True"),
        (np.bool_(False), "x: expected a number, got bool np.False_"),
        ("1.5", "x: expected a number, got str '1.5'"),
        (None, "x: expected a number, got None"),
        ([1.0], "x: expected a number, got list [1.0]"),
        (1j, "x: expected a number, got complex 1j"),
        (math.nan, "x: expected a finite number, got nan"),
        (-math.inf, "x: expected a finite number, got -inf"),
        (
            10**400,
            "x: expected a finite number, got 1" + "0" * 79 + "...(401 digits) (out of the "
            "range of a float64)",
        ),
    ],
)
def test_finite_float_refusals(value, message):
    with pytest.raises(TubeError) as info:
        finite_float(value, "x", TubeError)
    assert str(info.value) == message


def test_finite_float_without_where_leaves_naming_to_the_factory():
    with pytest.raises(Oops) as info:
        finite_float("y" * 10_000, "", lambda reason: Oops("slack", reason))
    assert info.value.field == "slack"
    assert info.value.reason.startswith("expected a number, got str 'yyy")
    assert info.value.reason.endswith("...(10002 characters)")


# --------------------------------------------------------------------------------------------
# float_array


def test_float_array_converts_numbers():
    out = float_array([[1, 2.5], [3, -4]], "m", TubeError)
    assert out.dtype == np.float64 and out.tolist() == [[1.0, 2.5], [3.0, -4.0]]
    ints = np.arange(3, dtype=np.int32)
    assert float_array(ints, "m", TubeError).tolist() == [0.0, 1.0, 2.0]
    # an object array (integers beyond int64 next to small ones) is converted after the check
    assert float_array([2**70, 1], "m", TubeError).tolist() == [2.0**70, 1.0]
    # NaN passes: finiteness is the caller's check, with its own step index
    assert math.isnan(float_array([math.nan], "m", TubeError)[0])
    source = np.ones(2)
    out = float_array(source, "m", TubeError)
    out[0] = 5.0
    assert source[0] == 1.0  # a new array


@pytest.mark.parametrize(
    ("value", "message"),
    [
        ([[1.0, 2.0], [3.0, 10**400]], "mean[1, 1]: expected a finite number, got 1000"),
        ([1, None], "mean[1]: expected a number, got None"),
        ([1, "2"], "mean: not an array of numbers: it holds strings"),
        (np.array([1.0 + 2.0j]), "mean: not an array of real numbers: it holds complex values"),
        ([1.0, 1j], "mean: not an array of real numbers: it holds complex values"),
        (np.array([True, False]), "mean: not an array of numbers: it holds booleans"),
        ([[1.0], [1.0, 2.0]], "mean: not an array of numbers (setting an array element"),
        ({"a": 1}, "mean: expected a number, got dict {'a': 1}"),
        ([[1, 2**70], [3, "x"]], "mean[1, 1]: expected a number, got str 'x'"),
    ],
)
def test_float_array_refusals_name_the_element(value, message):
    with pytest.raises(TubeError) as info:
        float_array(value, "mean", TubeError)
    assert str(info.value).startswith(message), str(info.value)


# --------------------------------------------------------------------------------------------
# clip_repr and json_kind


def test_clip_repr_by_hand():
    assert clip_repr("box") == "'box'"
    assert clip_repr(1.5) == "1.5" and clip_repr(None) == "None" and clip_repr(True) == "True"
    # 80 characters of text are kept: the sign, a one and 78 zeros
    assert clip_repr(-(10**100)) == "-1" + "0" * 78 + "...(101 digits)"
    long = "y" * 10_000
    clipped = clip_repr(long)
    assert clipped == "'" + "y" * (MESSAGE_VALUE_CHARS - 1) + "...(10002 characters)"
    assert clip_repr("abcdef", limit=3) == "'ab...(8 characters)"
    # 2^20000 has 6021 digits, more than Python converts to text: described by its bits
    assert clip_repr(2**20000) == "<an integer of 20001 bits>"
    assert clip_repr([2**20000]) == "[<an integer of 20001 bits>]"


def test_clip_repr_of_containers_is_bounded():
    assert clip_repr(["color"]) == "['color']"
    assert clip_repr(list(range(1000))) == "[0, 1, 2, 3, 4, 5, ...]"
    deep: list[object] = []
    for _ in range(5000):
        deep = [deep]
    assert clip_repr(deep) == "[[[[...]]]]"
    big = {f"k{i}": "v" * 200 for i in range(100)}
    assert len(clip_repr(big)) <= MESSAGE_VALUE_CHARS + len("...(9999 characters)")


def test_json_kind():
    kinds = [json_kind(v) for v in (None, False, 0, 1.5, "s", [], {}, (1,))]
    assert kinds == [
        "null",
        "a boolean",
        "a number",
        "a number",
        "a string",
        "an array",
        "an object",
        "a tuple",
    ]


def test_errors_can_be_learner_errors():
    with pytest.raises(LearnerError):
        load_json(b"[", "src", max_bytes=10, error=TubeError)
