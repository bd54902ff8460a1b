"""Demonstration CSV files: read, check and write the contract of ``docs/formats.md``.

One file per demonstration, a header row, then one row per sample::

    t,effector.x,effector.y,box.x,box.y,contact
    0.0,1.0,2.0,4.0,4.0,0
    0.1,1.5,2.4,4.0,4.0,0

Columns, in any order:

* ``t``: time [s], strictly increasing.
* for every point of interest NAME: ``NAME.x``, ``NAME.y``, optional ``NAME.z`` (every point has
  the same dimension); optional orientation ``NAME.yaw`` [rad] or all four of
  ``NAME.qw,NAME.qx,NAME.qy,NAME.qz`` (a quaternion, normalised on reading).
* ``contact``: 0 or 1, the effector holds an object.

The robot's point is ``effector`` and must be present. NAME is made of ASCII letters, digits,
``_`` and ``-`` and starts with a letter or ``_``. A demonstration set is a folder
``DEMOS/<label>/*.csv``.

Every defect is reported as one :class:`~learner.errors.DemonstrationError` naming the file,
the 1-based line (the header is line 1) and the column. Surrounding spaces in cells are
ignored, a UTF-8 byte-order mark is accepted, and blank lines are skipped. Files larger than
:data:`DEFAULT_MAX_BYTES` (or the reader's ``max_bytes``) are rejected before they are read.

A file cut short reads as a valid, shorter demonstration when it was cut at a row boundary:
:func:`truncation_warnings` says which demonstrations of a set look cut short (no final line
break, far fewer samples and a far shorter duration than the others), for the caller to report
or refuse (``pft learn --strict``).
"""

from __future__ import annotations

import csv
import io
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from learner.demonstration import EFFECTOR, Demonstration, FloatArray
from learner.errors import DemonstrationError
from learner.io.atomic import atomic_write
from learner.io.safe_json import clip_repr

POINT_NAME = re.compile(r"[A-Za-z_][A-Za-z0-9_-]*")
"""Valid names of points of interest (CSV column prefixes and environment keys)."""

MIN_QUATERNION_NORM = 1e-6
"""Quaternions with a smaller norm are rejected: they have no direction to normalise."""

UNIT_NORM_TOLERANCE = 1e-12
"""Quaternions whose norm is within this of 1 are kept bit for bit (exact round trips)."""

DEFAULT_MAX_BYTES = 256 * 1024 * 1024
"""Largest demonstration file read by default [bytes]: 256 MiB (``max_bytes`` of the readers)."""

_MAX_HEADER_CELL = 80
"""Header cells longer than this are cut in messages and in ``DemonstrationError.column``."""

_COMPONENTS = ("x", "y", "z", "yaw", "qw", "qx", "qy", "qz")
_QUATERNION = ("qw", "qx", "qy", "qz")
_COLUMN = re.compile(r"(?P<name>[A-Za-z_][A-Za-z0-9_-]*)\.(?P<part>x|y|z|yaw|qw|qx|qy|qz)")
_FORM_HELP = (
    "expected 't', 'contact' or NAME.x, NAME.y, NAME.z, NAME.yaw, NAME.qw, NAME.qx, NAME.qy, "
    "NAME.qz with NAME made of letters, digits, '_' and '-'"
)


