import json

import numpy as np
import pytest
from jsonschema import Draft202012Validator
from jsonschema.exceptions import best_match

from learner.covariance import regularize_covariances
from learner.demonstration import Environment
from learner.errors import TubeError
from learner.io.tube_file import (
    SCHEMA,
    read_tube,
    tube_from_json,
    tube_from_obj,
    tube_schema,
    tube_to_json,
    tube_to_obj,
    write_tube,
)
from learner.tube import Tube, utc_now_iso

CREATED = "2025-01-31T12:00:00.000Z"


def make_tube(**change):
    """A 4-step 2-D tube one can check by hand: grab the box at step 1, drop it at step 2."""
    fields = {
        "label": "box_to_bin",
        "dt": 0.5,
        "frame": "world",
        "mean": np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [2.0, 1.0]]),
        "covariance": np.array([np.eye(2) * s for s in (0.1, 0.2, 0.3, 0.4)]),
        "contact": np.array([0, 1, 0, 0], dtype=np.int8),
        "key_steps": [0, 1, 2, 3],
        "variables": [
            {
                "kind": "relobj",
                "quantity": "position",
                "key": 1,
                "ref_key": None,
                "object": "box",
                "mean": [0.0, 0.0],
                "covariance": [[1e-4, 0.0], [0.0, 1e-4]],
            },
            {
                "kind": "relmot",
                "quantity": "position",
                "key": 2,
                "ref_key": 1,
                "object": None,
                "mean": np.array([0.0, 1.0]),
                "covariance": np.zeros((2, 2)),
            },
        ],
        "environment": Environment(
            positions={"box": np.array([1.0, 0.0]), "bin": np.array([1.0, 1.0])},
            orientations={"box": np.array(0.25)},
        ),
        "n_demonstrations": 5,
        "created": CREATED,
    }
    fields.update(change)
    return Tube(**fields)


def doc(**change):
    """The JSON value of make_tube(), with top-level members changed (None deletes)."""
    obj = json.loads(tube_to_json(make_tube()))
    for k, v in change.items():
        if v is None:
            del obj[k]
        else:
            obj[k] = v
    return obj


def reject(obj_or_text, fragment, source="pft/athlete/tube"):
    data = obj_or_text if isinstance(obj_or_text, str | bytes) else json.dumps(obj_or_text)
    with pytest.raises(TubeError) as info:
        tube_from_json(data, source)
    message = str(info.value)
    assert message.startswith(f"{source}: "), message
    assert fragment in message, message
    return message


# --------------------------------------------------------------------------------------------
# the dataclass


def test_properties_and_copies():
    mean = np.array([[0.0, 0.0], [1.0, 2.0]])
    tube = make_tube(
        mean=mean,
        covariance=np.array([np.eye(2), np.eye(2)]),
        contact=[0, 0],
        key_steps=[0, 1],
        variables=[],
    )
    assert tube.n_steps == 2
    assert tube.dim == 2
    assert tube.duration == 0.5
    assert tube.contact.dtype == np.int8
    mean[1, 1] = 99.0  # the tube holds its own copy
    assert tube.mean[1, 1] == 2.0
    with pytest.raises(ValueError, match="read-only"):
        tube.mean[0, 0] = 1.0


def test_variables_are_plain_json():
    tube = make_tube()
    assert tube.variables[1]["mean"] == [0.0, 1.0]
    assert type(tube.variables[1]["mean"][0]) is float
    assert tube.variables[1]["covariance"] == [[0.0, 0.0], [0.0, 0.0]]


