import json
from importlib import resources

import numpy as np
import pytest
from jsonschema import Draft202012Validator

from learner.demonstration import Environment
from learner.errors import EnvironmentFileError
from learner.io.environment_file import (
    environment_from_json,
    environment_from_obj,
    environment_to_json,
    environment_to_obj,
    read_environment,
    write_environment,
)


def test_design_example():
    env = environment_from_json('{"box": [2.0, 3.5], "bin": [7.1, 1.2], "x": [5, 5]}')
    assert env.dim == 2
    assert list(env.positions) == ["box", "bin", "x"]
    assert env.positions["x"].dtype == np.float64
    assert env.positions["x"].tolist() == [5.0, 5.0]
    assert env.orientations == {}


def test_entry_forms_and_quaternion_normalisation():
    env = environment_from_obj(
        {
            "box": {"position": [1, 2, 3], "yaw": 0.3},
            "lid": {"position": [0, 0, 1], "quaternion": [0, 0, 0, 2]},
            "cup": {"position": [4, 5, 6]},
            "x": [5, 5, 0],
        }
    )
    assert env.dim == 3
    assert env.orientations["box"].shape == ()
    assert float(env.orientations["box"]) == 0.3
    assert env.orientations["lid"].tolist() == [0.0, 0.0, 0.0, 1.0]
    assert set(env.orientations) == {"box", "lid"}
    assert env.positions["cup"].tolist() == [4.0, 5.0, 6.0]


def test_to_obj_by_hand_and_sorted():
    env = Environment(
        positions={"z": np.array([1.0, 2.0]), "a": np.array([3.0, 4.0])},
        orientations={"a": np.array(0.5)},
    )
    assert environment_to_obj(env) == {"a": {"position": [3.0, 4.0], "yaw": 0.5}, "z": [1.0, 2.0]}
    assert (
        environment_to_json(env) == b'{"a": {"position": [3.0, 4.0], "yaw": 0.5}, "z": [1.0, 2.0]}'
    )


def test_json_round_trip_is_exact():
    rng = np.random.default_rng(1)
    q = rng.normal(size=4)
    env = Environment(
        positions={
            n: rng.normal(size=3) * 10.0 ** rng.integers(-300, 300) for n in ("a", "b", "c")
        },
        orientations={"a": np.array(rng.normal()), "b": q / np.linalg.norm(q)},
    )
    back = environment_from_json(environment_to_json(env))
    assert set(back.positions) == set(env.positions)
    for k in env.positions:
        assert np.array_equal(back.positions[k], env.positions[k])
    for k in env.orientations:
        assert np.array_equal(back.orientations[k], env.orientations[k])


def test_file_round_trip(tmp_path):
    env = environment_from_obj({"box": [1.5, 2.5]})
    path = tmp_path / "scenes" / "env.json"
    write_environment(path, env)
    assert read_environment(path).positions["box"].tolist() == [1.5, 2.5]


def test_empty_only_when_allowed():
    with pytest.raises(EnvironmentFileError, match="<environment>: the environment has no points"):
        environment_from_obj({})
    assert environment_from_obj({}, allow_empty=True).positions == {}
    assert environment_to_obj(Environment(positions={})) == {}


REJECTED = [
    ("not an object", [[1, 2]], "must be a JSON object of points, got an array"),
    ("a string", "box", "got a string"),
    ("empty", {}, "has no points"),
    ("effector entry", {"effector": [1, 2]}, "entry 'effector': the robot's point"),
    ("bad name", {"my box": [1, 2]}, "invalid point name 'my box'"),
    ("too short", {"box": [1]}, "entry 'box': position has 1 values, expected 2 or 3"),
    ("too long", {"box": [1, 2, 3, 4]}, "entry 'box': position has 4 values"),
    ("mixed dimensions", {"a": [1, 2], "b": [1, 2, 3]}, "entry 'b': position is 3-D but entry 'a'"),
    ("string number", {"box": ["1", 2]}, "entry 'box': position[0] is a string '1', expected a"),
    ("boolean", {"box": [1, True]}, "entry 'box': position[1] is a boolean True"),
    ("null entry", {"box": None}, "entry 'box': expected [x, y], [x, y, z] or an object"),
    ("number entry", {"box": 3}, "entry 'box': expected"),
    ("NaN", {"box": [float("nan"), 1]}, "entry 'box': position[0] is nan, expected a finite"),
    ("infinity", {"box": [1, float("inf")]}, "position[1] is inf"),
    ("huge integer", {"box": [10**400, 1]}, "position[0] is 1000"),
    ("unknown key", {"box": {"position": [1, 2], "color": "red"}}, "unknown key(s) ['color']"),
    (
        "misspelt key",
        {"box": {"positon": [1, 2]}},
        "entry 'box': unknown key(s) ['positon'] (did you mean 'position' for 'positon'?)",
    ),
    (
        "another tool's key",
        {"box": {"position": [1, 2, 3], "orientation": [1, 0, 0, 0]}},
        "unknown key(s) ['orientation'] (did you mean 'quaternion' for 'orientation'?)",
    ),
    ("missing position", {"box": {"yaw": 1.0}}, "entry 'box': missing 'position'"),
    ("position not an array", {"box": {"position": 3}}, "position must be an array"),
    (
        "yaw and quaternion",
        {"box": {"position": [1, 2], "yaw": 0, "quaternion": [1, 0, 0, 0]}},
        "both 'yaw' and 'quaternion'",
    ),
    ("yaw boolean", {"box": {"position": [1, 2], "yaw": False}}, "yaw is a boolean False"),
    ("yaw NaN", {"box": {"position": [1, 2], "yaw": float("nan")}}, "yaw is a number nan"),
    (
        "zero quaternion",
        {"box": {"position": [1, 2, 3], "quaternion": [0, 0, 0, 0]}},
        "too close to zero",
    ),
    (
        "short quaternion",
        {"box": {"position": [1, 2, 3], "quaternion": [1, 0, 0]}},
        "quaternion has 3 values, expected 4",
    ),
]


