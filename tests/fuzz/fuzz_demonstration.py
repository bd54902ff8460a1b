"""Fuzzing of the demonstration CSV reader, :func:`learner.io.demo_files.read_demonstration`.

Valid files are demonstrations of 2-D or 3-D points with yaw or quaternion columns, in any
column order; each case's bytes are written to a file and read back. The mutations are the
CSV reader's own: layouts it must accept (CRLF, a byte-order mark, blank lines, padded or
quoted cells), truncation, times going backwards, non-finite or malformed numbers, ragged
rows, a bad contact flag, a bad header, too few rows, broken quoting, invalid UTF-8, random
bytes, a huge cell, a NUL byte.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from fuzz_engine import BAD_UTF8, Case, Decoder, Expect, file_reader, from_docs
from fuzz_values import (
    float_arrays,
    increasing_times,
    moderate,
    point_names,
    quaternion_arrays,
    same_orientations,
    unit_rows,
)
from hypothesis import strategies as st

from learner.demonstration import Demonstration
from learner.errors import DemonstrationError, LearnerError
from learner.io.demo_files import read_demonstration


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
    return {name: from_docs(csv_docs(), make) for name, make in makers.items()}


def same_demonstration(result: object, case: Case) -> bool:
    """The demonstration read holds exactly the generated numbers (quaternions to 1e-12)."""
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
    return same_orientations(result.orientations, doc.orientations)


def demonstration_decoder() -> Decoder:
    """:func:`learner.io.demo_files.read_demonstration` under fuzzing (bytes written to a file)."""

    decode, names_where = file_reader(
        "fuzz_demo.csv", lambda path: read_demonstration(path, label="fuzz")
    )
    return Decoder(
        name="demonstration_csv",
        function="learner.io.demo_files.read_demonstration",
        error=DemonstrationError,
        root=LearnerError,
        decode=decode,
        names_where=names_where,
        same=same_demonstration,
        mutations=_csv_mutations(),
    )
