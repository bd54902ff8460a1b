"""Inputs the fuzzing found, written out by hand: each is rejected with the documented error.

Or, for a quaternion of huge finite components, normalised without overflow or rejected
clearly. The fuzzing itself is ``test_fuzz_decoders.py``.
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
from fuzz_engine import Case, dumps, nested, run_case, set_at
from fuzz_lasa import savemat_bytes
from fuzz_strategies import decoders
from fuzz_tube import small_tube

from learner.errors import DatasetError, DemonstrationError, EnvironmentFileError
from learner.io.demo_files import read_demonstration
from learner.io.environment_file import environment_from_json
from learner.io.lasa import read_lasa
from learner.tube import tube_to_obj

T = TypeVar("T")

DECODERS = decoders()


def _tube_obj(**change: object) -> dict[str, object]:
    obj = tube_to_obj(small_tube())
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