def test_id_is_stable_content_hash_ignoring_created():
    a = make_tube()
    b = make_tube(created="2030-06-01T00:00:00Z")
    assert len(a.id()) == 12 and int(a.id(), 16) >= 0
    assert a.id() == b.id()
    assert a != b  # equality compares the whole JSON, including created
    assert a == make_tube()
    assert hash(a) == hash(make_tube())
    assert make_tube(label="other").id() != a.id()
    cov = make_tube().covariance.copy()
    cov[3, 0, 0] = np.nextafter(0.4, 1.0)
    assert make_tube(covariance=cov).id() != a.id()


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"label": ""}, "label must be a non-empty string"),
        ({"frame": 3}, "frame must be a non-empty string"),
        ({"dt": 0.0}, "dt must be finite and > 0"),
        ({"dt": float("nan")}, "dt must be finite"),
        ({"dt": True}, "dt must be a number"),
        ({"n_demonstrations": 0}, "n_demonstrations must be an integer >= 1"),
        ({"created": "yesterday"}, "created must be ISO 8601 UTC"),
        ({"created": "2025-02-30T00:00:00Z"}, "not a valid date"),
        ({"mean": np.zeros((4, 4))}, "mean has shape (4, 4), expected (N, d)"),
        ({"mean": np.zeros((1, 2))}, "N >= 2"),
        ({"covariance": np.zeros((4, 3, 3))}, "covariance has shape (4, 3, 3), expected (4, 2, 2)"),
        ({"contact": [0, 1, 0]}, "contact has shape (3,), expected (4,)"),
        ({"contact": [0, 1, 2, 0]}, "contact[2] is 2, expected 0 or 1"),
        ({"key_steps": [1, 2, 3]}, "must start at 0 and end at the last step 3"),
        ({"key_steps": [0, 2]}, "must start at 0 and end at the last step 3"),
        ({"key_steps": [0, 2, 2, 3]}, "key_steps[2] = 2 does not come after key_steps[1] = 2"),
        ({"key_steps": [0, 1.5, 3]}, "key_steps[1] is 1.5, expected an integer"),
        ({"environment": {"box": [1, 2]}}, "environment must be an Environment"),
        (
            {"environment": Environment(positions={"box": np.zeros(3)})},
            "environment is 3-D but the tube is 2-D",
        ),
        (
            {"environment": Environment(positions={"effector": np.zeros(2)})},
            "environment: entry 'effector'",
        ),
    ],
)
def test_constructor_rejects(change, fragment):
    with pytest.raises(TubeError) as info:
        make_tube(**change)
    assert fragment in str(info.value)


def test_non_positive_definite_covariance_names_the_step():
    cov = make_tube().covariance.copy()
    cov[2] = [[1.0, 2.0], [2.0, 1.0]]  # eigenvalues -1 and 3
    with pytest.raises(TubeError) as info:
        make_tube(covariance=cov)
    assert str(info.value) == "covariance[2] is not positive definite (eigenvalues [-1.,  3.])"


def test_singular_covariance_is_not_positive_definite():
    cov = make_tube().covariance.copy()
    cov[3] = 0.0
    with pytest.raises(TubeError, match=r"covariance\[3\] is not positive definite"):
        make_tube(covariance=cov)


def test_non_symmetric_covariance_names_the_step():
    cov = make_tube().covariance.copy()
    cov[1, 0, 1] = 1e-3
    with pytest.raises(TubeError, match=r"covariance\[1\] is not symmetric: max \|C - C\^T\| = "):
        make_tube(covariance=cov)
    cov[1, 0, 1] = 0.2 * 1e-10  # within the relative tolerance 1e-9 of max |C| = 0.2
    make_tube(covariance=cov)


@pytest.mark.parametrize(
    ("index", "change", "fragment"),
    [
        (0, {"kind": "near"}, "variables[0].kind is 'near'"),
        (0, {"quantity": "speed"}, "variables[0].quantity is 'speed'"),
        (0, {"key": 4}, "variables[0].key is 4, expected a key-time index in [0, 3]"),
        (0, {"object": "lid"}, "variables[0].object is 'lid', expected a point of the environment"),
        (0, {"ref_key": 0}, "variables[0].ref_key is 0, expected null for a relobj variable"),
        (1, {"ref_key": 2}, "variables[1].ref_key is 2, expected a key-time index in [0, 3] other"),
        (1, {"object": "box"}, "variables[1].object is 'box', expected null for a relmot"),
        (1, {"mean": [0.0, 1.0, 2.0]}, "variables[1].mean has shape (3,), expected (2,)"),
        (1, {"covariance": [[1.0]]}, "variables[1].covariance has shape (1, 1), expected (2, 2)"),
        (1, {"covariance": [[1.0, 0.5], [0.0, 1.0]]}, "variables[1].covariance is not symmetric"),
        (1, {"covariance": [[-1.0, 0.0], [0.0, 1.0]]}, "not positive semi-definite"),
        (1, {"mean": [0.0, float("nan")]}, "variables[1] holds non-finite values"),
        (1, {"extra": 1}, "unknown ['extra']"),
    ],
)
def test_variable_checks(index, change, fragment):
    variables = make_tube().variables
    variables[index].update(change)
    with pytest.raises(TubeError) as info:
        make_tube(variables=variables)
    assert fragment in str(info.value)


