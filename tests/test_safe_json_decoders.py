"""The decoders built on learner.io.safe_json: each fuzzing finding, fixed, checked by hand.

Tube, environment, status and disturbance parse with :func:`learner.io.safe_json.load_json`; the
CSV and LASA readers share its size cap and message clipping. Every case here is one a
reader can verify with pen and paper (the numbers are in the comments).
"""

import json
import math
import warnings
from pathlib import Path

import numpy as np
import pytest
import scipy.io

from executor.state import Status
from learner.covariance import MIN_EIGENVALUE_RATIO, check_covariances
from learner.errors import DatasetError, DemonstrationError, EnvironmentFileError, TubeError
from learner.io.demo_files import normalize_quaternions, read_demonstration
from learner.io.environment_file import environment_from_json
from learner.io.lasa import read_lasa
from learner.io.tube_file import tube_from_json
from learner.tube import Tube, tube_to_obj
from pft import codec
from pft.sim import disturbance as dist

BIG = "1" + "0" * 400  # 10^400, a valid JSON integer that no float64 holds
DIGITS = "7" * 5000  # more digits than Python converts to int by default
H = 1 / math.sqrt(2)


def strict(fn, *args, **kwargs):
    """``fn(*args, **kwargs)`` with every RuntimeWarning (numpy overflow) raised as an error."""
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        return fn(*args, **kwargs)


# --------------------------------------------------------------------------------------------
# tube


def small_tube(**change) -> Tube:
    fields = {
        "label": "hand",
        "dt": 0.5,
        "frame": "world",
        "mean": np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0]]),
        "covariance": np.array([np.eye(2) * 0.1, np.eye(2) * 0.2, np.eye(2) * 0.3]),
        "contact": np.array([0, 1, 0]),
        "key_steps": [0, 1, 2],
        "variables": [
            {
                "kind": "abs",
                "quantity": "position",
                "key": 1,
                "ref_key": None,
                "object": None,
                "mean": [1.0, 0.0],
                "covariance": [[0.1, 0.0], [0.0, 0.1]],
            }
        ],
        "environment": environment_from_json('{"box": [1.0, 0.0]}'),
        "n_demonstrations": 3,
        "created": "2025-01-31T12:00:00.000Z",
        "orientation": {
            "kind": "yaw",
            "mean": [[0.0], [0.5], [1.0]],
            "covariance": [[[0.01]], [[0.01]], [[0.01]]],
        },
    }
    fields.update(change)
    return Tube(**fields)


def tube_text(path: tuple, literal: str) -> bytes:
    """The tube's JSON with the number at ``path`` replaced by the raw token ``literal``."""
    obj = tube_to_obj(small_tube())
    target = obj
    for step in path[:-1]:
        target = target[step]
    target[path[-1]] = "@@"
    return json.dumps(obj).replace('"@@"', literal).encode()


def tube_rejects(payload: bytes, fragment: str) -> str:
    with pytest.raises(TubeError) as info:
        strict(tube_from_json, payload, "pft/athlete/tube")
    message = str(info.value)
    assert message.startswith("pft/athlete/tube: "), message
    assert fragment in message, message
    return message


@pytest.mark.parametrize(
    ("path", "fragment"),
    [
        (("dt",), "dt must be finite: expected a finite number, got 1000"),
        (("mean", 2, 1), "mean[2, 1]: expected a finite number, got 1000"),
        (("covariance", 1, 0, 0), "covariance[1, 0, 0]: expected a finite number"),
        (("variables", 0, "mean", 0), "variables[0].mean[0]: expected a finite number"),
        (("variables", 0, "covariance", 1, 1), "variables[0].covariance[1, 1]: expected a"),
        (("orientation", "mean", 1, 0), "orientation.mean[1, 0]: expected a finite number"),
        (("orientation", "covariance", 2, 0, 0), "orientation.covariance[2, 0, 0]: expected"),
    ],
)
def test_tube_integer_beyond_a_double_is_named(path, fragment):
    message = tube_rejects(tube_text(path, BIG), fragment)
    assert "...(401 digits) (out of the range of a float64)" in message
    assert len(message) < 300


def test_tube_from_json_round_trip_still_holds():
    made = small_tube()
    assert strict(tube_from_json, json.dumps(tube_to_obj(made))) == made


def test_singular_covariance_is_rejected():
    # [[2, 2], [2, 2]] has eigenvalues 0 and 4 (trace 4, determinant 0); Cholesky succeeds on
    # it through rounding, so the check looks at the eigenvalues.
    cov = np.array([np.eye(2), [[2.0, 2.0], [2.0, 2.0]], np.eye(2)])
    with pytest.raises(TubeError, match=r"covariance\[1\] is not positive definite"):
        small_tube(covariance=cov)
    obj = tube_to_obj(small_tube())
    obj["covariance"] = cov.tolist()
    tube_rejects(json.dumps(obj).encode(), "covariance[1] is not positive definite")


