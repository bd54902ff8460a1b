import json
import math
import struct

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from executor.errors import StateError
from executor.state import Command, RobotState, Status
from pft import codec
from pft.errors import PftError


def athlete_like_state(stamp=1.25):
    q = np.arange(43, dtype=float) * 0.01
    q[3:7] = [0.0, 0.0, 0.0, 1.0]
    v = -np.arange(42, dtype=float) * 0.001
    return RobotState(stamp=stamp, q=q, v=v)


def status(**kw):
    base = dict(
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
        gripper_closed=True,
        tick_time_ms=5.5,
    )
    base.update(kw)
    return Status(**base)


def test_state_layout_by_hand():
    state = RobotState(stamp=0.5, q=[1.0, 2.0], v=[3.0])
    data = codec.encode_state(state)
    # header of 24 bytes + 3 doubles
    assert len(data) == 24 + 3 * 8
    assert data[:4] == b"PFTs"
    assert struct.unpack_from("<HHdHHI", data, 4) == (1, 0, 0.5, 2, 1, 0)
    assert struct.unpack_from("<3d", data, 24) == (1.0, 2.0, 3.0)


def test_state_round_trip_and_size_of_athlete():
    state = athlete_like_state()
    data = codec.encode_state(state)
    assert len(data) == 704
    back = codec.decode_state(data, nq=43, nv=42)
    assert back.stamp == 1.25
    np.testing.assert_array_equal(back.q, state.q)
    np.testing.assert_array_equal(back.v, state.v)
    assert not back.q.flags.writeable


def test_command_round_trip_and_layout():
    cmd = Command(
        stamp=3.0,
        q_target=np.linspace(-1, 1, 36),
        v_target=np.full(36, 0.1),
        gripper_closed=True,
        seq=2**40 + 7,
        epoch=0xDEADBEEF,
    )
    data = codec.encode_command(cmd)
    assert len(data) == 608
    assert data[:4] == b"PFTc" and struct.unpack_from("<HH", data, 4) == (2, 36)
    assert struct.unpack_from("<dQIB", data, 8) == (3.0, 2**40 + 7, 0xDEADBEEF, 1)
    back = codec.decode_command(data, n_joints=36)
    assert back.gripper_closed is True and back.stamp == 3.0
    assert (back.seq, back.epoch) == (2**40 + 7, 0xDEADBEEF)
    np.testing.assert_array_equal(back.q_target, cmd.q_target)
    np.testing.assert_array_equal(back.v_target, cmd.v_target)
    open_cmd = Command(stamp=0.0, q_target=[0.0], v_target=[0.0], gripper_closed=False)
    back = codec.decode_command(codec.encode_command(open_cmd))
    assert back.gripper_closed is False and (back.seq, back.epoch) == (0, 0)


def test_version_1_commands_are_decoded_unnumbered():
    q, v = np.linspace(-1, 1, 36), np.full(36, 0.1)
    head = struct.pack("<4sHHdHB5s", b"PFTc", 1, 0, 3.0, 36, 1, bytes(5))
    data = head + q.tobytes() + v.tobytes()
    assert len(data) == 600
    back = codec.decode_command(data, n_joints=36)
    assert (back.stamp, back.gripper_closed, back.seq, back.epoch) == (3.0, True, 0, 0)
    np.testing.assert_array_equal(back.q_target, q)
    np.testing.assert_array_equal(back.v_target, v)
    with pytest.raises(codec.CodecError, match="version: 3, this reader knows 1 and 2"):
        codec.decode_command(data[:4] + struct.pack("<H", 3) + data[6:])


@pytest.mark.parametrize(
    ("mutate", "field", "message"),
    [
        (lambda d: d[:10], "length", "10 bytes, shorter than the header"),
        (lambda d: b"XXXX" + d[4:], "magic", "expected b'PFTs'"),
        (lambda d: d[:4] + struct.pack("<H", 2) + d[6:], "version", "2, this reader knows 1"),
        (lambda d: d[:-8], "length", "696 bytes, expected 704 for nq=43, nv=42"),
        (lambda d: d + b"\0", "length", "705 bytes"),
        (lambda d: d[:8] + struct.pack("<d", math.nan) + d[16:], "stamp", "not finite"),
        (
            lambda d: d[: 24 + 8 * 5] + struct.pack("<d", math.inf) + d[24 + 8 * 6 :],
            "q",
            "NaN or infinite at indices [5]",
        ),
    ],
)
def test_bad_state_payloads(mutate, field, message):
    data = bytearray(codec.encode_state(athlete_like_state()))
    with pytest.raises(
        codec.CodecError, match=message.replace("[", r"\[").replace("]", r"\]")
    ) as info:
        codec.decode_state(bytes(mutate(bytes(data))))
    assert info.value.field == field and info.value.payload == "state"
    assert isinstance(info.value, PftError)


