import argparse
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import zenoh

from learner import bus
from learner.errors import LearnerError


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
    assert isinstance(info.value, LearnerError)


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


def test_listen_endpoint_in_use_is_reported():
    port = bus.free_tcp_port()
    opts = bus.loopback(port, mode="router", listen=True)
    with bus.open_session(opts):
        with pytest.raises(bus.BusConfigError, match="cannot open the session"):
            bus.open_session(opts)


def test_router_stops_on_sigterm():
    port = bus.free_tcp_port()
    code = (
        "import sys; from learner import bus; "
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