def test_conditioning_floor_is_relative():
    # diag(1, w): the ratio of the eigenvalues is w; the floor is 1e-12
    assert MIN_EIGENVALUE_RATIO == 1e-12
    check_covariances(np.array([np.diag([1.0, 1e-11])]), "c")
    check_covariances(np.array([np.diag([1e-20, 1e-20])]), "c")  # tiny but round: accepted
    with pytest.raises(TubeError) as info:
        check_covariances(np.array([np.eye(2), np.diag([1.0, 1e-13])]), "c")
    assert str(info.value) == (
        "c[1] is nearly singular: its smallest eigenvalue 1e-13 is not above 1e-12 x its largest 1"
    )
    with pytest.raises(TubeError, match=r"^covariance\[0\] is nearly singular"):
        small_tube(covariance=[np.diag([1.0, 1e-13])] * 3)


def test_tube_constructor_refuses_text_and_none_in_arrays():
    # numpy alone would read "1.5" as 1.5 and None as NaN
    with pytest.raises(TubeError, match=r"mean: not an array of numbers: it holds strings"):
        small_tube(mean=[["0", "0"], ["1", "0"], ["1", "1"]])
    with pytest.raises(TubeError, match=r"covariance\[0, 0, 0\]: expected a number, got None"):
        small_tube(covariance=[[[None, 0.0], [0.0, 1.0]]] + [np.eye(2).tolist()] * 2)
    with pytest.raises(TubeError, match=r"dt must be finite: expected a finite number, got 1000"):
        small_tube(dt=10**400)


def test_tube_lone_surrogate_label_is_rejected():
    # the label would parse to "\ud800", which tube_to_json and Tube.id() cannot encode
    obj = tube_to_obj(small_tube())
    text = json.dumps(obj).replace('"label": "hand"', '"label": "ha\\ud800nd"')
    tube_rejects(text.encode(), "\\ud800 is a lone UTF-16 surrogate")


def test_tube_messages_are_clipped():
    obj = tube_to_obj(small_tube())
    obj["schema"] = "y" * 10_000
    message = tube_rejects(json.dumps(obj).encode(), "unknown tube schema 'yyy")
    assert len(message) < 300


# --------------------------------------------------------------------------------------------
# quaternions (environment and CSV readers)


def test_normalize_quaternions_by_hand():
    q = np.array(
        [
            [1e308, 1e308, 0.0, 0.0],  # norm sqrt(2) e308 overflows a double
            [0.0, 3.0, 0.0, 4.0],  # norm 5
            [1.0, 0.0, 0.0, 0.0],  # already unit: kept bit for bit
            [0.0, 0.0, -1e-5, 0.0],  # norm 1e-5, above the 1e-6 floor
        ]
    )
    unit, bad = strict(normalize_quaternions, q)
    assert bad is None
    np.testing.assert_allclose(unit, [[H, H, 0, 0], [0, 0.6, 0, 0.8], [1, 0, 0, 0], [0, 0, -1, 0]])
    assert unit[2].tobytes() == q[2].tobytes()
    assert strict(normalize_quaternions, np.array([1e-300, 0, 0, 0]))[1] == 0  # below the floor
    assert strict(normalize_quaternions, np.zeros((2, 4)))[1] == 0
    assert strict(normalize_quaternions, np.array([[1, 0, 0, 0], [np.inf, 0, 0, 0]]))[1] == 1
    assert strict(normalize_quaternions, np.array([[1, 0, 0, 0], [np.nan, 0, 0, 0]]))[1] == 1


def test_environment_huge_quaternion_is_normalised():
    text = json.dumps({"box": {"position": [0, 0], "quaternion": [1e308, 1e308, 0, 0]}})
    env = strict(environment_from_json, text, "scene.json")
    np.testing.assert_allclose(env.orientations["box"], [H, H, 0, 0])


def test_environment_messages_are_clipped():
    with pytest.raises(EnvironmentFileError) as info:
        environment_from_json(json.dumps({"box": ["y" * 10_000, 1]}), "scene.json")
    message = str(info.value)
    assert message.startswith("scene.json: entry 'box': position[0] is a string 'yyy")
    assert "...(10002 characters), expected a number" in message
    assert len(message) < 200


# --------------------------------------------------------------------------------------------
# demonstration CSV


CSV = "t,effector.x,effector.y,contact\n0.0,0.0,0.0,0\n0.1,1.0,2.0,0\n"