def test_state_sizes_against_the_robot():
    data = codec.encode_state(athlete_like_state())
    with pytest.raises(codec.CodecError, match="has 43 entries, the robot's nq is 7"):
        codec.decode_state(data, nq=7)
    with pytest.raises(codec.CodecError, match="has 42 entries, the robot's nv is 6"):
        codec.decode_state(data, nq=43, nv=6)


def test_state_is_not_a_command():
    data = codec.encode_state(athlete_like_state())
    with pytest.raises(codec.CodecError, match="magic"):
        codec.decode_command(data)


def test_bad_commands():
    cmd = Command(stamp=0.0, q_target=np.zeros(3), v_target=np.zeros(3), gripper_closed=False)
    data = codec.encode_command(cmd)
    with pytest.raises(codec.CodecError, match="has 3 joints, the robot has 36"):
        codec.decode_command(data, n_joints=36)
    bad = data[:28] + b"\x07" + data[29:]
    with pytest.raises(codec.CodecError, match="byte 7, expected 0 or 1"):
        codec.decode_command(bad)
    with pytest.raises(codec.CodecError, match=r"reserved: .*expected zero bytes"):
        codec.decode_command(data[:30] + b"\x01" + data[31:])
    with pytest.raises(codec.CodecError, match="seq 5 with epoch 0: both are 0 or neither"):
        codec.decode_command(data[:16] + struct.pack("<Q", 5) + data[24:])
    with pytest.raises(codec.CodecError, match="length: 30 bytes, shorter than the version-2"):
        codec.decode_command(data[:30])
    with pytest.raises(StateError, match="seq"):
        Command(stamp=0.0, q_target=[0.0], v_target=[0.0], gripper_closed=False, seq=-1)
    with pytest.raises(codec.CodecError, match="v_target: has 2 entries, q_target has 3"):
        codec.encode_command(
            Command(stamp=0.0, q_target=np.zeros(3), v_target=np.zeros(2), gripper_closed=False)
        )
    with pytest.raises(codec.CodecError, match="q_target: NaN or infinite at indices"):
        codec.encode_command(
            Command(stamp=0.0, q_target=[0.0, np.nan], v_target=[0.0, 0.0], gripper_closed=False)
        )


def test_status_round_trip_with_extra():
    s = status()
    data = codec.encode_status(s, {"state_age_ms": 12.5})
    obj = json.loads(data)
    assert obj["schema"] == "pft.status/1" and obj["mode"] == "tracking"
    msg = codec.decode_status(data)
    assert msg.status == s
    assert msg.extra == {"state_age_ms": 12.5}


def test_status_nan_distance_is_null():
    s = status(mahalanobis=math.nan, mode="idle", last_error="late solve")
    data = codec.encode_status(s)
    assert json.loads(data)["mahalanobis"] is None
    back = codec.decode_status(data).status
    assert math.isnan(back.mahalanobis) and back.last_error == "late solve"


@pytest.mark.parametrize(
    ("change", "field", "message"),
    [
        ({"schema": "pft.status/2"}, "schema", "expected 'pft.status/1'"),
        ({"mode": "dancing"}, "mode", "'dancing'; valid: idle"),
        ({"iterations": 1.5}, "iterations", "expected an integer"),
        ({"inside": 1}, "inside", "expected true or false"),
        ({"progress": "half"}, "progress", "expected a number"),
        ({"tube_id": 3}, "tube_id", "expected a string"),
        ({"extra": []}, "extra", "expected an object"),
    ],
)
def test_bad_status(change, field, message):
    obj = json.loads(codec.encode_status(status()))
    obj.update(change)
    with pytest.raises(codec.CodecError, match=message) as info:
        codec.decode_status(json.dumps(obj).encode())
    assert info.value.field == field


def test_status_missing_field_and_garbage():
    obj = json.loads(codec.encode_status(status()))
    del obj["slack"]
    with pytest.raises(codec.CodecError, match="slack: missing"):
        codec.decode_status(json.dumps(obj))
    with pytest.raises(codec.CodecError, match="not valid JSON"):
        codec.decode_status(b"\xff\x00")
    with pytest.raises(codec.CodecError, match="expected an object"):
        codec.decode_status(b"[1, 2]")


@settings(max_examples=200, deadline=None)
@given(st.binary(max_size=800))
def test_decoders_never_fail_other_than_codec_error(data):
    for decode in (codec.decode_state, codec.decode_command, codec.decode_status):
        try:
            decode(data)
        except codec.CodecError:
            pass


@settings(max_examples=50, deadline=None)
@given(
    st.lists(st.floats(allow_nan=False, allow_infinity=False), max_size=50),
    st.floats(allow_nan=False, allow_infinity=False),
)
def test_state_round_trip_property(values, stamp):
    state = RobotState(stamp=stamp, q=values, v=values[::-1])
    back = codec.decode_state(codec.encode_state(state))
    assert back.stamp == stamp
    np.testing.assert_array_equal(back.q, state.q)
    np.testing.assert_array_equal(back.v, state.v)
