"""rmw_zenoh's conventions (pft.ros2.wire): keys, liveliness tokens, QoS strings and attachments
against the examples of rmw_zenoh's design document (typed out here), and live publishers and
subscribers on a loopback Zenoh bus (no mocks)."""

from __future__ import annotations

import threading
import time

import pytest
import zenoh
import zenoh.ext

from pft import bus
from pft.ros2 import messages as m
from pft.ros2 import wire

STRING_HASH = "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"


def test_topic_keys_are_the_design_documents() -> None:
    assert wire.dds_type_name("std_msgs/msg/String") == "std_msgs::msg::dds_::String_"
    chatter = wire.fully_qualified_name("chatter")
    assert chatter == "/chatter"
    assert wire.topic_key(0, chatter, "std_msgs/msg/String") == (
        f"0/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    ns = wire.fully_qualified_name("chatter", "/robot1")
    assert wire.topic_key(0, ns, "std_msgs/msg/String") == (
        f"0/robot1/chatter/std_msgs::msg::dds_::String_/{STRING_HASH}"
    )
    assert wire.fully_qualified_name("/abs/topic", "/robot1") == "/abs/topic"
    assert wire.fully_qualified_name("pft/tube_markers", "robot1") == "/robot1/pft/tube_markers"


def test_liveliness_tokens_are_the_design_documents() -> None:
    assert wire.node_token(2, "aac3178e146ba6f1fc6e6a4085e77f21", 0, "/", "listener") == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/0/NN/%/%/listener"
    )
    talker = wire.entity_token(
        2,
        "8b20917502ee955ac4476e0266340d5c",
        0,
        10,
        "publisher",
        "/",
        "talker",
        "/chatter",
        "std_msgs/msg/String",
        wire.QoS(depth=7),
    )
    assert talker == (
        "@ros2_lv/2/8b20917502ee955ac4476e0266340d5c/0/10/MP/%/%/talker/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,7:,:,:,,"
    )
    listener = wire.entity_token(
        2,
        "aac3178e146ba6f1fc6e6a4085e77f21",
        0,
        10,
        "subscription",
        "/",
        "listener",
        "/chatter",
        "std_msgs/msg/String",
        wire.QoS(depth=10),
    )
    assert listener == (
        "@ros2_lv/2/aac3178e146ba6f1fc6e6a4085e77f21/0/10/MS/%/%/listener/%chatter/"
        f"std_msgs::msg::dds_::String_/{STRING_HASH}/::,10:,:,:,,"
    )
    namespaced = wire.entity_token(
        0,
        "1f",
        0,
        3,
        "publisher",
        "/cell/left",
        "pft_sim",
        "/cell/left/joint_states",
        m.JOINT_STATE,
        wire.DEFAULT_QOS,
    )
    assert namespaced.split("/")[6:10] == ["%", "%cell%left", "pft_sim", "%cell%left%joint_states"]


def test_qos_strings_leave_rmw_zenohs_defaults_out() -> None:
    assert wire.qos_string(wire.QoS(depth=42)) == "::,:,:,:,,"
    assert wire.qos_string(wire.DEFAULT_QOS) == "::,10:,:,:,,"
    assert wire.qos_string(wire.LATCHED_QOS) == ":1:,1:,:,:,,"  # transient local = 1
    assert wire.qos_string(wire.QoS(reliability="best_effort", depth=5)) == "2::,5:,:,:,,"
    assert wire.qos_string(wire.QoS(history="keep_all")) == "::2,10:,:,:,,"
    with pytest.raises(ValueError, match="depth 0 must be an integer >= 1"):
        wire.QoS(depth=0)


def test_the_attachment_is_zenoh_ext_serialisation_of_seq_stamp_and_gid() -> None:
    gid = bytes(range(16))
    att = wire.Attachment(7, 1_700_000_000_123_456_789, gid)
    data = att.to_bytes()
    assert len(data) == 33 == wire.ATTACHMENT_SIZE
    assert data[:8] == (7).to_bytes(8, "little")
    assert data[8:16] == (1_700_000_000_123_456_789).to_bytes(8, "little")
    assert data[16] == 16 and data[17:] == gid
    # the same bytes as zenoh-ext's serializer (which rmw_zenoh uses) makes of the triple
    ref = zenoh.ext.z_serialize(
        (zenoh.ext.Int64(7), zenoh.ext.Int64(1_700_000_000_123_456_789), gid)
    )
    assert ref.to_bytes() == data
    assert wire.Attachment.from_bytes(data) == att
    with pytest.raises(wire.AttachmentError, match="has 32 bytes, expected 33"):
        wire.Attachment.from_bytes(data[:-1])
    with pytest.raises(wire.AttachmentError, match="GID length byte is 15"):
        wire.Attachment.from_bytes(data[:16] + b"\x0f" + data[17:])
    tok = "@ros2_lv/0/1f/0/1/MP/%/%/n/%t/std_msgs::msg::dds_::Bool_/RIHS01_x/::,10:,:,:,,"
    assert wire.gid_of(tok) == wire.gid_of(tok) and len(wire.gid_of(tok)) == 16
    assert wire.gid_of(tok) != wire.gid_of(tok.replace("/1/MP", "/2/MP"))