def test_csv_size_cap(tmp_path: Path):
    path = tmp_path / "d.csv"
    path.write_text(CSV)
    size = len(CSV)
    assert size == 60  # a header of 32 characters and two rows of 14, all ASCII (1 byte each)
    assert read_demonstration(path, max_bytes=size).t.tolist() == [0.0, 0.1]
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(path, max_bytes=size - 1)
    assert str(info.value) == f"{path}: {size} bytes is more than the limit of {size - 1} bytes"


def test_csv_huge_cell_message_is_clipped(tmp_path: Path):
    path = tmp_path / "d.csv"
    path.write_text(CSV.replace("1.0,2.0", "a" * 10_000 + ",2.0"))
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(path)
    assert info.value.line == 3 and info.value.column == "effector.x"
    assert "...(10002 characters) is not a number" in str(info.value)
    assert len(str(info.value)) < 300


def test_csv_huge_header_cell_is_clipped(tmp_path: Path):
    path = tmp_path / "d.csv"
    path.write_text(CSV.replace("contact\n", "contact," + "q" * 5000 + "\n"))
    with pytest.raises(DemonstrationError) as info:
        read_demonstration(path)
    assert info.value.column == "q" * 80 + "..."
    assert "unknown column 'qqq" in str(info.value) and len(str(info.value)) < 600


def test_csv_huge_quaternion_is_normalised(tmp_path: Path):
    path = tmp_path / "q.csv"
    path.write_text(
        "t,effector.x,effector.y,effector.qw,effector.qx,effector.qy,effector.qz,contact\n"
        "0.0,0.0,0.0,1e308,1e308,0.0,0.0,0\n"
        "0.1,0.0,0.0,0.0,0.0,3.0,4.0,0\n"
    )
    demo = strict(read_demonstration, path)
    np.testing.assert_allclose(demo.orientations["effector"], [[H, H, 0, 0], [0, 0, 0.6, 0.8]])


# --------------------------------------------------------------------------------------------
# LASA


def write_mat(path: Path, pos: np.ndarray, t: np.ndarray) -> None:
    cells = np.empty((1, 1), dtype=object)
    cells[0, 0] = {"pos": pos, "t": t}
    scipy.io.savemat(path, {"demos": cells, "dt": 0.1})


def test_lasa_complex_positions_and_times_are_rejected(tmp_path: Path):
    path = tmp_path / "C.mat"
    pos = np.array([[1.0, 2.0, 3.0], [0.0, 0.0, 0.0]])
    t = np.array([[0.0, 0.1, 0.2]])
    write_mat(path, pos + 1j, t)
    with pytest.raises(DatasetError, match=r"C\.mat: demos\[0\]\.pos: not an array of real"):
        strict(read_lasa, path)
    write_mat(path, pos, t + 1j)
    with pytest.raises(DatasetError, match=r"C\.mat: demos\[0\]\.t: expected real times"):
        strict(read_lasa, path)
    write_mat(path, pos, t)
    (demo,) = strict(read_lasa, path)
    assert demo.effector.tolist() == [[1.0, 0.0], [2.0, 0.0], [3.0, 0.0]]


def test_lasa_size_cap(tmp_path: Path):
    path = tmp_path / "S.mat"
    write_mat(path, np.zeros((2, 3)), np.array([[0.0, 0.1, 0.2]]))
    size = path.stat().st_size
    assert len(read_lasa(path, max_bytes=size)) == 1
    with pytest.raises(DatasetError, match=f"{size} bytes is more than the limit of {size - 1}"):
        read_lasa(path, max_bytes=size - 1)


# --------------------------------------------------------------------------------------------
# status


def made_status() -> Status:
    return Status(
        stamp=2.5,
        mode="tracking",
        tube_id="abc123",
        progress=0.25,
        step=49.0,
        mahalanobis=1.5,
        inside=True,
        slack=0.0,
        solve_time_ms=3.25,
        iterations=12,
        last_error=None,
    )


def status_obj() -> dict:
    return json.loads(codec.encode_status(made_status()))


def status_rejects(payload: bytes | str, field: str, fragment: str) -> str:
    with pytest.raises(codec.CodecError) as info:
        strict(codec.decode_status, payload)
    assert info.value.payload == "status" and info.value.field == field
    assert fragment in info.value.reason, info.value.reason
    return info.value.reason


def test_status_parser_holes_are_closed():
    text = json.dumps(status_obj())
    status_rejects("[" * 100_000 + "]" * 100_000, "json", "JSON nested too deeply")
    status_rejects(text.replace('"stamp": 2.5', f'"stamp": {DIGITS}'), "json", "invalid JSON")
    status_rejects(text.replace('"slack": 0.0', '"slack": NaN'), "json", "NaN is not a JSON")
    status_rejects(text[:-1] + ', "mode": "idle"}', "json", "duplicate key 'mode'")
    bad = text.replace('"abc123"', '"a\\ud800"')
    status_rejects(bad, "json", "lone UTF-16 surrogate")
    raw = text.replace('"abc123"', '"a@"').encode().replace(b"@", b"\xed\xa0\x80")
    status_rejects(raw, "json", "not UTF-8")