def normalize_quaternions(q: FloatArray) -> tuple[FloatArray, int | None]:
    """Scale quaternions to unit norm, without overflow or underflow.

    Each row is divided by its largest absolute component before its norm is taken, so
    ``[1e308, 1e308, 0, 0]`` (whose norm overflows a double) gives ``[0.7071..., 0.7071...,
    0, 0]`` and ``[1e-200, 0, 0, 0]`` gives ``[1, 0, 0, 0]`` before the norm floor applies.
    Rows already within :data:`UNIT_NORM_TOLERANCE` of unit norm are returned unchanged, so
    that a written file reads back bit for bit.

    Args:
        q: quaternions (w, x, y, z), shape (n, 4) or (4,).

    Returns:
        ``(unit, bad)``: the unit quaternions (same shape as ``q``, a new array) and the index
        of the first row whose norm is below :data:`MIN_QUATERNION_NORM` (or not finite), or
        None when every row could be normalised. When ``bad`` is not None, ``unit`` is
        meaningless.
    """
    rows = np.atleast_2d(np.asarray(q, dtype=np.float64))
    finite = np.asarray(np.isfinite(rows).all(axis=1))
    clean = np.where(finite[:, None], rows, 0.0)
    big = np.abs(clean).max(axis=1)  # the largest component: the norm is in [big, 2 big]
    scaled = clean / np.where(big > 0.0, big, 1.0)[:, None]
    scaled_norm = np.linalg.norm(scaled, axis=1)  # in [1, 2], or 0 for a zero row
    # norm = scaled_norm * big, compared without forming it (it may overflow)
    bad = np.flatnonzero(~finite | ~(big >= MIN_QUATERNION_NORM / np.maximum(scaled_norm, 1.0)))
    if bad.size:
        return rows.reshape(np.shape(q)).copy(), int(bad[0])
    # big <= 2 is enough to see a norm near 1 (the norm is at least big)
    unit_norm = np.abs(scaled_norm * np.minimum(big, 2.0) - 1.0) <= UNIT_NORM_TOLERANCE
    unit = np.where(unit_norm[:, None], rows, scaled / scaled_norm[:, None])
    return unit.reshape(np.shape(q)), None


# --------------------------------------------------------------------------------------------
# reading


class _Layout:
    """Which header column holds what, after the header has been checked."""

    def __init__(self, header: list[str]) -> None:
        self.header = header
        self.index = {name: k for k, name in enumerate(header)}
        # point -> component -> column index, points in order of first appearance
        self.points: dict[str, dict[str, int]] = {}
        for k, name in enumerate(header):
            m = _COLUMN.fullmatch(name)
            if m is not None:
                self.points.setdefault(m["name"], {})[m["part"]] = k
        self.dim = 3 if any("z" in parts for parts in self.points.values()) else 2


def _cell_name(cell: str) -> str:
    """A header cell as it is named in an error: cut to :data:`_MAX_HEADER_CELL` characters."""
    return cell if len(cell) <= _MAX_HEADER_CELL else cell[:_MAX_HEADER_CELL] + "..."


def _check_header(path: str, header: list[str]) -> _Layout:
    """Check the header row; raises DemonstrationError for the first defect found."""
    seen: dict[str, int] = {}
    for k, cell in enumerate(header):
        if cell == "":
            raise DemonstrationError(
                path, f"header cell {k + 1} is empty; {_FORM_HELP}", 1, f"#{k + 1}"
            )
        if cell in seen:
            raise DemonstrationError(
                path,
                f"duplicate column: header cells {seen[cell] + 1} and {k + 1} are both "
                f"{clip_repr(cell)}",
                1,
                _cell_name(cell),
            )
        seen[cell] = k
        if cell not in ("t", "contact") and _COLUMN.fullmatch(cell) is None:
            raise DemonstrationError(
                path, f"unknown column {clip_repr(cell)}; {_FORM_HELP}", 1, _cell_name(cell)
            )
    if "t" not in seen:
        raise DemonstrationError(path, "missing the time column 't'", 1, "t")
    if "contact" not in seen:
        raise DemonstrationError(
            path, "missing the column 'contact' (0/1 per sample)", 1, "contact"
        )
    layout = _Layout(header)
    if EFFECTOR not in layout.points:
        raise DemonstrationError(
            path,
            f"missing the robot's point: columns '{EFFECTOR}.x' and '{EFFECTOR}.y' are required",
            1,
            f"{EFFECTOR}.x",
        )
    for point, parts in layout.points.items():
        _check_point_columns(path, point, parts)
    with_z = [p for p, parts in layout.points.items() if "z" in parts]
    without_z = [p for p, parts in layout.points.items() if "z" not in parts]
    if with_z and without_z:
        raise DemonstrationError(
            path,
            f"point {without_z[0]!r} has no z column but {with_z[0]!r} has one; every point "
            "must have the same dimension",
            1,
            f"{without_z[0]}.z",
        )
    return layout