def test_orientation_yaw_and_quaternion_round_trip():
    yaw = {"kind": "yaw", "mean": [[0.0], [0.1], [0.2], [0.3]], "covariance": [[[0.01]]] * 4}
    tube = make_tube(orientation=yaw)
    assert tube_from_json(tube_to_json(tube)).orientation == yaw
    q = np.array([[1.0, 0, 0, 0], [0, 1, 0, 0], [0.6, 0.8, 0, 0], [0, 0, 0, 1]])
    quat = {"kind": "quaternion", "mean": q, "covariance": np.array([np.eye(3) * 0.01] * 4)}
    tube = make_tube(orientation=quat)
    back = tube_from_json(tube_to_json(tube))
    assert back.orientation is not None
    assert back.orientation["mean"] == q.tolist()
    assert back == tube


@pytest.mark.parametrize(
    ("orientation", "fragment"),
    [
        ({"kind": "roll", "mean": [], "covariance": []}, "orientation.kind is 'roll'"),
        ({"kind": "yaw", "mean": [[0.0]] * 3, "covariance": [[[1.0]]] * 4}, "expected (4, 1)"),
        ({"kind": "yaw", "mean": [[0.0]] * 4, "covariance": [[[1.0]]] * 3}, "expected (4, 1, 1)"),
        ({"kind": "yaw", "mean": [[0.0]] * 4, "covariance": [[[0.0]]] * 4}, "orientation.cova"),
        (
            {
                "kind": "quaternion",
                "mean": [[1.0, 0, 0, 0]] * 3 + [[1.0, 1, 0, 0]],
                "covariance": [np.eye(3).tolist()] * 4,
            },
            "orientation.mean[3] = [1.0, 1.0, 0.0, 0.0] is not a unit quaternion",
        ),
        ({"kind": "yaw", "mean": [[0.0]] * 4}, "exactly the keys"),
    ],
)
def test_orientation_checks(orientation, fragment):
    with pytest.raises(TubeError) as info:
        make_tube(orientation=orientation)
    assert fragment in str(info.value)


# --------------------------------------------------------------------------------------------
# JSON and files


def test_round_trip_is_exact():
    rng = np.random.default_rng(3)
    n, d = 50, 3
    a = rng.normal(size=(n, d, d))
    tube = Tube(
        label="pick",
        dt=0.01,
        frame="world",
        mean=rng.normal(size=(n, d)) * 1e3,
        covariance=a @ a.transpose(0, 2, 1) + 1e-6 * np.eye(d),
        contact=(np.arange(n) >= 20).astype(np.int8),
        key_steps=[0, 20, n - 1],
        variables=[],
        environment=Environment(positions={"x": np.array([5.0, 5.0, 0.1])}),
        n_demonstrations=7,
        created=utc_now_iso(),
    )
    data = tube_to_json(tube)
    back = tube_from_json(data)
    assert back == tube
    assert back.id() == tube.id()
    assert np.array_equal(back.mean, tube.mean)
    assert np.array_equal(back.covariance, tube.covariance)
    assert back.created == tube.created
    assert tube_to_json(back) == data


def test_json_layout_by_hand():
    text = tube_to_json(make_tube()).decode()
    lines = text.splitlines()
    assert lines[:9] == [
        "{",
        '  "schema": "pft.tube/1",',
        '  "label": "box_to_bin",',
        '  "dt": 0.5,',
        '  "dimension": 2,',
        '  "frame": "world",',
        '  "n_demonstrations": 5,',
        f'  "created": "{CREATED}",',
        '  "key_steps": [0, 1, 2, 3],',
    ]
    assert '  "contact": [0, 1, 0, 0],' in lines
    start = lines.index('  "mean": [')
    assert lines[start + 1 : start + 6] == [
        "    [0.0, 0.0],",
        "    [1.0, 0.0],",
        "    [1.0, 1.0],",
        "    [2.0, 1.0]",
        "  ],",
    ]
    start = lines.index('  "covariance": [')
    assert lines[start + 1] == "    [[0.1, 0.0], [0.0, 0.1]],"
    assert lines[-3:] == ["    [[0.4, 0.0], [0.0, 0.4]]", "  ]", "}"]
    assert (
        '"environment": {"bin": [1.0, 1.0], "box": {"position": [1.0, 0.0], "yaw": 0.25}}' in text
    )
    assert text.endswith("}\n")


def test_file_round_trip(tmp_path):
    tube = make_tube()
    path = tmp_path / "out" / "tube.json"
    write_tube(path, tube)
    assert read_tube(path) == tube


def test_read_tube_errors(tmp_path):
    with pytest.raises(TubeError, match="cannot read the file"):
        read_tube(tmp_path / "none.json")
    path = tmp_path / "t.json"
    path.write_bytes(tube_to_json(make_tube()))
    with pytest.raises(TubeError, match=r"bytes is more than the limit of 100 bytes"):
        read_tube(path, max_bytes=100)
    path.write_text('{"schema": "pft.tube/0"}')
    with pytest.raises(TubeError) as info:
        read_tube(path)
    assert str(info.value).startswith(f"{path}: unknown tube schema 'pft.tube/0'")


