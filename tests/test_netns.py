"""The system across hosts: network namespaces made by the test, a router between them.

Topology (addresses exist only inside the namespaces; nothing is routed to any other network):

    learner host  10.213.1.2/30 --veth-- 10.213.1.1 \\
    robot host    10.213.2.2/30 --veth-- 10.213.2.1  router host (pft router,
    executor host 10.213.3.2/30 --veth-- 10.213.3.1  deploy/multihost/router.json5)
    operator host 10.213.4.2/30 --veth-- 10.213.4.1 /

Each host runs its process with its deploy/multihost/<role>.json5, pointed at its side of the
router with --connect. The hosts cannot reach each other except through the router, which
routes at the Zenoh level (no IP forwarding). Needs root and iproute2 (CI runs as root).
"""

import json
import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from learner import sim3d
from learner.environment_file import write_environment

ROOT = Path(__file__).resolve().parents[1]
DEPLOY = ROOT / "deploy" / "multihost"
HOSTS = ("learner", "robot", "executor", "operator")
PORT = 7447


def _require_root_and_ip():
    if shutil.which("ip") is None:
        pytest.fail("this test needs iproute2's `ip` (apt-get install -y iproute2)")
    if os.geteuid() != 0:
        pytest.fail("this test makes network namespaces and needs root (CI runs as root)")


def ip(*args):
    done = subprocess.run(["ip", *args], capture_output=True, text=True)
    if done.returncode != 0:
        raise RuntimeError(f"ip {' '.join(args)} failed: {done.stderr.strip()}")


class Lab:
    """Four host namespaces and a router namespace joined by veth pairs."""

    def __init__(self):
        tag = f"{os.getpid() % 100000}"
        self.router = f"pft{tag}-router"
        self.ns = {h: f"pft{tag}-{h}" for h in HOSTS}
        self.procs = []

    def router_address(self, host):
        return f"10.213.{HOSTS.index(host) + 1}.1"

    def up(self):
        ip("netns", "add", self.router)
        ip("-n", self.router, "link", "set", "lo", "up")
        for i, host in enumerate(HOSTS, start=1):
            ns = self.ns[host]
            ip("netns", "add", ns)
            ip("-n", ns, "link", "set", "lo", "up")
            ip(
                "link",
                "add",
                f"r{i}",
                "netns",
                self.router,
                "type",
                "veth",
                "peer",
                "name",
                "eth0",
                "netns",
                ns,
            )
            ip("-n", self.router, "addr", "add", f"10.213.{i}.1/30", "dev", f"r{i}")
            ip("-n", ns, "addr", "add", f"10.213.{i}.2/30", "dev", "eth0")
            ip("-n", self.router, "link", "set", f"r{i}", "up")
            ip("-n", ns, "link", "set", "eth0", "up")

    def run(self, host, argv, **kw):
        ns = self.router if host == "router" else self.ns[host]
        proc = subprocess.Popen(["ip", "netns", "exec", ns, *argv], **kw)
        self.procs.append(proc)
        return proc

    def down(self):
        for proc in self.procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
        for ns in [self.router, *self.ns.values()]:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.fixture
def lab():
    _require_root_and_ip()
    lab = Lab()
    try:
        lab.up()
        yield lab
    finally:
        lab.down()


def pft(*args):
    return [sys.executable, "-m", "learner.cli", *args]


def host_bus(lab, host, role):
    return [
        "--config",
        str(DEPLOY / f"{role}.json5"),
        "--connect",
        f"tcp/{lab.router_address(host)}:{PORT}",
        "--connect-timeout",
        "20",
    ]


def start_router(lab):
    router = lab.run(
        "router",
        [sys.executable, "-m", "learner.commands.router", "--config", str(DEPLOY / "router.json5")],
    )
    return router


def sigterm_all(procs, limit=2.0):
    t0 = time.monotonic()
    for p in procs:
        p.send_signal(signal.SIGTERM)
    took = {}
    for p in procs:
        code = p.wait(timeout=10)
        took[p.pid] = (code, time.monotonic() - t0)
    return took