@pytest.mark.parametrize(
    ("obj", "fragment"), [c[1:] for c in REJECTED], ids=[c[0] for c in REJECTED]
)
def test_rejections_name_source_and_entry(obj, fragment):
    with pytest.raises(EnvironmentFileError) as info:
        environment_from_obj(obj, source="scene.json")
    message = str(info.value)
    assert message.startswith("scene.json: ")
    assert fragment in message


@pytest.mark.parametrize(
    ("text", "fragment"),
    [
        ('{"box": [1, 2]', "invalid JSON at line 1, column 15"),
        ('{"box": [1,\n 2,]}', "invalid JSON at line 2, column 4"),
        ('{"box": [NaN, 1]}', "position[0] is nan"),
        ('{"box": [1, 2], "box": [3, 4]}', "duplicate key 'box'"),
        ("[" * 100_000 + "]" * 100_000, "nested too deeply"),
        ('{"box": [1' + "0" * 5000 + ", 2]}", "invalid JSON"),
    ],
    ids=["truncated", "trailing comma", "NaN literal", "duplicate key", "deep", "huge int"],
)
def test_json_errors(text, fragment):
    with pytest.raises(EnvironmentFileError) as info:
        environment_from_json(text, source="pft/athlete/environment")
    assert str(info.value).startswith("pft/athlete/environment: ")
    assert fragment in str(info.value)


def test_size_cap_and_encoding():
    with pytest.raises(EnvironmentFileError, match="20 bytes is more than the limit of 10"):
        environment_from_json(b'{"box": [1.0, 2.0]} ', max_bytes=10)
    with pytest.raises(EnvironmentFileError, match="not UTF-8"):
        environment_from_json(b'{"b\xffx": [1, 2]}')
    assert environment_from_json('\ufeff{"box": [1, 2]}'.encode()).positions["box"].tolist() == [
        1,
        2,
    ]


def test_read_environment_errors(tmp_path):
    with pytest.raises(EnvironmentFileError, match="cannot read the file"):
        read_environment(tmp_path / "none.json")
    path = tmp_path / "e.json"
    path.write_text('{"effector": [1, 2]}')
    with pytest.raises(EnvironmentFileError) as info:
        read_environment(path)
    assert str(info.value).startswith(f"{path}: entry 'effector'")


def test_to_obj_rejects_what_would_not_read_back():
    with pytest.raises(EnvironmentFileError, match="position has 4 values"):
        environment_to_obj(Environment(positions={"a": np.zeros(4)}))
    with pytest.raises(EnvironmentFileError, match="is nan"):
        environment_to_obj(Environment(positions={"a": np.array([np.nan, 1.0])}))
    with pytest.raises(EnvironmentFileError, match="orientations without positions"):
        environment_to_obj(
            Environment(positions={"a": np.zeros(2)}, orientations={"b": np.array(0.0)})
        )
    with pytest.raises(EnvironmentFileError, match="orientation has shape"):
        environment_to_obj(
            Environment(positions={"a": np.zeros(2)}, orientations={"a": np.zeros(3)})
        )


def load_schema(name):
    return json.loads(resources.files("learner.io").joinpath("schemas", name).read_text("utf-8"))


def test_schema_file_agrees_with_reader():
    schema = load_schema("environment.schema.json")
    Draft202012Validator.check_schema(schema)
    validator = Draft202012Validator(schema)
    good = [
        {"box": [2.0, 3.5], "bin": [7.1, 1.2], "x": [5, 5]},
        {"box": {"position": [1, 2], "yaw": 0.3}},
        {"lid": {"position": [0, 0, 1], "quaternion": [1, 0, 0, 0]}},
    ]
    for obj in good:
        assert validator.is_valid(obj)
        environment_from_obj(obj)
    assert validator.is_valid({})  # a motion without objects
    assert environment_from_obj({}, allow_empty=True).positions == {}
    bad = [
        {"effector": [1, 2]},
        {"my box": [1, 2]},
        {"box": [1]},
        {"box": [1, True]},
        {"box": {"position": [1, 2], "yaw": 0, "quaternion": [1, 0, 0, 0]}},
        {"box": {"position": [1, 2], "color": 1}},
        {"box": {"yaw": 1}},
    ]
    for obj in bad:
        assert not validator.is_valid(obj), obj
        with pytest.raises(EnvironmentFileError):
            environment_from_obj(obj)


def test_schema_defs_match_the_tube_schema():
    env_schema = load_schema("environment.schema.json")
    tube_schema = load_schema("tube.schema.json")
    for name in ("entry", "position"):
        assert env_schema["$defs"][name] == tube_schema["$defs"][name]
    tube_env = tube_schema["$defs"]["environment"]
    assert env_schema["additionalProperties"] == tube_env["additionalProperties"]
    assert env_schema["propertyNames"]["pattern"] == tube_env["propertyNames"]["pattern"]
    # a tube's environment is an environment alone: "via" (a request's via-points) is no point
    assert env_schema["propertyNames"]["not"] == {"const": "effector"}
    assert tube_env["propertyNames"]["not"] == {"enum": ["effector", "via"]}
    assert set(env_schema["properties"]) == {"via"}
