import argparse
import json
import math
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from pft import bus
from pft.errors import PftError


def test_keys_of_a_robot():
    k = bus.Keys("athlete")
    assert k.tube == "pft/athlete/tube"
    assert k.environment == "pft/athlete/environment"
    assert k.state == "pft/athlete/state"
    assert k.command == "pft/athlete/command"
    assert k.status == "pft/athlete/status"
    assert k.disturb == "pft/athlete/disturb"
    assert k.sim == "pft/athlete/sim"
    assert k.alive("executor") == "pft/alive/athlete/executor"
    assert k.alive_all == "pft/alive/athlete/*"


@pytest.mark.parametrize("name", ["", "a/b", "ath*", "x y", "$"])
def test_bad_robot_names_are_rejected(name):
    with pytest.raises(bus.InvalidName, match="invalid robot name"):
        bus.Keys(name)


def test_bad_role_lists_the_choices():
    with pytest.raises(bus.InvalidName) as info:
        bus.Keys("athlete").alive("pilot")
    assert info.value.choices == list(bus.ROLES)
    assert "executor" in str(info.value)
    assert isinstance(info.value, PftError)


def test_payload_caps():
    bus.check_payload_size("state", bus.PAYLOAD_CAPS["state"])
    with pytest.raises(bus.PayloadTooLarge) as info:
        bus.check_payload_size("state", bus.PAYLOAD_CAPS["state"] + 1)
    assert info.value.size == 65537 and info.value.cap == 65536
    assert "state payload of 65537 bytes exceeds the cap of 65536 bytes" in str(info.value)
    with pytest.raises(bus.InvalidName):
        bus.check_payload_size("video", 1)


@pytest.mark.parametrize(
    ("endpoint", "message"),
    [
        ("127.0.0.1:7447", "must read <protocol>/<address>"),
        ("tcp/", "must read <protocol>/<address>"),
        ("htp/1.2.3.4:1", "unknown protocol 'htp'"),
    ],
)
def test_bad_endpoints(endpoint, message):
    with pytest.raises(bus.BusConfigError, match=message) as info:
        bus.make_config(bus.BusOptions(connect=(endpoint,)))
    assert info.value.where == "connect"


