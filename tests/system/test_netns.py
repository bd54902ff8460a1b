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
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from learner.io.environment_file import write_environment
from pft.launcher import pft_command
from pft.sim import box_task

ROOT = Path(__file__).resolve().parents[2]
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
    """Four host namespaces and a router namespace joined by veth pairs.

    Args:
        procs: the processes of the test (:class:`pft.launcher.Processes`), run on the hosts.
    """

    def __init__(self, procs):
        tag = f"{os.getpid() % 100000}"
        self.router = f"pft{tag}-router"
        self.ns = {h: f"pft{tag}-{h}" for h in HOSTS}
        self.procs = procs

    def router_address(self, host):
        return f"10.213.{HOSTS.index(host) + 1}.1"

    def up(self):
        ip("netns", "add", self.router)
        ip("-n", self.router, "link", "set", "lo", "up")
        for i, host in enumerate(HOSTS, start=1):
            ns = self.ns[host]
            ip("netns", "add", ns)
            ip("-n", ns, "link", "set", "lo", "up")
            veth = ["type", "veth", "peer", "name", "eth0", "netns", ns]
            ip("link", "add", f"r{i}", "netns", self.router, *veth)
            ip("-n", self.router, "addr", "add", f"10.213.{i}.1/30", "dev", f"r{i}")
            ip("-n", ns, "addr", "add", f"10.213.{i}.2/30", "dev", "eth0")
            ip("-n", self.router, "link", "set", f"r{i}", "up")
            ip("-n", ns, "link", "set", "eth0", "up")

    def run(self, name, host, argv):
        """Start ``argv`` as process ``name`` on ``host`` ("router" or one of HOSTS)."""
        ns = self.router if host == "router" else self.ns[host]
        self.procs.start(name, ["ip", "netns", "exec", ns, *argv])

    def down(self):
        self.procs.close()
        for ns in [self.router, *self.ns.values()]:
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.fixture
def lab(procs):
    _require_root_and_ip()
    lab = Lab(procs)
    try:
        lab.up()
        yield lab
    finally:
        lab.down()


def host_bus(lab, host, role):
    return [
        "--config", str(DEPLOY / f"{role}.json5"),
        "--connect", f"tcp/{lab.router_address(host)}:{PORT}",
        "--connect-timeout", "20",
    ]  # fmt: skip


def start_router(lab):
    router = [sys.executable, "-m", "pft.commands.router"]
    lab.run("router", "router", [*router, "--config", str(DEPLOY / "router.json5")])


def start_learner(lab, root):
    """``pft learner`` of the demonstrations ``root/demos`` for ``root/env.json``."""
    argv = pft_command(
        "learner", "--demos", str(root / "demos"), "--environment", str(root / "env.json"),
        "--no-progress", *host_bus(lab, "learner", "learner"),
    )  # fmt: skip
    lab.run("learner", "learner", argv)


def stop_cleanly(lab, names):
    """SIGTERM each process in turn (the router last): each exits with 0 within 2 s."""
    for name in names:
        lab.procs.stop_cleanly(name, within=2.0)


PROBE = """
import sys, time
from pft import bus
from learner.io.tube_file import tube_from_json
opts = bus.BusOptions(config_file=sys.argv[1], connect=(sys.argv[2],), connect_timeout=20)
with bus.open_session(opts) as s:
    missing = bus.wait_alive(s, 'athlete', ['learner', 'router'], timeout=40)
    assert not missing, missing
    for r in s.get('pft/athlete/tube', timeout=10):
        print('tube', tube_from_json(r.ok.payload.to_bytes()).n_steps, flush=True)
"""


def test_hosts_reach_each_other_only_through_the_router(lab, tmp_path):
    box_task.write_set(tmp_path / "demos", 5, seed=1)
    write_environment(tmp_path / "env.json", box_task.random_environment(np.random.default_rng(5)))
    start_router(lab)
    start_learner(lab, tmp_path)
    endpoint = f"tcp/{lab.router_address('executor')}:{PORT}"
    probe = [sys.executable, "-c", PROBE, str(DEPLOY / "executor.json5"), endpoint]
    lab.run("probe", "executor", probe)
    assert lab.procs.wait_exit("probe", timeout=90) == 0
    # its output mixes stdout and stderr: the answer is the line "tube N_STEPS"
    answers = [line.split() for line in lab.procs.output("probe").splitlines()]
    steps = [int(words[1]) for words in answers if len(words) == 2 and words[0] == "tube"]
    assert steps and steps[0] > 100, lab.procs.output("probe")
    # the executor host has no route to the learner host
    ping = "import socket; s = socket.socket(); s.settimeout(1); s.connect(('10.213.1.2', 7447))"
    lab.run("ping", "executor", [sys.executable, "-c", ping])
    assert lab.procs.wait_exit("ping", timeout=10) != 0
    stop_cleanly(lab, ["learner", "router"])


@pytest.mark.slow
def test_the_task_across_three_hosts(lab, tmp_path):
    """Learner, robot and executor on their own hosts; the demo harness on a fifth watches,
    pushes once and reports."""
    box_task.write_set(tmp_path / "demos", 5, seed=3)
    env = box_task.random_environment(np.random.default_rng([3, 17]))
    write_environment(tmp_path / "env.json", env)
    start_router(lab)
    demo = pft_command(
        "demo", "--external", "--out", str(tmp_path / "out"), "--no-progress",
        "--timeout", "100", *host_bus(lab, "operator", "executor"),
    )  # fmt: skip
    lab.run("demo", "operator", demo)
    lab.procs.wait_for_output("demo", "demo: watching\n", timeout=60)
    assert "demo: watching" in lab.procs.output("demo").splitlines()
    start_learner(lab, tmp_path)
    sim = pft_command(
        "sim", "--environment", str(tmp_path / "env.json"), "--time-scale", "2.5",
        "--lockstep", *host_bus(lab, "robot", "robot"),
    )  # fmt: skip
    lab.run("robot", "robot", sim)
    lab.run("executor", "executor", pft_command("executor", *host_bus(lab, "executor", "executor")))
    assert lab.procs.wait_exit("demo", timeout=150) == 0
    report = json.loads((tmp_path / "out" / "report.json").read_text())
    assert report["success"] is True
    assert report["push"]["left_tube"] is True
    assert report["push"]["recovery_time_s"] <= 5.0
    assert report["box_state"] == "platform"
    stop_cleanly(lab, ["learner", "robot", "executor", "router"])