def _check_point_columns(path: str, point: str, parts: dict[str, int]) -> None:
    """Check that one point's columns form a position and at most one whole orientation."""
    for have, need in (("x", "y"), ("y", "x")):
        if have in parts and need not in parts:
            raise DemonstrationError(
                path,
                f"column '{point}.{have}' has no matching '{point}.{need}'",
                1,
                f"{point}.{need}",
            )
    if "x" not in parts:
        first = min(parts, key=parts.__getitem__)
        raise DemonstrationError(
            path,
            f"column '{point}.{first}' belongs to a point with no position; "
            f"'{point}.x' and '{point}.y' are required",
            1,
            f"{point}.{first}",
        )
    quaternion = [c for c in _QUATERNION if c in parts]
    if quaternion and len(quaternion) < 4:
        missing = [c for c in _QUATERNION if c not in parts]
        raise DemonstrationError(
            path,
            f"incomplete quaternion of {point!r}: has {', '.join(quaternion)} but not "
            f"{', '.join(missing)} (all four of qw, qx, qy, qz are needed)",
            1,
            f"{point}.{missing[0]}",
        )
    if quaternion and "yaw" in parts:
        raise DemonstrationError(
            path,
            f"point {point!r} has both a yaw and a quaternion; give one orientation",
            1,
            f"{point}.yaw",
        )


def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _column_name(layout: _Layout, k: int) -> str:
    return layout.header[k] if k < len(layout.header) else f"#{k + 1}"


