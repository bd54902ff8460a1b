"""A request to the learner: an environment with optional via-points (``"via"``)."""

import json
from importlib import resources

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from learner.errors import EnvironmentFileError
from learner.io.environment_file import environment_from_obj
from learner.io.environment_request import read_request, request_from_json, request_from_obj


def _schema():
    text = resources.files("learner.io").joinpath("schemas", "environment.schema.json")
    return Draft202012Validator(json.loads(text.read_text("utf-8")))


def test_a_request_without_via_is_an_environment():
    req = request_from_obj({"box": [1, 2]})
    assert req.via == [] and list(req.environment.positions) == ["box"]


def test_via_points_are_read_with_the_environment(tmp_path):
    obj = {
        "box": [1.0, 2.0],
        "via": [
            {"phase": 0.25, "point": [3, 4]},
            {"phase": 1, "point": [5.5, 6], "tolerance": 0.1},
        ],
    }
    assert _schema().is_valid(obj)
    req = request_from_json(json.dumps(obj).encode())
    assert list(req.environment.positions) == ["box"]
    assert [v.phase for v in req.via] == [0.25, 1.0] and req.via[1].tolerance == 0.1
    np.testing.assert_array_equal(req.via[0].point, [3.0, 4.0])
    (tmp_path / "env.json").write_text(json.dumps(obj))
    assert [v.to_obj() for v in read_request(tmp_path / "env.json").via] == obj["via"]
    # an environment without points (LASA) takes the dimension of the via-points
    req = request_from_obj({"via": [{"phase": 0.5, "point": [1, 2, 3]}]}, allow_empty=True)
    assert req.via[0].point.shape == (3,)


@pytest.mark.parametrize(
    ("via", "message"),
    [
        (3, "key: via: must be a list of"),
        ([5], "key: via[0]: must be an object with 'phase' and 'point'"),
        ([{"phase": 0.5}], "key: via[0]: needs 'phase' and 'point'"),
        ([{"phase": 0.5, "point": [1, 2], "colour": 1}], "unknown ['colour']"),
        ([{"phase": 1.5, "point": [1, 2]}], "key: via[0]: phase must be in [0, 1], got 1.5"),
        ([{"phase": "a", "point": [1, 2]}], "key: via[0]: phase must be a number"),
        ([{"phase": True, "point": [1, 2]}], "key: via[0]: phase must be a number"),
        ([{"phase": 0.5, "point": [1, 2, 3]}], "key: via[0]: point is [1.0, 2.0, 3.0], "
         "expected 2 finite numbers"),
        ([{"phase": 0.5, "point": [[1, 2]]}], "key: via[0]: point must be a list of 2 numbers"),
        ([{"phase": 0.5, "point": [True, 2]}], "key: via[0]: point must be a list of 2 numbers"),
        ([{"phase": 0.5, "point": [1, 2], "tolerance": -1}], "key: via[0]: tolerance must be"),
        ([{"phase": 0.5, "point": [1, 2], "tolerance": "x"}], "key: via[0]: tolerance must be"),
    ],
)  # fmt: skip
def test_a_malformed_via_is_an_error_naming_it(via, message):
    obj = {"box": [1.0, 2.0], "via": via}
    with pytest.raises(EnvironmentFileError) as info:
        request_from_obj(obj, "key")
    assert message in str(info.value)
    if not isinstance(via, list) or not all(isinstance(e, dict) for e in via):
        assert not _schema().is_valid(obj)


def test_via_is_not_a_point_of_an_environment_alone():
    with pytest.raises(EnvironmentFileError, match="'via' is not a point"):
        environment_from_obj({"box": [1, 2], "via": [1, 2]}, "tube")
    with pytest.raises(EnvironmentFileError, match=r"invalid JSON|line 1"):
        request_from_json(b'{"box": [1, 2], "via": [', "key")