def test_status_numbers_must_be_finite_doubles():
    text = json.dumps(status_obj())
    huge = text.replace('"mahalanobis": 1.5', f'"mahalanobis": {BIG}')
    reason = status_rejects(huge, "mahalanobis", "out of the range")
    assert reason.startswith("expected a finite number, got 1000")
    status_rejects(text.replace('"progress": 0.25', '"progress": 1e400'), "progress", "got inf")
    status_rejects(text.replace('"slack": 0.0', '"slack": true'), "slack", "got bool True")


def test_status_size_cap_and_clipped_messages():
    data = codec.encode_status(made_status())
    assert codec.decode_status(data, max_bytes=len(data)).status == made_status()
    with pytest.raises(codec.CodecError) as info:
        codec.decode_status(data, max_bytes=len(data) - 1)
    assert info.value.field == "json"
    assert info.value.reason == f"{len(data)} bytes is more than the limit of {len(data) - 1} bytes"
    assert codec.STATUS_MAX_BYTES == 1024 * 1024
    obj = status_obj()
    obj["mode"] = "m" * 10_000
    reason = status_rejects(json.dumps(obj), "mode", "'mmm")
    assert len(reason) < 200
    obj["mode"] = []
    status_rejects(json.dumps(obj), "mode", "[]; valid: idle")


# --------------------------------------------------------------------------------------------
# disturbance


def dist_rejects(payload: bytes | str, fragment: str, field: str | None = None) -> str:
    with pytest.raises(dist.DisturbanceError) as info:
        strict(dist.decode, payload)
    message = str(info.value)
    assert message.startswith("disturbance"), message
    assert info.value.field == field
    assert fragment in message, message
    return message


def test_disturbance_parser_holes_are_closed():
    dist_rejects('{"a":' * 100_000 + "null" + "}" * 100_000, "JSON nested too deeply")
    dist_rejects(f'{{"schema": "pft.disturbance/1", "duration": {DIGITS}}}', "invalid JSON")
    dist_rejects('{"schema": "pft.disturbance/1", "schema": "x"}', "duplicate key 'schema'")
    dist_rejects('{"schema": "pft.disturbance/1", "type": []}', "unknown type []", "type")
    dist_rejects('{"schema": "pft.disturbance/1", "type": {}}', "unknown type {}", "type")
    message = dist_rejects(
        f'{{"schema": "pft.disturbance/1", "type": "tool_force", "force": [{BIG}, 0, 0], '
        '"duration": 1}',
        "expected a finite number, got 1000",
        "force[0]",
    )
    assert message.startswith("disturbance field 'force[0]': ") and len(message) < 200


def test_disturbance_size_cap():
    push = dist.JointImpulse(joints=("limb1_hp",), delta_v=(0.25,))
    data = dist.encode(push)
    assert dist.decode(data, max_bytes=len(data)) == push
    with pytest.raises(dist.DisturbanceError, match="more than the limit"):
        dist.decode(data, max_bytes=len(data) - 1)


def test_disturbance_duplicate_joints_named_once_each():
    names = [f"j{k}" for k in range(20_000)] + ["j7", "j3", "j7"]
    with pytest.raises(dist.DisturbanceError) as info:
        dist.JointImpulse(joints=tuple(names), delta_v=(0.0,) * len(names))
    assert info.value.field == "joints"
    assert info.value.reason == "joints named more than once: ['j3', 'j7']"


def test_orientation_mean_with_an_overflowing_norm_is_not_unit():
    # |[1e300, 0, 0, 0]|^2 overflows a double: rejected as not unit, without a RuntimeWarning
    ori = {"kind": "quaternion", "mean": [[1e300, 0, 0, 0]] * 3, "covariance": [np.eye(3)] * 3}
    with pytest.raises(TubeError, match=r"orientation.mean\[0\] = \[1e\+300, 0.0, 0.0, 0.0\]"):
        strict(small_tube, orientation=ori)


def test_environment_file_keeps_its_load_json():
    from learner.io.environment_file import load_json

    assert math.isnan(load_json(b"[NaN]", "scene.json", max_bytes=10)[0])
    with pytest.raises(EnvironmentFileError, match=r"scene\.json: duplicate key 'a'"):
        load_json(b'{"a": 1, "a": 2}', "scene.json", max_bytes=100)
    with pytest.raises(TubeError, match=r"t\.json: NaN is not a JSON number"):
        load_json(b"[NaN]", "t.json", max_bytes=10, error=TubeError, allow_nan=False)