def test_output_validates_against_the_plain_schema_validator():
    schema = tube_schema()
    Draft202012Validator.check_schema(schema)
    for tube in (
        make_tube(),
        make_tube(orientation={"kind": "yaw", "mean": [[0.0]] * 4, "covariance": [[[1.0]]] * 4}),
    ):
        Draft202012Validator(schema).validate(json.loads(tube_to_json(tube)))


def test_schema_rejects_missing_field():
    reject(doc(label=None), "$: 'label' is a required property")


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        ({"dt": "fast"}, "$.dt: 'fast' is not of type 'number'"),
        ({"dt": 0}, "$.dt: 0 is less than or equal to the minimum of 0"),
        ({"dimension": 4}, "$.dimension: 4 is not one of [2, 3]"),
        ({"colour": "red"}, "Additional properties are not allowed ('colour' was unexpected)"),
        ({"contact": [0, 1, 2, 0]}, "$.contact[2]: 2 is not one of [0, 1]"),
        ({"contact": [0, True, 0, 0]}, "$.contact[1]: True is not one of [0, 1]"),
        ({"created": "2025-01-31 12:00"}, "$.created: '2025-01-31 12:00' does not match"),
        ({"n_demonstrations": 2.5}, "$.n_demonstrations: 2.5 is not of type 'integer'"),
        ({"mean": [[0, 0], [1, "a"], [1, 1], [2, 1]]}, "$.mean[1][1]: 'a' is not of type"),
        ({"mean": [[0, 0], [1, True], [1, 1], [2, 1]]}, "$.mean[1][1]: True is not of type"),
        ({"mean": [[0, 0]]}, "$.mean: [[0, 0]] is too short"),
        ({"environment": {"effector": [1, 2]}}, "$.environment"),
    ],
)
def test_schema_rejections_name_the_json_path(change, fragment):
    reject(doc(**change), fragment)


def test_schema_rejects_bad_variable():
    obj = doc()
    obj["variables"][0]["kind"] = "near"
    reject(obj, "$.variables[0].kind: 'near' is not one of ['abs', 'relobj', 'relmot']")


def test_non_spd_covariance_caught_with_step_index():
    obj = doc()
    obj["covariance"][2] = [[1.0, 2.0], [2.0, 1.0]]
    message = reject(obj, "covariance[2] is not positive definite (eigenvalues [-1.,  3.])")
    assert message == (
        "pft/athlete/tube: covariance[2] is not positive definite (eigenvalues [-1.,  3.])"
    )


def test_non_symmetric_covariance_caught_with_step_index():
    obj = doc()
    obj["covariance"][3] = [[0.4, 0.1], [0.0, 0.4]]
    reject(obj, "covariance[3] is not symmetric")


def test_nan_caught_with_step_index():
    text = tube_to_json(make_tube()).decode()
    reject(
        text.replace("    [1.0, 1.0],\n", "    [1.0, NaN],\n"), "mean[2] holds non-finite values"
    )
    reject(
        text.replace("[[0.2, 0.0], [0.0, 0.2]]", "[[0.2, 0.0], [0.0, Infinity]]"),
        "covariance[1] holds non-finite values",
    )


@pytest.mark.parametrize(
    ("change", "fragment"),
    [
        (
            {"mean": [[0, 0], [1, 0, 5], [1, 1], [2, 1]]},
            "mean[1] has 3 values, expected dimension 2",
        ),
        ({"dimension": 3}, "mean[0] has 2 values, expected dimension 3"),
        ({"covariance": [np.eye(2).tolist()] * 3}, "covariance has 3 steps but mean has 4"),
        ({"covariance": [np.eye(2).tolist()] * 3 + [np.eye(3).tolist()]}, "covariance[3] has rows"),
        ({"contact": [0, 0, 0]}, "contact has 3 steps but mean has 4"),
        ({"key_steps": [0, 3, 2, 3]}, "key_steps[2] = 2 does not come after"),
        ({"key_steps": [0, 1, 2, 4]}, "must start at 0 and end at the last step 3"),
        ({"environment": {"box": [1, 2, 3]}}, "environment is 3-D but the tube is 2-D"),
        ({"environment": {"box": [1, 2], "bin": [1, 2, 3]}}, "environment: entry 'bin'"),
    ],
)
def test_shape_and_consistency_errors(change, fragment):
    reject(doc(**change), fragment)


def test_unknown_schema_version():
    reject(doc(schema="pft.tube/2"), "unknown tube schema 'pft.tube/2'; this reader understands")
    reject(doc(schema=None), "not a pft tube: no 'schema' member")