def test_flags_override_the_file(tmp_path):
    path = tmp_path / "z.json5"
    path.write_text(
        '{ // a comment, json5\n mode: "router", listen: { endpoints: ["tcp/127.0.0.1:9"] },\n'
        " scouting: { multicast: { enabled: true } } }\n"
    )
    conf = bus.make_config(bus.BusOptions(config_file=path))
    assert json.loads(conf.get_json("mode")) == "router"
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:9"]
    conf = bus.make_config(
        bus.BusOptions(
            config_file=path,
            mode="client",
            connect=("tcp/127.0.0.1:7447",),
            multicast=False,
        )
    )
    assert json.loads(conf.get_json("mode")) == "client"
    assert json.loads(conf.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False


def test_missing_and_malformed_files(tmp_path):
    with pytest.raises(bus.BusConfigError, match="not found"):
        bus.make_config(bus.BusOptions(config_file=tmp_path / "nope.json5"))
    bad = tmp_path / "bad.json5"
    bad.write_text("{ mode: ")
    with pytest.raises(bus.BusConfigError, match="not a valid Zenoh configuration") as info:
        bus.make_config(bus.BusOptions(config_file=bad))
    assert info.value.where == str(bad)


def test_argument_round_trip():
    parser = argparse.ArgumentParser()
    bus.add_bus_arguments(parser)
    args = parser.parse_args(
        [
            "--mode",
            "peer",
            "--connect",
            "tcp/127.0.0.1:1",
            "--connect",
            "tcp/127.0.0.1:2",
            "--no-multicast",
            "--robot",
            "panda",
        ]
    )
    opts = bus.options_from_args(args)
    assert opts == bus.BusOptions(
        mode="peer", connect=("tcp/127.0.0.1:1", "tcp/127.0.0.1:2"), multicast=False
    )
    assert args.robot == "panda"
    assert bus.options_from_args(parser.parse_args([])) == bus.BusOptions()


def test_a_loopback_router_does_not_wait_for_peers_to_scout(tmp_path):
    # the listening side of loopback: no scouting delay; a client keeps Zenoh's (null: 500 ms)
    for mode in ("router", "peer"):
        config = bus.make_config(bus.loopback(7447, mode=mode, listen=True))
        assert _setting(config, bus.SCOUTING_DELAY_KEY) == 0
    assert _setting(bus.make_config(bus.loopback(7447)), bus.SCOUTING_DELAY_KEY) is None
    # a file keeps its own delay unless the options set one (as every option overrides it)
    own = tmp_path / "router.json5"
    own.write_text("{mode: 'router', scouting: {delay: 250}}")
    config = bus.make_config(bus.BusOptions(config_file=own))
    assert _setting(config, bus.SCOUTING_DELAY_KEY) == 250
    config = bus.make_config(bus.BusOptions(config_file=own, scouting_delay=0.1))
    assert _setting(config, bus.SCOUTING_DELAY_KEY) == 100


@pytest.mark.parametrize("delay", [-0.5, math.nan, math.inf])
def test_a_scouting_delay_must_be_a_number_of_seconds_from_zero(delay):
    with pytest.raises(bus.BusConfigError, match="must be a number >= 0") as info:
        bus.make_config(bus.BusOptions(scouting_delay=delay))
    assert info.value.where == "scouting/delay"


def test_every_deploy_config_parses():
    deploy = Path(__file__).resolve().parents[1] / "deploy"
    files = sorted(deploy.rglob("*.json5"))
    assert len(files) >= 10
    for path in files:
        bus.make_config(bus.BusOptions(config_file=path))


def test_pub_sub_and_liveliness_on_loopback():
    port = bus.free_tcp_port()
    hub = bus.loopback(port, mode="peer", listen=True)
    with bus.open_session(hub) as a, bus.open_session(bus.loopback(port)) as b:
        keys = bus.Keys("athlete")
        sub = a.declare_subscriber(keys.status, zenoh.handlers.RingChannel(1))
        token = b.liveliness().declare_token(keys.alive("executor"))
        assert bus.wait_alive(a, "athlete", ["executor"], timeout=5.0) == set()
        assert bus.wait_alive(a, "athlete", ["learner"], timeout=0.3) == {"learner"}
        time.sleep(0.2)
        for k in range(5):
            b.put(keys.status, f"{k}".encode())
        time.sleep(0.3)
        # the ring channel of capacity 1 keeps only the newest sample
        sample = sub.try_recv()
        assert sample is not None and sample.payload.to_bytes() == b"4"
        assert sub.try_recv() is None
        token.undeclare()
        deadline = time.monotonic() + 5.0
        while "executor" in bus.alive_roles(a, "athlete", 0.3) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert "executor" not in bus.alive_roles(a, "athlete", 0.3)


def test_a_stream_publisher_is_real_time_and_drops_under_congestion():
    port = bus.free_tcp_port()
    with bus.open_session(bus.loopback(port, mode="peer", listen=True)) as session:
        pub = bus.declare_stream_publisher(session, "pft/athlete/state", "application/x-test")
        assert str(pub.key_expr) == "pft/athlete/state"
        assert str(pub.encoding) == "application/x-test"
        assert pub.priority == zenoh.Priority.REAL_TIME
        assert pub.congestion_control == zenoh.CongestionControl.DROP
        pub.undeclare()


def test_listen_endpoint_in_use_is_reported():
    port = bus.free_tcp_port()
    opts = bus.loopback(port, mode="router", listen=True)
    with bus.open_session(opts):
        with pytest.raises(bus.BusConfigError, match="cannot open the session"):
            bus.open_session(opts)


def test_router_stops_on_sigterm():
    port = bus.free_tcp_port()
    code = (
        "import sys; from pft import bus; "
        f"sys.exit(bus.run_router(bus.loopback({port}, mode='router', listen=True)))"
    )
    proc = subprocess.Popen([sys.executable, "-c", code], env=dict(os.environ))
    try:
        with bus.open_session(bus.loopback(port)) as s:
            assert bus.wait_alive(s, "athlete", ["router"], timeout=10.0) == set()
        proc.send_signal(signal.SIGTERM)
        t0 = time.monotonic()
        assert proc.wait(timeout=5.0) == 0
        assert time.monotonic() - t0 < 2.0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()


def test_transport_refuses_messages_beyond_every_payload_cap(tmp_path):
    limit = json.loads(bus.make_config(bus.BusOptions()).get_json(bus.MAX_MESSAGE_KEY))
    assert limit == max(bus.PAYLOAD_CAPS.values()) + 1024 * 1024 == bus.max_message_size()
    own = tmp_path / "own.json5"
    own.write_text("{transport: {link: {rx: {max_message_size: 4096}}}}")
    config = bus.make_config(bus.BusOptions(config_file=own))
    assert json.loads(config.get_json(bus.MAX_MESSAGE_KEY)) == 4096


def _setting(config: zenoh.Config, key: str) -> object:
    return json.loads(config.get_json(key))


@pytest.mark.parametrize(
    ("text", "shared_memory", "max_message"),
    [
        ("{}", False, 17 * 1024 * 1024),
        # a file that names a setting keeps its own value (also one equal to Zenoh's default)
        ('{"transport": {"shared_memory": {"enabled": true}}}', True, 17 * 1024 * 1024),
        ("{transport: {shared_memory: {mode: 'init'}}}", True, 17 * 1024 * 1024),
        ("{transport: {link: {rx: {max_message_size: 1073741824}}}}", False, 1 << 30),
        # a setting named in a comment or inside a string is not set
        ("// shared_memory: {enabled: true}\n/* max_message_size: 9 */ {}", False, 17 * 2**20),
        ('{metadata: {note: "shared_memory: 1"}}', False, 17 * 1024 * 1024),
        # "enabled" elsewhere is not shared memory's
        ("{scouting: {multicast: {enabled: false}}}", False, 17 * 1024 * 1024),
    ],
)
def test_bus_defaults_unless_the_file_sets_its_own(tmp_path, text, shared_memory, max_message):
    assert bus.bus_defaults() == {
        bus.MAX_MESSAGE_KEY: bus.max_message_size(),
        bus.SHARED_MEMORY_KEY: False,
    }
    path = tmp_path / "zenoh.json5"
    path.write_text(text)
    config = bus.make_config(bus.BusOptions(config_file=path))
    assert _setting(config, bus.SHARED_MEMORY_KEY) is shared_memory
    assert _setting(config, bus.MAX_MESSAGE_KEY) == max_message


_RECEIVER = """
import json, sys, threading
from pathlib import Path
from pft import bus
got = threading.Event()
seen = []
def on(sample):
    seen.append(len(sample.payload.to_bytes()))
    if len(seen) == 3:
        got.set()
config = Path(sys.argv[2]) if sys.argv[2] else None
options = bus.BusOptions(config_file=config, mode="client", multicast=False,
                         connect=("tcp/127.0.0.1:" + sys.argv[1],), connect_timeout=10.0)
with bus.open_session(options) as session:
    sub = session.declare_subscriber("pft/test/big", on)
    token = session.liveliness().declare_token("pft/alive/test/robot")
    ok = got.wait(20.0)
    print(json.dumps({"ok": ok, "seen": seen, "kib": bus.shared_memory_kib()}))
"""


@pytest.mark.parametrize("shared_memory", [False, True])
def test_a_large_payload_from_a_local_sender_maps_no_shared_memory(tmp_path, shared_memory):
    """With Zenoh's shared memory on, the receiver maps the sender's pool (>= 16 MiB, locked)."""
    config = None
    if shared_memory:  # Zenoh's default, kept by a file that names it
        config = tmp_path / "shm.json5"
        config.write_text("{transport: {shared_memory: {enabled: true}}}")
    port = bus.free_tcp_port()
    router = bus.BusOptions(
        config_file=config, mode="router", listen=(f"tcp/127.0.0.1:{port}",), multicast=False
    )
    with bus.open_session(router) as session:
        receiver = subprocess.Popen(
            [sys.executable, "-c", _RECEIVER, str(port), str(config or "")],
            stdout=subprocess.PIPE,
            text=True,
        )
        try:
            assert bus.wait_alive(session, "test", ["robot"], timeout=20.0) == set()
            for k in range(3):  # 30 kB each: over Zenoh's 3 KiB shared-memory threshold
                session.put("pft/test/big", bytes([k]) * 30_000)
                time.sleep(0.3)
            out, _ = receiver.communicate(timeout=30.0)
        finally:
            if receiver.poll() is None:
                receiver.kill()
                receiver.wait()
    report = json.loads(out)
    assert report["ok"] and report["seen"] == [30_000] * 3, report
    if shared_memory:
        assert report["kib"] >= 16 * 1024, report
    else:
        assert report["kib"] == 0, report