def read_demonstration(
    path: str | Path, label: str | None = None, *, max_bytes: int = DEFAULT_MAX_BYTES
) -> Demonstration:
    """Read one demonstration CSV file.

    Args:
        path: the CSV file.
        label: the motion label; defaults to the name of the file's folder.
        max_bytes: larger files are rejected without being read [bytes].

    Returns:
        The demonstration, named after the file stem, with ``path`` set to ``str(path)``;
        positions shape (n, dim), yaw shape (n,), unit quaternions shape (n, 4), contact int8.

    Raises:
        DemonstrationError: the file cannot be read, is larger than ``max_bytes`` or breaks
            the CSV contract; the message names the file, the line (header = 1) and the
            column.
    """
    p = Path(path)
    where = str(path)
    try:
        size = p.stat().st_size
        if size > max_bytes:
            raise DemonstrationError(
                where, f"{size} bytes is more than the limit of {max_bytes} bytes"
            )
        raw = p.read_bytes()
    except OSError as exc:
        raise DemonstrationError(where, f"cannot read the file: {exc.strerror or exc}") from exc
    try:
        text = raw.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        line = raw[: exc.start].count(b"\n") + 1
        raise DemonstrationError(
            where, f"not UTF-8 text (byte {exc.start}: {exc.reason})", line
        ) from exc
    reader = csv.reader(io.StringIO(text, newline=""), strict=True)
    rows: list[list[str]] = []
    lines: list[int] = []
    layout: _Layout | None = None
    try:
        for row in reader:
            if not row or (len(row) == 1 and not row[0].strip()):  # a blank line
                continue
            cells = [c.strip() for c in row]
            if layout is None:
                if all(_is_number(c) for c in cells):
                    raise DemonstrationError(
                        where,
                        f"no header row: line {reader.line_num} holds numbers; the first line "
                        "must name the columns (t, effector.x, effector.y, ..., contact)",
                        reader.line_num,
                        _cell_name(cells[0]),
                    )
                layout = _check_header(where, cells)
                continue
            if len(cells) != len(layout.header):
                k = min(len(cells), len(layout.header))
                extra = "few" if len(cells) < len(layout.header) else "many"
                raise DemonstrationError(
                    where,
                    f"too {extra} cells: the row has {len(cells)}, the header has "
                    f"{len(layout.header)}",
                    reader.line_num,
                    _column_name(layout, k),
                )
            rows.append(cells)
            lines.append(reader.line_num)
    except csv.Error as exc:
        raise DemonstrationError(where, f"malformed CSV: {exc}", reader.line_num) from exc
    if layout is None:
        raise DemonstrationError(
            where, "empty file: expected a header row (t, effector.x, effector.y, ..., contact)", 1
        )
    if not rows:
        raise DemonstrationError(
            where, "no samples after the header (a demonstration needs at least 2)", 1, "t"
        )
    data = _to_numbers(where, layout, rows, lines)
    line_of = np.asarray(lines)
    bad = np.argwhere(~np.isfinite(data))
    if bad.size:
        r, c = (int(v) for v in bad[0])
        raise DemonstrationError(
            where,
            f"{clip_repr(rows[r][c])} is not a finite number",
            int(line_of[r]),
            layout.header[c],
        )
    t = np.ascontiguousarray(data[:, layout.index["t"]])
    step = np.flatnonzero(np.diff(t) <= 0.0)
    if step.size:
        r = int(step[0]) + 1
        raise DemonstrationError(
            where,
            f"t = {float(t[r])!r} is not greater than the previous t = {float(t[r - 1])!r}; "
            "times must be strictly increasing",
            int(line_of[r]),
            "t",
        )
    contact_f = data[:, layout.index["contact"]]
    off = np.flatnonzero((contact_f != 0.0) & (contact_f != 1.0))
    if off.size:
        r = int(off[0])
        raise DemonstrationError(
            where,
            f"contact is {clip_repr(rows[r][layout.index['contact']])}, expected 0 or 1",
            int(line_of[r]),
            "contact",
        )
    if len(rows) < 2:
        raise DemonstrationError(
            where, "only 1 sample (a demonstration needs at least 2)", int(line_of[0]), "t"
        )
    positions: dict[str, FloatArray] = {}
    orientations: dict[str, FloatArray] = {}
    axes = ("x", "y", "z")[: layout.dim]
    for point, parts in layout.points.items():
        positions[point] = np.ascontiguousarray(data[:, [parts[a] for a in axes]])
        if "yaw" in parts:
            orientations[point] = np.ascontiguousarray(data[:, parts["yaw"]])
        elif "qw" in parts:
            q, bad_row = normalize_quaternions(data[:, [parts[c] for c in _QUATERNION]])
            if bad_row is not None:
                norm = float(np.linalg.norm(q[bad_row]))
                raise DemonstrationError(
                    where,
                    f"quaternion of {point!r} has norm {norm:.3g}, too close to zero to normalise",
                    int(line_of[bad_row]),
                    f"{point}.qw",
                )
            orientations[point] = q
    return Demonstration(
        name=p.stem,
        label=label if label is not None else p.absolute().parent.name,
        t=t,
        positions=positions,
        contact=contact_f.astype(np.int8),
        orientations=orientations,
        path=where,
    )


def _to_numbers(where: str, layout: _Layout, rows: list[list[str]], lines: list[int]) -> FloatArray:
    """Convert the cells to floats, shape (n, columns); names the first cell that is not one."""
    try:
        return np.array(rows, dtype=np.float64)
    except ValueError:
        pass
    for r, row in enumerate(rows):
        for c, cell in enumerate(row):
            if not _is_number(cell):
                what = "an empty cell" if cell == "" else clip_repr(cell)
                raise DemonstrationError(
                    where, f"{what} is not a number", lines[r], layout.header[c]
                )
    raise DemonstrationError(where, "cells could not be read as numbers", lines[0])


# --------------------------------------------------------------------------------------------
# checking and writing


