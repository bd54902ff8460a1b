import json

import numpy as np
import pytest

from pft.errors import PftError
from pft.sim.disturbance import (
    SCHEMA,
    ChassisPush,
    DisturbanceError,
    JointImpulse,
    ToolForce,
    decode,
    encode,
    from_dict,
    kind,
    to_dict,
)

PUSHES = [
    JointImpulse(joints=("limb1_hp", "limb1_kp"), delta_v=(0.2, -0.1)),
    ToolForce(force=(0.0, 400.0, -50.5), duration=0.3),
    ChassisPush(linear=(0.05, 0.0, 0.0), angular=(0.0, 0.0, 0.02), duration=0.5),
]


@pytest.mark.parametrize("push", PUSHES, ids=kind)
def test_json_round_trip_is_exact(push):
    assert decode(encode(push)) == push
    assert decode(encode(push).decode("utf-8")) == push
    assert from_dict(to_dict(push)) == push


def test_json_layout_is_the_documented_one():
    obj = json.loads(encode(PUSHES[1]))
    assert obj == {
        "schema": SCHEMA,
        "type": "tool_force",
        "force": [0.0, 400.0, -50.5],
        "duration": 0.3,
    }
    obj = json.loads(encode(PUSHES[0]))
    assert obj["joints"] == ["limb1_hp", "limb1_kp"]
    assert obj["delta_v"] == [0.2, -0.1]


def test_numpy_inputs_are_normalised_to_float_tuples():
    push = ToolForce(force=np.array([1, 2, 3]), duration=np.float64(0.5))
    assert push.force == (1.0, 2.0, 3.0)
    assert isinstance(push.force[0], float)
    assert push == ToolForce(force=(1.0, 2.0, 3.0), duration=0.5)


def test_errors_share_the_system_root():
    with pytest.raises(PftError):
        decode(b"{")


@pytest.mark.parametrize(
    ("payload", "message"),
    [
        (
            b"{",
            "invalid JSON at line 1, column 2 (character 1): Expecting property name enclosed in "
            "double quotes",
        ),
        (b"\xff", "payload is not UTF-8"),
        ("[1, 2]", "expected a JSON object, got list"),
        ('{"type": "tool_force"}', "disturbance field 'schema': expected 'pft.disturbance/1'"),
        (
            '{"schema": "pft.disturbance/1", "type": "kick"}',
            "unknown type 'kick'; expected one of ['chassis_push', 'joint_impulse', 'tool_force']",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, 2, 3]}',
            "tool_force is missing key(s) ['duration']",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, 2, 3], '
            '"duration": 1, "frame": "world"}',
            "tool_force has unknown key(s) ['frame']",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, 2], "duration": 1}',
            "disturbance field 'force': expected 3 numbers, got 2",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, 2, NaN], '
            '"duration": 1}',
            "NaN is not a JSON number",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, true, 3], '
            '"duration": 1}',
            "disturbance field 'force[1]': expected a number, got bool True",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, 2, 3], '
            '"duration": 0}',
            "disturbance field 'duration': expected a positive duration [s], got 0.0",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "tool_force", "force": [1, 2, 1e999], '
            '"duration": 1}',
            "disturbance field 'force[2]': expected a finite number, got inf",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "chassis_push", "linear": "fast", '
            '"angular": [0, 0, 0], "duration": 1}',
            "disturbance field 'linear': expected a list of numbers, got str",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "joint_impulse", "joints": [], "delta_v": []}',
            "disturbance field 'joints': expected at least one joint name, got none",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "joint_impulse", "joints": ["a", "a"], '
            '"delta_v": [1, 2]}',
            "disturbance field 'joints': joints named more than once: ['a']",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "joint_impulse", "joints": ["a", "b"], '
            '"delta_v": [1]}',
            "disturbance field 'delta_v': expected 2 numbers, got 1",
        ),
        (
            '{"schema": "pft.disturbance/1", "type": "joint_impulse", "joints": ["a", 3], '
            '"delta_v": [1, 2]}',
            "disturbance field 'joints[1]': expected a joint name, got 3",
        ),
    ],
)
def test_malformed_json_is_rejected_with_a_clear_message(payload, message):
    with pytest.raises(DisturbanceError) as info:
        decode(payload)
    assert message in str(info.value)


def test_field_is_reported_on_the_exception():
    with pytest.raises(DisturbanceError) as info:
        ToolForce(force=(1.0, 2.0, 3.0), duration=-1.0)
    assert info.value.field == "duration"
    assert "got -1.0" in info.value.reason