def test_truncated_json():
    data = tube_to_json(make_tube())
    message = reject(data[: len(data) // 2], "invalid JSON at line ")
    assert "column" in message


def test_deeply_nested_json():
    reject("[" * 200_000 + "]" * 200_000, "JSON nested too deeply")
    deep = '{"schema": "pft.tube/1", "label": ' + "[" * 200_000 + "]" * 200_000 + "}"
    reject(deep, "JSON nested too deeply")


def test_other_payload_errors():
    reject(b"\xff\xfe", "not UTF-8")
    reject("[1, 2]", "a tube must be a JSON object, got list")
    reject('{"schema": "pft.tube/1", "schema": "pft.tube/1"}', "duplicate key 'schema'")
    with pytest.raises(TubeError, match="more than the limit of 100 bytes"):
        tube_from_json(tube_to_json(make_tube()), max_bytes=100)


def test_fast_validator_agrees_with_the_standard_one():
    from learner.io.tube_file import _validator

    standard = Draft202012Validator(tube_schema())
    fast = _validator()
    cases = [doc()]
    for change in (
        {"mean": [[0, 0], [1, 0.5], [1, 1e308], [2, -1]]},
        {"mean": [[0, 0], [1, "x"], [1, 1], [2, 1]]},
        {"mean": [[0, 0], [1, None], [1, 1], [2, 1]]},
        {"mean": [[0, 0], [1, 0, 0, 0], [1, 1], [2, 1]]},
        {"mean": [[0, 0], [1], [1, 1], [2, 1]]},
        {"mean": [[0, 0], {"x": 1}, [1, 1], [2, 1]]},
        {"covariance": [[[1, 0], [0, 1]]] * 3 + [[[1, 0], [0, False]]]},
        {"covariance": [[[1, 0], [0, 1]]] * 3 + [[[1, 0]]]},
        {"contact": [0, 1, 1.0, 0]},
        {"contact": [0, 1, False, 0]},
        {"key_steps": [0, 1, 2.0, 3]},
        {"key_steps": [0, 1, -2, 3]},
    ):
        cases.append(doc(**change))
    for obj in cases:
        assert fast.is_valid(obj) == standard.is_valid(obj), obj
        a, b = best_match(fast.iter_errors(obj)), best_match(standard.iter_errors(obj))
        assert (a is None) == (b is None)
        if a is not None and b is not None:
            assert (a.json_path, a.message) == (b.json_path, b.message)


def test_tube_from_obj_and_to_obj_agree():
    tube = make_tube()
    obj = tube_to_obj(tube)
    assert obj["schema"] == SCHEMA
    assert tube_from_obj(obj) == tube


# --------------------------------------------------------------------------------------------
# regularize_covariances


def test_regularize_by_hand():
    cov = np.array([[1.0, 2.0], [0.0, 1.0]])  # symmetrised: [[1, 1], [1, 1]], eigenvalues 0, 2
    out = regularize_covariances(cov, floor=0.5)
    assert np.allclose(out, [[1.25, 0.75], [0.75, 1.25]], rtol=0, atol=1e-15)
    assert np.array_equal(out, out.T)
    assert cov.tolist() == [[1.0, 2.0], [0.0, 1.0]]  # input untouched


def test_regularize_batch_keeps_good_matrices_exactly():
    good = np.array([[2.0, 0.3], [0.3, 1.0]])
    cov = np.array([good, np.zeros((2, 2)), np.diag([4.0, 1e-12])])
    out = regularize_covariances(cov, floor=1e-3)
    assert out.shape == (3, 2, 2)
    assert np.array_equal(out[0], good)
    assert np.allclose(out[1], np.eye(2) * 1e-3, rtol=0, atol=1e-18)
    assert np.allclose(out[2], np.diag([4.0, 1e-3]), rtol=0, atol=1e-15)
    make_tube(
        mean=np.zeros((3, 2)), covariance=out, contact=[0, 0, 0], key_steps=[0, 2], variables=[]
    )


@pytest.mark.parametrize(
    ("cov", "floor", "fragment"),
    [
        (np.eye(2), 0.0, "floor must be a finite number > 0"),
        (np.eye(2), float("nan"), "floor must be"),
        (np.zeros((2, 3)), 1.0, "cov has shape (2, 3)"),
        (np.full((2, 2), np.inf), 1.0, "non-finite"),
    ],
)
def test_regularize_rejects(cov, floor, fragment):
    with pytest.raises(TubeError) as info:
        regularize_covariances(cov, floor)
    assert fragment in str(info.value)