def check_demonstration(demo: Demonstration, where: str = "<demonstration>") -> None:
    """Check that an in-memory demonstration satisfies the CSV contract.

    Args:
        demo: the demonstration to check.
        where: names it in messages (a file path or the demonstration's name).

    Raises:
        DemonstrationError: naming ``where`` and the point or array at fault.
    """
    t = np.asarray(demo.t)
    if t.ndim != 1 or t.shape[0] < 2:
        raise DemonstrationError(where, f"t has shape {t.shape}, expected (n,) with n >= 2")
    n = t.shape[0]
    if not np.all(np.isfinite(t)):
        raise DemonstrationError(where, "t holds non-finite values", column="t")
    if np.any(np.diff(t) <= 0.0):
        k = int(np.flatnonzero(np.diff(t) <= 0.0)[0]) + 1
        raise DemonstrationError(
            where,
            f"t is not strictly increasing at sample {k}: {float(t[k - 1])!r} then {float(t[k])!r}",
            column="t",
        )
    if EFFECTOR not in demo.positions:
        raise DemonstrationError(where, f"no positions of the robot's point {EFFECTOR!r}")
    dims = set()
    for name, pos in demo.positions.items():
        if POINT_NAME.fullmatch(name) is None:
            raise DemonstrationError(where, f"invalid point name {name!r}")
        arr = np.asarray(pos)
        if arr.ndim != 2 or arr.shape[0] != n or arr.shape[1] not in (2, 3):
            raise DemonstrationError(
                where, f"positions of {name!r} have shape {arr.shape}, expected ({n}, 2 or 3)"
            )
        if not np.all(np.isfinite(arr)):
            raise DemonstrationError(where, f"positions of {name!r} hold non-finite values")
        dims.add(arr.shape[1])
    if len(dims) > 1:
        raise DemonstrationError(
            where, f"points have different dimensions {sorted(dims)}; all must be equal"
        )
    for name, ori in demo.orientations.items():
        if name not in demo.positions:
            raise DemonstrationError(where, f"orientation of {name!r}, which has no positions")
        arr = np.asarray(ori)
        if arr.shape not in ((n,), (n, 4)):
            raise DemonstrationError(
                where,
                f"orientation of {name!r} has shape {arr.shape}, expected ({n},) for yaw or "
                f"({n}, 4) for a quaternion",
            )
        if not np.all(np.isfinite(arr)):
            raise DemonstrationError(where, f"orientation of {name!r} holds non-finite values")
        if arr.ndim == 2:
            _, bad = normalize_quaternions(arr)
            if bad is not None:
                raise DemonstrationError(
                    where, f"quaternion of {name!r} at sample {bad} has a near-zero norm"
                )
    contact = np.asarray(demo.contact)
    if contact.shape != (n,):
        raise DemonstrationError(where, f"contact has shape {contact.shape}, expected ({n},)")
    if not np.all((contact == 0) | (contact == 1)):
        raise DemonstrationError(where, "contact holds values other than 0 and 1")


def demonstration_columns(demo: Demonstration) -> list[str]:
    """The header written for ``demo``: t, effector, objects sorted by name, contact.

    Each point contributes x, y, (z), then yaw or qw, qx, qy, qz when it has an orientation.
    """
    columns = ["t"]
    axes = ("x", "y", "z")[: demo.dim]
    for point in [EFFECTOR, *demo.objects]:
        columns += [f"{point}.{a}" for a in axes]
        kind = demo.orientation_kind(point)
        if kind == "yaw":
            columns.append(f"{point}.yaw")
        elif kind == "quaternion":
            columns += [f"{point}.{c}" for c in _QUATERNION]
    columns.append("contact")
    return columns


def demonstration_to_csv(demo: Demonstration) -> str:
    """Render ``demo`` as CSV text (floats in ``repr`` precision, so reading it back is exact).

    Raises:
        DemonstrationError: ``demo`` breaks the contract (see :func:`check_demonstration`).
    """
    check_demonstration(demo, demo.path or demo.name or "<demonstration>")
    return _render(demo)


