"""The secured deployment of deploy/secure: mutual TLS and access control, with real sessions.

The router runs with deploy/secure/router.json5 as written (certificate paths pointed at
certificates that deploy/secure/make-certs.sh makes for the test), listening on loopback.
"""

import contextlib
import subprocess
import threading
import time
from pathlib import Path

import pytest

from pft import bus

DEPLOY = Path(__file__).resolve().parents[2] / "deploy" / "secure"


@pytest.fixture(scope="module")
def secure(tmp_path_factory):
    """(certificate dir, config dir) for the test deployment."""
    root = tmp_path_factory.mktemp("secure")
    certs = root / "certs"
    subprocess.run(["bash", str(DEPLOY / "make-certs.sh"), str(certs)], check=True)
    configs = root / "configs"
    configs.mkdir()
    for path in DEPLOY.glob("*.json5"):
        text = path.read_text().replace("/etc/pft/certs", str(certs))
        (configs / path.name).write_text(text)
    # a second, foreign CA with a certificate named like the learner
    foreign = root / "foreign"
    subprocess.run(["bash", str(DEPLOY / "make-certs.sh"), str(foreign)], check=True)
    text = (DEPLOY / "learner.json5").read_text().replace("/etc/pft/certs", str(foreign))
    text = text.replace(f"{foreign}/ca.pem", f"{certs}/ca.pem")
    (configs / "impostor.json5").write_text(text)
    return certs, configs


@pytest.fixture
def router(secure):
    _, configs = secure
    port = bus.free_tcp_port()
    opts = bus.BusOptions(config_file=configs / "router.json5", listen=(f"tls/127.0.0.1:{port}",))
    with bus.open_session(opts):
        yield port


def client(configs: Path, role: str, port: int) -> bus.BusOptions:
    return bus.BusOptions(
        config_file=configs / f"{role}.json5",
        connect=(f"tls/localhost:{port}",),
        connect_timeout=0,
    )


@contextlib.contextmanager
def clients(secure, port, *roles):
    """An open session of each role (its deploy/secure configuration), closed at the end."""
    _, configs = secure
    with contextlib.ExitStack() as stack:
        yield [stack.enter_context(bus.open_session(client(configs, r, port))) for r in roles]


class Inbox:
    """Collects (key, payload) of every sample on pft/**; never blocks in the callback."""

    def __init__(self, session):
        self.items = []
        self.lock = threading.Lock()
        self.sub = session.declare_subscriber("pft/**", self._on)

    def _on(self, sample):
        with self.lock:
            self.items.append((str(sample.key_expr), sample.payload.to_bytes()))

    def wait_for(self, item, timeout=5.0):
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            with self.lock:
                if item in self.items:
                    return list(self.items)
            time.sleep(0.02)
        raise AssertionError(f"{item} not received; got {self.items}")


ALLOWED = {
    "tube": "learner",
    "command": "executor",
    "status": "executor",
    "state": "robot",
    "environment": "operator",
    "disturb": "operator",
    "sim": "robot",
}
MARKER = {"learner": "tube", "executor": "status", "robot": "state", "operator": "environment"}


def test_only_authorised_roles_publish(secure, router):
    roles = ["learner", "executor", "robot", "operator"]
    # the last operator is an observer that never puts, so nothing reaches it by local delivery
    with clients(secure, router, *roles, "operator") as opened:
        *publishers, observer = opened
        sessions = dict(zip(roles, publishers, strict=True))
        inbox = Inbox(observer)
        time.sleep(0.5)
        for role, session in sessions.items():
            for topic in ALLOWED:
                session.put(f"pft/athlete/{topic}", f"{topic} from {role}".encode())
            session.put("outside/pft", f"outside from {role}".encode())
            # a link keeps order: once the marker (a put this role may make) has arrived,
            # every earlier put of the same session would have arrived had it passed
            session.put(f"pft/athlete/{MARKER[role]}", f"marker from {role}".encode())
        for role in roles:
            got = inbox.wait_for((f"pft/athlete/{MARKER[role]}", f"marker from {role}".encode()))
        received = {(k.rsplit("/", 1)[-1], p.decode()) for k, p in got}
        expected = {(t, f"{t} from {r}") for t, r in ALLOWED.items()}
        expected |= {(MARKER[r], f"marker from {r}") for r in roles}
        assert received == expected


def test_authorised_tube_reaches_the_executor(secure, router):
    with clients(secure, router, "learner", "executor", "robot") as (learner, executor, robot):
        at_executor = Inbox(executor)
        at_robot = Inbox(robot)
        time.sleep(0.5)
        robot.put("pft/athlete/tube", b"tube from robot")
        robot.put("pft/athlete/state", b"state from robot")
        learner.put("pft/athlete/tube", b"tube from learner")
        at_executor.wait_for(("pft/athlete/state", b"state from robot"))
        got = at_executor.wait_for(("pft/athlete/tube", b"tube from learner"))
        assert [p for k, p in got if k.endswith("/tube")] == [b"tube from learner"]
        executor.put("pft/athlete/command", b"command from executor")
        at_robot.wait_for(("pft/athlete/command", b"command from executor"))


def test_liveliness_passes_the_access_control(secure, router):
    with clients(secure, router, "learner", "operator") as (learner, operator):
        token = learner.liveliness().declare_token(bus.Keys("athlete").alive("learner"))
        assert bus.wait_alive(operator, "athlete", ["learner"], timeout=5.0) == set()
        token.undeclare()


def test_only_the_learner_answers_tube_queries(secure, router):
    with clients(secure, router, "learner", "robot", "executor") as (learner, robot, executor):
        robot.declare_queryable("pft/athlete/tube", lambda q: q.reply(q.key_expr, b"fake"))
        learner.declare_queryable("pft/athlete/tube", lambda q: q.reply(q.key_expr, b"real"))
        time.sleep(0.5)
        answers = []
        for reply in executor.get("pft/athlete/tube", timeout=3.0):
            if reply.ok is not None:
                answers.append(reply.ok.payload.to_bytes())
        assert answers == [b"real"]


def test_no_certificate_no_connection(secure, router):
    certs, configs = secure
    text = (configs / "learner.json5").read_text()
    text = text.replace(f'connect_private_key: "{certs}/learner.key",', "")
    text = text.replace(f'connect_certificate: "{certs}/learner.pem",', "")
    text = text.replace("enable_mtls: true", "enable_mtls: false")
    path = configs / "nocert.json5"
    path.write_text(text)
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(client(configs, "nocert", router))


def test_certificate_of_another_ca_no_connection(secure, router):
    _, configs = secure
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(client(configs, "impostor", router))


def test_plain_tcp_no_connection(secure, router):
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(
            bus.BusOptions(mode="client", connect=(f"tcp/127.0.0.1:{router}",), multicast=False)
        )