def test_hosts_reach_each_other_only_through_the_router(lab, tmp_path):
    sim3d.write_set(tmp_path / "demos", 5, seed=1)
    write_environment(tmp_path / "env.json", sim3d.random_environment(np.random.default_rng(5)))
    router = start_router(lab)
    learner = lab.run(
        "learner",
        pft(
            "learner",
            "--demos",
            str(tmp_path / "demos"),
            "--environment",
            str(tmp_path / "env.json"),
            "--no-progress",
            *host_bus(lab, "learner", "learner"),
        ),
    )
    probe_code = (
        "import sys, time\n"
        "from learner import bus\n"
        "from learner.tube import tube_from_json\n"
        "opts = bus.BusOptions(config_file=sys.argv[1], connect=(sys.argv[2],),"
        " connect_timeout=20)\n"
        "with bus.open_session(opts) as s:\n"
        "    missing = bus.wait_alive(s, 'athlete', ['learner', 'router'], timeout=40)\n"
        "    assert not missing, missing\n"
        "    for r in s.get('pft/athlete/tube', timeout=10):\n"
        "        print('tube', tube_from_json(r.ok.payload.to_bytes()).n_steps, flush=True)\n"
    )
    probe = lab.run(
        "executor",
        [
            sys.executable,
            "-c",
            probe_code,
            str(DEPLOY / "executor.json5"),
            f"tcp/{lab.router_address('executor')}:{PORT}",
        ],
        stdout=subprocess.PIPE,
        text=True,
    )
    out, _ = probe.communicate(timeout=90)
    assert probe.returncode == 0
    assert out.startswith("tube ") and int(out.split()[1]) > 100
    # the executor host has no route to the learner host
    ping = lab.run(
        "executor",
        [
            sys.executable,
            "-c",
            "import socket; s = socket.socket(); s.settimeout(1); s.connect(('10.213.1.2', 7447))",
        ],
        stderr=subprocess.PIPE,
    )
    ping.wait(timeout=10)
    assert ping.returncode != 0
    took = sigterm_all([learner, router])
    for code, seconds in took.values():
        assert code == 0 and seconds < 2.0


@pytest.mark.slow
def test_the_task_across_three_hosts(lab, tmp_path):
    """Learner, robot and executor on their own hosts; the demo harness on a fifth watches,
    pushes once and reports."""
    sim3d.write_set(tmp_path / "demos", 5, seed=3)
    env = sim3d.random_environment(np.random.default_rng([3, 17]))
    write_environment(tmp_path / "env.json", env)
    router = start_router(lab)
    demo = lab.run(
        "operator",
        pft(
            "demo",
            "--external",
            "--out",
            str(tmp_path / "out"),
            "--no-progress",
            "--timeout",
            "100",
            *host_bus(lab, "operator", "executor"),
        ),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    line = demo.stdout.readline()
    assert line.strip() == "demo: watching", line
    services = [
        lab.run(
            "learner",
            pft(
                "learner",
                "--demos",
                str(tmp_path / "demos"),
                "--environment",
                str(tmp_path / "env.json"),
                "--no-progress",
                *host_bus(lab, "learner", "learner"),
            ),
        ),
        lab.run(
            "robot",
            pft(
                "sim",
                "--environment",
                str(tmp_path / "env.json"),
                "--time-scale",
                "2.5",
                "--lockstep",
                *host_bus(lab, "robot", "robot"),
            ),
        ),
        lab.run("executor", pft("executor", *host_bus(lab, "executor", "executor"))),
    ]
    out, _ = demo.communicate(timeout=150)
    assert demo.returncode == 0, out
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["success"] is True
    assert report["push"]["left_tube"] is True
    assert report["push"]["recovery_time_s"] <= 5.0
    assert report["box_state"] == "platform"
    took = sigterm_all([*services, router])
    for code, seconds in took.values():
        assert code == 0 and seconds < 2.0
