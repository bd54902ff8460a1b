"""The LASA handwriting dataset (Khansari-Zadeh and Billard, 2011) as demonstrations.

A LASA file ``<Shape>.mat`` (MATLAB 5) holds ``dt`` [s] and ``demos``, a cell array of human
demonstrations; each is a struct with ``pos`` (2 x n positions), ``t`` (1 x n times [s]),
``vel``, ``acc`` and ``dt``. :func:`read_lasa` turns each demonstration into a
:class:`~learner.demonstration.Demonstration` of the effector alone (2-D, no objects, contact
always 0); :func:`import_lasa` writes them as demonstration CSV files, one set per shape.

This module does not know where the dataset lives: callers pass the paths of their copy.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
import scipy.io

from learner.demo_files import write_demonstration
from learner.demonstration import EFFECTOR, Demonstration, FloatArray
from learner.errors import DatasetError


def _positive_dt(value: Any) -> float | None:
    """A LASA ``dt`` as a positive finite float, or None when it is not one."""
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        return None
    if arr.size != 1:
        return None
    dt = float(arr.reshape(()))
    return dt if math.isfinite(dt) and dt > 0 else None


def _times(where: str, demo: dict[str, Any], n: int, file_dt: float | None) -> FloatArray:
    """The demonstration's sample times, or times rebuilt from dt when they are unusable."""
    t: FloatArray | None = None
    if "t" in demo:
        try:
            t = np.asarray(demo["t"], dtype=np.float64).reshape(-1)
        except (TypeError, ValueError):
            t = None
    if t is not None and t.shape == (n,) and np.all(np.isfinite(t)) and np.all(np.diff(t) > 0.0):
        return np.ascontiguousarray(t)
    dt = _positive_dt(demo.get("dt"))
    if dt is None:
        dt = file_dt
    if dt is None:
        raise DatasetError(
            f"{where}.t: the times are missing or not strictly increasing and there is no "
            "positive 'dt' to rebuild them from"
        )
    start = float(t[0]) if t is not None and t.size and math.isfinite(t[0]) else 0.0
    return start + dt * np.arange(n, dtype=np.float64)


def read_lasa(path: str | Path) -> list[Demonstration]:
    """Read the demonstrations of one LASA ``.mat`` file.

    Each demonstration becomes ``Demonstration(name=f"{label}_{k}", label=label, ...)`` with
    ``label`` the file stem (e.g. ``"GShape"``) and ``k`` = 1, 2, ...: effector positions
    ``pos.T`` (shape (n, 2), the dataset's units, mm), times ``t`` [s], contact all 0, no
    objects and no orientations.

    The dataset's times start at 0 and are strictly increasing. Should a demonstration's ``t``
    be missing, of the wrong length, non-finite or not strictly increasing, the times are
    rebuilt as ``t[0] + k * dt`` (``t[0]`` = 0 when unusable) from the demonstration's ``dt``,
    or the file's ``dt`` when the demonstration has none.

    Args:
        path: a LASA ``.mat`` file.

    Returns:
        The demonstrations in file order.

    Raises:
        DatasetError: the file cannot be read as MATLAB data, or a field is missing or
            malformed; the message names the file and the field (e.g. ``demos[3].pos``).
    """
    p = Path(path)
    label = p.stem
    if not p.is_file():
        raise DatasetError(f"{path}: no such file")
    try:
        mat = scipy.io.loadmat(p, simplify_cells=True)
    except OSError as exc:
        raise DatasetError(f"{path}: cannot read the file: {exc.strerror or exc}") from exc
    except Exception as exc:  # scipy raises ValueError, MatReadError, TypeError, ... on junk
        raise DatasetError(f"{path}: not a MATLAB .mat file ({exc})") from exc
    if "demos" not in mat:
        fields = sorted(k for k in mat if not k.startswith("__"))
        raise DatasetError(f"{path}: no field 'demos' (fields: {fields})")
    demos = mat["demos"]
    if isinstance(demos, dict):  # a 1 x 1 cell array is simplified to its single struct
        demos = [demos]
    if isinstance(demos, np.ndarray) and demos.dtype == object:
        demos = list(demos.reshape(-1))
    if not isinstance(demos, list) or not demos:
        raise DatasetError(f"{path}: field 'demos' must be a non-empty cell array of structs")
    file_dt = _positive_dt(mat.get("dt"))
    out = []
    for k, demo in enumerate(demos):
        where = f"{path}: demos[{k}]"
        if not isinstance(demo, dict):
            raise DatasetError(f"{where}: expected a struct with fields 'pos' and 't'")
        if "pos" not in demo:
            raise DatasetError(f"{where}.pos: missing (fields: {sorted(demo)})")
        try:
            pos = np.asarray(demo["pos"], dtype=np.float64)
        except (TypeError, ValueError) as exc:
            raise DatasetError(f"{where}.pos: not an array of numbers ({exc})") from exc
        if pos.ndim != 2 or pos.shape[0] != 2 or pos.shape[1] < 2:
            raise DatasetError(
                f"{where}.pos: shape {pos.shape}, expected (2, n) with n >= 2 samples"
            )
        if not np.all(np.isfinite(pos)):
            col = int(np.flatnonzero(~np.isfinite(pos).all(axis=0))[0])
            raise DatasetError(f"{where}.pos: sample {col} is not finite: {pos[:, col]}")
        n = pos.shape[1]
        out.append(
            Demonstration(
                name=f"{label}_{k + 1}",
                label=label,
                t=_times(where, demo, n, file_dt),
                positions={EFFECTOR: np.ascontiguousarray(pos.T)},
                contact=np.zeros(n, dtype=np.int8),
                path=str(path),
            )
        )
    return out


def import_lasa(files: Sequence[str | Path], out_dir: str | Path) -> list[Path]:
    """Convert LASA ``.mat`` files to demonstration CSV sets.

    Every file is read before anything is written, so a bad file leaves ``out_dir``
    untouched. Demonstration ``k`` of ``<label>.mat`` goes to
    ``out_dir/<label>/<label>_<k>.csv`` (existing files of those names are replaced, each
    atomically; folders are created).

    Args:
        files: LASA ``.mat`` files, at most one per label (file stem).
        out_dir: the demonstration folder ``DEMOS/``.

    Returns:
        The written CSV paths, in the order of ``files`` then demonstrations.

    Raises:
        DatasetError: no file given, two files with one label, or a file is malformed.
    """
    if not files:
        raise DatasetError("import_lasa: no LASA .mat file given")
    sets: dict[str, list[Demonstration]] = {}
    origin: dict[str, str] = {}
    for f in files:
        label = Path(f).stem
        if label in sets:
            raise DatasetError(
                f"{f}: label {label!r} is already taken by {origin[label]}; one file per label"
            )
        sets[label] = read_lasa(f)
        origin[label] = str(f)
    root = Path(out_dir)
    written = []
    for label, demos in sets.items():
        for demo in demos:
            target = root / label / f"{demo.name}.csv"
            write_demonstration(target, demo)
            written.append(target)
    return written


__all__ = ["import_lasa", "read_lasa"]