def _render(demo: Demonstration) -> str:
    """CSV text of a demonstration that has passed :func:`check_demonstration`."""
    blocks: list[FloatArray] = [np.asarray(demo.t, dtype=np.float64)[:, None]]
    for point in [EFFECTOR, *demo.objects]:
        blocks.append(np.asarray(demo.positions[point], dtype=np.float64))
        ori = demo.orientations.get(point)
        if ori is not None:
            o = np.asarray(ori, dtype=np.float64)
            blocks.append(o[:, None] if o.ndim == 1 else o)
    numbers = np.hstack(blocks).tolist()
    contact = np.asarray(demo.contact).astype(int).tolist()
    buf = io.StringIO()
    writer = csv.writer(buf, lineterminator="\n")
    writer.writerow(demonstration_columns(demo))
    for row, c in zip(numbers, contact, strict=True):
        writer.writerow([*map(repr, row), c])
    return buf.getvalue()


def write_demonstration(path: str | Path, demo: Demonstration) -> None:
    """Write ``demo`` to a CSV file atomically (see :func:`learner.io.atomic.atomic_write`).

    Column order: t, effector, the objects sorted by name, contact. Floats are written with
    ``repr`` precision, so :func:`read_demonstration` gives back the same numbers exactly.

    Args:
        path: the destination file; missing parent folders are created.
        demo: the demonstration.

    Raises:
        DemonstrationError: ``demo`` breaks the contract (message names ``path``).
    """
    check_demonstration(demo, str(path))
    atomic_write(path, _render(demo))


# --------------------------------------------------------------------------------------------
# demonstration sets


def read_demo_set(folder: str | Path, *, max_bytes: int = DEFAULT_MAX_BYTES) -> list[Demonstration]:
    """Read every ``*.csv`` of a folder, sorted by file name, labelled with the folder name.

    All demonstrations of a set must have the same points, dimension and orientation kinds.

    Args:
        folder: the demonstration set ``DEMOS/<label>``.
        max_bytes: the size cap of each file [bytes] (see :func:`read_demonstration`).

    Returns:
        The demonstrations, at least one.

    Raises:
        DemonstrationError: the folder is missing or holds no CSV file, a file is malformed, or
            the files disagree on their points.
    """
    root = Path(folder)
    if not root.is_dir():
        raise DemonstrationError(str(folder), "not a folder of demonstration CSV files")
    files = sorted(f for f in root.glob("*.csv") if f.is_file())
    if not files:
        raise DemonstrationError(str(folder), "no demonstration files (*.csv) in this folder")
    label = root.absolute().name
    demos = [read_demonstration(f, label, max_bytes=max_bytes) for f in files]
    first = demos[0]
    for demo in demos[1:]:
        _check_same_points(first, demo)
    return demos


def _signature(demo: Demonstration) -> tuple[int, list[tuple[str, str | None]]]:
    return demo.dim, [(p, demo.orientation_kind(p)) for p in sorted(demo.positions)]


def _check_same_points(first: Demonstration, demo: Demonstration) -> None:
    (d0, p0), (d1, p1) = _signature(first), _signature(demo)
    if d0 != d1:
        raise DemonstrationError(
            demo.path, f"positions are {d1}-D but {Path(first.path).name} has {d0}-D positions"
        )
    if p0 != p1:
        raise DemonstrationError(
            demo.path,
            f"points (name, orientation) {_describe(p1)} differ from those of "
            f"{Path(first.path).name}: {_describe(p0)}",
        )


def _describe(points: Sequence[tuple[str, str | None]]) -> str:
    return "[" + ", ".join(p if k is None else f"{p} ({k})" for p, k in points) + "]"