@pytest.mark.parametrize(
    ("call", "message"),
    [
        (lambda: wire.check_namespace("/a//b"), "empty part"),
        (lambda: wire.check_namespace("/1robot"), "part '1robot' must be letters"),
        (lambda: wire.fully_qualified_name("joint states"), "part 'joint states'"),
        (lambda: wire.fully_qualified_name("a/"), "trailing /"),
        (lambda: wire.fully_qualified_name("~/private"), "part '~'"),
        (lambda: wire.check_domain(233), r"--ros-domain 233: must be an integer in \[0, 232\]"),
        (lambda: wire.dds_type_name("JointState"), "must read <package>/msg/<Name>"),
    ],
)
def test_names_ros2_would_refuse_are_refused(call, message) -> None:
    with pytest.raises(wire.Ros2NameError, match=message):
        call()


@pytest.fixture
def two_sessions():
    port = bus.free_tcp_port()
    a = bus.open_session(bus.loopback(port, mode="peer", listen=True))
    b = bus.open_session(bus.loopback(port, mode="peer"))
    yield a, b
    b.close()
    a.close()


def wait_for(cond, timeout: float = 5.0) -> None:
    deadline = time.monotonic() + timeout
    while not cond():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.02)


def test_publisher_and_subscriber_on_loopback(two_sessions) -> None:
    a, b = two_sessions
    talker = wire.Ros2Node(a, "talker", domain=3, namespace="/cell")
    listener = wire.Ros2Node(b, "listener", domain=3, namespace="/cell")
    got: list = []
    lock = threading.Lock()

    def on_msg(msg, info) -> None:
        with lock:
            got.append((msg.data, info))

    sub = listener.subscriber("flag", m.BOOL, on_msg)
    pub = talker.publisher("flag", m.BOOL)
    assert pub.key == sub.key == f"3/cell/flag/std_msgs::msg::dds_::Bool_/{m.type_hash(m.BOOL)}"
    time.sleep(0.3)
    before = time.time_ns()
    for value in (True, False, True):
        pub.publish(m.gripper_bool(value))
    wait_for(lambda: len(got) == 3)
    assert [v for v, _ in got] == [True, False, True]
    atts = [info.attachment for _, info in got]
    assert [a.sequence_number for a in atts] == [1, 2, 3]
    assert all(a.gid == pub.gid for a in atts)
    assert all(before <= a.source_timestamp <= time.time_ns() for a in atts)
    # tokens of both nodes and both entities are on the bus
    keys = {str(r.ok.key_expr) for r in b.liveliness().get("@ros2_lv/3/**", timeout=2.0) if r.ok}
    assert {talker.token_key, listener.token_key, pub.token_key, sub.token_key} <= keys
    with pytest.raises(m.MessageError, match="publisher of /cell/flag got a std_msgs/msg/String"):
        pub.publish(m._T["std_msgs/msg/String"](data="x"))
    talker.close()
    wait_for(
        lambda: (
            pub.token_key
            not in {
                str(r.ok.key_expr) for r in b.liveliness().get("@ros2_lv/3/**", timeout=1.0) if r.ok
            }
        )
    )
    listener.close()


def test_a_latched_topic_reaches_a_late_subscriber(two_sessions) -> None:
    a, b = two_sessions
    talker = wire.Ros2Node(a, "pft_learner")
    pub = talker.publisher("pft/tube_markers", m.BOOL, wire.LATCHED_QOS)
    pub.publish(m.gripper_bool(False))
    pub.publish(m.gripper_bool(True))  # depth 1: only the last is kept
    time.sleep(0.5)
    got: list = []
    listener = wire.Ros2Node(b, "rviz")
    listener.subscriber(
        "pft/tube_markers", m.BOOL, lambda msg, info: got.append(msg.data), wire.LATCHED_QOS
    )
    wait_for(lambda: got == [True])
    time.sleep(0.3)
    assert got == [True]
    listener.close()
    talker.close()


def test_undecodable_samples_and_failing_callbacks_never_reach_zenohs_thread(
    two_sessions, caplog
) -> None:
    a, b = two_sessions
    node = wire.Ros2Node(b, "listener")
    reasons: list[str] = []
    seen: list = []

    def callback(msg, info) -> None:
        seen.append(msg.data)
        if msg.data:
            raise RuntimeError("boom")

    sub = node.subscriber("flag", m.BOOL, callback, on_reject=reasons.append)
    time.sleep(0.3)
    good = m.encode(m.gripper_bool(True))
    a.put(sub.key, good[:3])  # truncated
    a.put(sub.key, b"\x07\x07\x00\x00\x01")  # no CDR encapsulation
    a.put(sub.key, good, attachment=b"\x01\x02")  # malformed attachment
    a.put(sub.key, m.encode(m.gripper_bool(False)))  # no attachment: accepted
    a.put(sub.key, good)  # decoded; the callback raises
    wait_for(lambda: len(seen) == 2 and sub.rejected == 3)
    assert sub.received == 2 and sub.callback_errors == 1
    assert sub.last_error == "callback failed: RuntimeError: boom"
    assert "std_msgs/msg/Bool: 3 bytes are not a CDR message" in reasons[0]
    assert "Invalid or unsupported CDR encapsulation" in reasons[1]
    assert "attachment has 2 bytes, expected 33" in reasons[2]
    # the first rejection is logged in full, the rest summarised (at most a line a second)
    sub.flush_log(final=True)
    lines = [r.getMessage() for r in caplog.records if r.name == "pft.ros2"]
    assert lines[0].startswith("/flag: std_msgs/msg/Bool: 3 bytes are not a CDR message")
    assert any(line.startswith("2 more rejected on /flag") for line in lines)
    node.close()