def read_demo_sets(
    train_dir: str | Path,
    *,
    max_bytes: int = DEFAULT_MAX_BYTES,
    skipped: dict[str, DemonstrationError] | None = None,
) -> dict[str, list[Demonstration]]:
    """Read every demonstration set below ``train_dir``.

    Each immediate subfolder holding at least one ``*.csv`` is one set; its name is the label.
    Subfolders without CSV files and hidden folders (``.name``) are ignored.

    Args:
        train_dir: the folder ``DEMOS/``.
        max_bytes: the size cap of each file [bytes] (see :func:`read_demonstration`).
        skipped: when given, a set that cannot be read is left out and its error stored here
            (label -> error) instead of raised.

    Returns:
        label -> demonstrations, labels sorted.

    Raises:
        DemonstrationError: ``train_dir`` is missing, has no set, or a set is malformed (with
            ``skipped``: no set could be read).
    """
    root = Path(train_dir)
    if not root.is_dir():
        raise DemonstrationError(str(train_dir), "not a folder of demonstration sets")
    sets = {}
    for sub in sorted(root.iterdir()):
        if sub.is_dir() and not sub.name.startswith(".") and any(sub.glob("*.csv")):
            try:
                sets[sub.name] = read_demo_set(sub, max_bytes=max_bytes)
            except DemonstrationError as exc:
                if skipped is None:
                    raise
                skipped[sub.name] = exc
    if not sets and skipped:
        raise next(iter(skipped.values()))
    if not sets:
        raise DemonstrationError(
            str(train_dir), "no demonstration sets: expected subfolders <label>/*.csv"
        )
    return sets


TRUNCATED_RATIO = 0.5
"""A demonstration of a set shorter than this fraction of the others' median both in samples
and in time looks cut short (:func:`truncation_warnings`)."""


def truncation_warnings(demos: Sequence[Demonstration]) -> list[str]:
    """Why demonstrations look cut short: one line each, naming the file.

    A CSV file whose last byte is not a line break (every writer ends its last row with one:
    the last row may be cut mid-way, at a cell boundary), and, in a set of three or more, a
    demonstration with fewer than :data:`TRUNCATED_RATIO` of the set's median number of
    samples and of its median duration (a file cut at a row boundary reads as a valid, shorter
    demonstration; both shrink, where a demonstration merely done faster or sampled more
    sparsely differs in one).

    Args:
        demos: one demonstration set (``path`` of each set when read from a file).

    Returns:
        The warnings, in the order of ``demos``; empty when nothing looks truncated.
    """
    out: list[str] = []
    rows = np.array([d.n_samples for d in demos], dtype=float)
    durations = np.array([float(d.t[-1] - d.t[0]) for d in demos])
    many = len(demos) >= 3
    for k, demo in enumerate(demos):
        where = demo.path or demo.name
        reasons = []
        if demo.path.endswith(".csv"):
            try:
                with open(demo.path, "rb") as f:
                    f.seek(-1, os.SEEK_END)
                    if f.read(1) != b"\n":
                        reasons.append("the file does not end with a line break")
            except OSError:
                pass
        if many:
            others_rows = float(np.median(np.delete(rows, k)))
            others_t = float(np.median(np.delete(durations, k)))
            if rows[k] < TRUNCATED_RATIO * others_rows and (
                durations[k] < TRUNCATED_RATIO * others_t
            ):
                reasons.append(
                    f"{int(rows[k])} samples and {durations[k]:.3g} s, against medians of "
                    f"{others_rows:g} samples and {others_t:.3g} s in the others"
                )
        if reasons:
            out.append(f"{where}: looks truncated: {'; '.join(reasons)}")
    return out


__all__ = [
    "DEFAULT_MAX_BYTES",
    "MIN_QUATERNION_NORM",
    "POINT_NAME",
    "TRUNCATED_RATIO",
    "check_demonstration",
    "demonstration_columns",
    "demonstration_to_csv",
    "normalize_quaternions",
    "read_demo_set",
    "read_demo_sets",
    "read_demonstration",
    "truncation_warnings",
    "write_demonstration",
]
