"""The secured deployment of deploy/secure: mutual TLS and access control, with real sessions.

Certificates come from deploy/secure/make-certs.sh (two robots, ``athlete`` and ``ur5``), the
clients use deploy/secure/ROLE.json5 as written (certificate paths pointed at the test's), and
the router runs the configuration of ``pft acl`` for both robots (tests/test_acl.py checks that
the committed router files are that generator's output; one test here runs the committed
``router.json5`` itself). Every grant of :data:`pft.bus.acl.GRANTS` has a test that its message
reaches its peers from an authorised session and from no other: every other role of the same
robot and every role of the other robot is refused. Absence is checked after the authorised
message (sent after the refused ones) has arrived, and a grace period more.
"""

from __future__ import annotations

import contextlib
import subprocess
import threading
import time
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import pytest
import zenoh

from pft import bus
from pft.bus import acl
from pft.launcher import Processes

DEPLOY = Path(__file__).resolve().parents[2] / "deploy" / "secure"
ROBOTS = ("athlete", "ur5")
ROBOT, OTHER = ROBOTS
GRACE = 0.5
"""How long after the authorised message a refused one would have had to arrive [s]."""
WAIT = 10.0
"""How long an authorised message may take to arrive [s] (a loaded machine)."""


@pytest.fixture(scope="module")
def certs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """The test deployment's certificates: router/ and one folder per robot."""
    root = tmp_path_factory.mktemp("secure") / "certs"
    argv = ["bash", str(DEPLOY / "make-certs.sh"), str(root)]
    for robot in ROBOTS:
        argv += ["--robot", robot]
    subprocess.run(argv, check=True, capture_output=True)
    return root


@dataclass
class Deployment:
    """A running router (its ``port``) and the client configurations of every role and robot."""

    port: int
    configs: Path
    certs: Path

    def options(self, role: str, robot: str = ROBOT) -> bus.BusOptions:
        """The bus options of ``role`` of ``robot``: deploy/secure/ROLE.json5, its certificate."""
        path = self.configs / f"{role}.{robot}.json5"
        if not path.exists():
            text = (DEPLOY / f"{role}.json5").read_text()
            path.write_text(text.replace("/etc/pft/certs", str(self.certs / robot)))
        return bus.BusOptions(
            config_file=path, connect=(f"tls/localhost:{self.port}",), connect_timeout=0
        )

    @contextlib.contextmanager
    def sessions(self, *peers: tuple[str, str]) -> Iterator[list[zenoh.Session]]:
        """An open session for each (role, robot), closed at the end."""
        with contextlib.ExitStack() as stack:
            yield [stack.enter_context(bus.open_session(self.options(*p))) for p in peers]


@contextlib.contextmanager
def deployment(certs: Path, configs: Path, router_text: str) -> Iterator[Deployment]:
    """The router of ``router_text`` (certificates of ``certs``) on a free loopback port."""
    configs.mkdir(parents=True, exist_ok=True)
    port = bus.free_tcp_port()
    path = configs / "router.json5"
    path.write_text(router_text)
    opts = bus.BusOptions(config_file=path, listen=(f"tls/127.0.0.1:{port}",))
    with bus.open_session(opts):
        yield Deployment(port, configs, certs)


def _router(test_rig: bool, certs: Path) -> str:
    return acl.render_router(ROBOTS, test_rig=test_rig, certs=str(certs / "router"))


@pytest.fixture(scope="module")
def production(certs: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Deployment]:
    """The production rule set of both robots."""
    configs = tmp_path_factory.mktemp("production")
    with deployment(certs, configs, _router(False, certs)) as opened:
        yield opened


@pytest.fixture(scope="module")
def test_rig(certs: Path, tmp_path_factory: pytest.TempPathFactory) -> Iterator[Deployment]:
    """The test-rig rule set of both robots."""
    configs = tmp_path_factory.mktemp("test_rig")
    with deployment(certs, configs, _router(True, certs)) as opened:
        yield opened


class Inbox:
    """Payloads arriving at one session on one key; the callback only appends."""

    def __init__(self, session: zenoh.Session, key: str, liveliness: bool = False) -> None:
        self.items: list[bytes | str] = []
        self.lock = threading.Lock()
        if liveliness:
            self.sub = session.liveliness().declare_subscriber(key, self._on, history=True)
        else:
            self.sub = session.declare_subscriber(key, self._on)

    def _on(self, sample: zenoh.Sample) -> None:
        item = sample.payload.to_bytes() or str(sample.key_expr)
        with self.lock:
            self.items.append(item)

    def got(self) -> list[bytes | str]:
        with self.lock:
            return list(self.items)

    def wait_for(self, item: bytes | str, timeout: float = WAIT) -> None:
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if item in self.got():
                return
            time.sleep(0.02)
        raise AssertionError(f"{item!r} did not arrive; got {self.got()}")


# ---- who may do what, from the generator's own table


def holders(message: str, key: str, test_rig: bool) -> list[str]:
    """The roles of ROBOT whose grants allow ``message`` on ``key`` (a concrete key)."""
    out = []
    for role, grants in acl.GRANTS.items():
        for g in grants:
            if g.test_rig and not test_rig:
                continue
            keys = [zenoh.KeyExpr(k.format(robot=ROBOT)) for k in g.keys]
            if message in g.messages and any(k.includes(zenoh.KeyExpr(key)) for k in keys):
                out.append(role)
                break
    return out


def refused(message: str, key: str, test_rig: bool) -> list[tuple[str, str]]:
    """Every (role, robot) that may not send ``message`` on ``key``."""
    allowed = holders(message, key, test_rig)
    peers = [(role, OTHER) for role in acl.ACL_ROLES]
    return [(role, ROBOT) for role in acl.ACL_ROLES if role not in allowed] + peers


def nothing(peers: Iterable[Any]) -> dict[Any, list[Any]]:
    """An empty list for each peer: what every refused peer got."""
    return {p: [] for p in peers}


def payload(peer: tuple[str, str]) -> bytes:
    return f"from {peer[0]}.{peer[1]}".encode()


def answer_with(key: str, data: bytes) -> Callable[[zenoh.Query], None]:
    """A queryable's callback that replies ``data`` on ``key``."""

    def on_query(query: zenoh.Query) -> None:
        query.reply(key, data)

    return on_query


def query_answers(session: zenoh.Session, key: str, timeout: float) -> list[bytes]:
    replies = session.get(
        key,
        timeout=timeout,
        target=zenoh.QueryTarget.ALL,
        consolidation=zenoh.ConsolidationMode.NONE,
    )
    return [r.ok.payload.to_bytes() for r in replies if r.ok is not None]


def liveliness_keys(session: zenoh.Session, key: str, timeout: float = 1.0) -> list[str]:
    return [str(r.ok.key_expr) for r in session.liveliness().get(key, timeout=timeout) if r.ok]


# ---- one check per message kind: the role may, every other peer may not


def check_put(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    reader = holders("declare_subscriber", key, test_rig)[0]
    bad = refused("put", key, test_rig)
    with dep.sessions((reader, ROBOT), (role, ROBOT), *bad) as (witness, good, *others):
        inbox = Inbox(witness, key)
        time.sleep(GRACE)
        for peer, session in zip(bad, others, strict=True):
            session.put(key, payload(peer))
        good.put(key, b"authorised")
        inbox.wait_for(b"authorised")
        time.sleep(GRACE)
        assert inbox.got() == [b"authorised"]


def check_subscribe(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    writer = holders("put", key, test_rig)[0]
    bad = refused("declare_subscriber", key, test_rig)
    with dep.sessions((writer, ROBOT), (role, ROBOT), *bad) as (source, good, *others):
        inboxes = [Inbox(s, key) for s in others]
        allowed = Inbox(good, key)
        time.sleep(GRACE)
        source.put(key, b"authorised")
        allowed.wait_for(b"authorised")
        time.sleep(GRACE)
        assert {peer: box.got() for peer, box in zip(bad, inboxes, strict=True)} == nothing(bad)


def check_query(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    server = holders("declare_queryable", key, test_rig)[0]
    bad = refused("query", key, test_rig)
    with dep.sessions((server, ROBOT), (role, ROBOT), *bad) as (answerer, good, *others):
        queryable = answerer.declare_queryable(key, lambda q: q.reply(key, b"answer"))
        time.sleep(GRACE)
        assert query_answers(good, key, WAIT) == [b"answer"]
        got = {peer: query_answers(s, key, 1.0) for peer, s in zip(bad, others, strict=True)}
        assert got == nothing(bad)
        queryable.undeclare()


def check_serve(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    asker = holders("query", key, test_rig)[0]
    bad = refused("declare_queryable", key, test_rig)
    with dep.sessions((asker, ROBOT), (role, ROBOT), *bad) as (querier, good, *others):
        for peer, session in zip(bad, others, strict=True):
            session.declare_queryable(key, answer_with(key, payload(peer)))
        good.declare_queryable(key, lambda q: q.reply(key, b"authorised"))
        time.sleep(GRACE)
        assert query_answers(querier, key, WAIT) == [b"authorised"]


def check_token(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    watcher = holders("liveliness_query", key, test_rig)[0]
    bad = refused("liveliness_token", key, test_rig)
    with dep.sessions((watcher, ROBOT), (role, ROBOT), *bad) as (watch, good, *others):
        tokens = [s.liveliness().declare_token(key) for s in others]
        time.sleep(GRACE)
        assert liveliness_keys(watch, key) == []  # no impostor is alive
        token = good.liveliness().declare_token(key)
        deadline = time.monotonic() + WAIT
        while liveliness_keys(watch, key) != [key]:
            assert time.monotonic() < deadline, f"{role}'s own token {key} never seen"
        token.undeclare()
        for t in tokens:
            t.undeclare()


def _token_of(key: str, test_rig: bool) -> tuple[str, str]:
    """A (role, key) whose liveliness token matches ``key``."""
    for role in acl.ACL_ROLES:
        own = f"pft/alive/{ROBOT}/{role}"
        if zenoh.KeyExpr(key).includes(zenoh.KeyExpr(own)):
            return role, own
    raise AssertionError(f"no role's token matches {key}")


def check_liveliness_query(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    holder, own = _token_of(key, test_rig)
    bad = refused("liveliness_query", key, test_rig)
    with dep.sessions((holder, ROBOT), (role, ROBOT), *bad) as (alive, good, *others):
        token = alive.liveliness().declare_token(own)
        time.sleep(GRACE)
        assert liveliness_keys(good, key, WAIT) == [own]
        got = {peer: liveliness_keys(s, key) for peer, s in zip(bad, others, strict=True)}
        assert got == nothing(bad)
        token.undeclare()


def check_liveliness_subscriber(dep: Deployment, role: str, key: str, test_rig: bool) -> None:
    holder, own = _token_of(key, test_rig)
    bad = refused("declare_liveliness_subscriber", key, test_rig)
    with dep.sessions((holder, ROBOT), (role, ROBOT), *bad) as (alive, good, *others):
        inboxes = [Inbox(s, key, liveliness=True) for s in others]
        allowed = Inbox(good, key, liveliness=True)
        time.sleep(GRACE)
        token = alive.liveliness().declare_token(own)
        allowed.wait_for(own)
        time.sleep(GRACE)
        assert {peer: box.got() for peer, box in zip(bad, inboxes, strict=True)} == nothing(bad)
        token.undeclare()


CHECKS = {
    "put": check_put,
    "declare_subscriber": check_subscribe,
    "query": check_query,
    "declare_queryable": check_serve,
    "reply": None,  # with declare_queryable: a peer's reply is the reply of its queryable
    "liveliness_token": check_token,
    "liveliness_query": check_liveliness_query,
    "declare_liveliness_subscriber": check_liveliness_subscriber,
}


def grants(test_rig: bool) -> list[tuple[str, acl.Grant]]:
    return [(r, g) for r, gs in acl.GRANTS.items() for g in gs if g.test_rig == test_rig]


def run_grant(dep: Deployment, role: str, grant: acl.Grant, test_rig: bool) -> None:
    checked = 0
    for message in grant.messages:
        check = CHECKS[message]
        if check is None:
            assert "declare_queryable" in grant.messages
            continue
        for template in grant.keys:
            check(dep, role, template.format(robot=ROBOT), test_rig)
            checked += 1
    assert checked


@pytest.mark.parametrize(
    ("role", "grant"), grants(False), ids=[f"{r}.{g.name}" for r, g in grants(False)]
)
def test_production_grant(production: Deployment, role: str, grant: acl.Grant) -> None:
    """The grant works for its role of its robot and for no other peer."""
    run_grant(production, role, grant, test_rig=False)


@pytest.mark.parametrize(
    ("role", "grant"), grants(True), ids=[f"{r}.{g.name}" for r, g in grants(True)]
)
def test_test_rig_grant(test_rig: Deployment, role: str, grant: acl.Grant) -> None:
    """The test-rig set's own grants, likewise."""
    run_grant(test_rig, role, grant, test_rig=True)


def test_production_refuses_the_test_rig_keys(production: Deployment) -> None:
    """What the test rig does (sim facts, pushes, the pause) goes nowhere in production."""
    peers = [(role, ROBOT) for role in acl.ACL_ROLES]
    with production.sessions(*peers) as opened:
        sessions = dict(zip(acl.ACL_ROLES, opened, strict=True))
        inboxes = {
            (role, topic): Inbox(session, f"pft/{ROBOT}/{topic}")
            for role, session in sessions.items()
            for topic in acl.TEST_RIG_TOPICS
        }
        sim = sessions["robot"].declare_queryable(
            f"pft/{ROBOT}/sim", lambda q: q.reply(f"pft/{ROBOT}/sim", b"facts")
        )
        state = Inbox(sessions["executor"], f"pft/{ROBOT}/state")
        time.sleep(GRACE)
        for role, session in sessions.items():
            for topic in acl.TEST_RIG_TOPICS:
                session.put(f"pft/{ROBOT}/{topic}", payload((role, ROBOT)))
        assert query_answers(sessions["operator"], f"pft/{ROBOT}/sim", 1.0) == []
        sessions["robot"].put(f"pft/{ROBOT}/state", b"marker")  # after every refused put
        state.wait_for(b"marker")
        time.sleep(GRACE)
        # a session's own puts reach its own subscribers locally, in Zenoh, not through the router
        got = {
            k: [p for p in box.got() if p != payload((k[0], ROBOT))] for k, box in inboxes.items()
        }
        assert got == nothing(inboxes)
        sim.undeclare()


def test_the_test_rig_set_carries_them(test_rig: Deployment) -> None:
    """The same flows in the test-rig set: the simulator's facts, a push, a pause."""
    with test_rig.sessions(("robot", ROBOT), ("operator", ROBOT), ("executor", ROBOT)) as (
        robot,
        operator,
        executor,
    ):
        robot.declare_queryable(f"pft/{ROBOT}/sim", lambda q: q.reply(f"pft/{ROBOT}/sim", b"facts"))
        push = Inbox(robot, f"pft/{ROBOT}/disturb")
        pause = Inbox(executor, f"pft/{ROBOT}/pause")
        time.sleep(GRACE)
        assert query_answers(operator, f"pft/{ROBOT}/sim", WAIT) == [b"facts"]
        operator.put(f"pft/{ROBOT}/disturb", b"push")
        operator.put(f"pft/{ROBOT}/pause", b"pause")
        push.wait_for(b"push")
        pause.wait_for(b"pause")


def test_each_robot_keeps_to_its_keys(production: Deployment) -> None:
    """Two robots on one router: each learner's tube reaches its own executor and only it."""
    peers = [(role, robot) for robot in ROBOTS for role in ("learner", "executor")]
    with production.sessions(*peers) as (learner_a, executor_a, learner_b, executor_b):
        at_a = Inbox(executor_a, f"pft/{ROBOT}/tube")
        at_b = Inbox(executor_b, f"pft/{OTHER}/tube")
        wide_b = Inbox(executor_b, f"pft/{ROBOT}/tube")  # refused: not its robot
        time.sleep(GRACE)
        learner_a.put(f"pft/{OTHER}/tube", b"athlete's learner on ur5")  # refused
        learner_b.put(f"pft/{ROBOT}/tube", b"ur5's learner on athlete")  # refused
        learner_a.put(f"pft/{ROBOT}/tube", b"athlete tube")
        learner_b.put(f"pft/{OTHER}/tube", b"ur5 tube")
        at_a.wait_for(b"athlete tube")
        at_b.wait_for(b"ur5 tube")
        time.sleep(GRACE)
        assert (at_a.got(), at_b.got(), wide_b.got()) == ([b"athlete tube"], [b"ur5 tube"], [])


def test_wildcards_are_refused(production: Deployment) -> None:
    """A subscription or query over every robot (pft/**) is refused even to the operator."""
    with production.sessions(("operator", ROBOT), ("robot", ROBOT), ("learner", ROBOT)) as (
        operator,
        robot,
        learner,
    ):
        everything = Inbox(operator, "pft/**")
        learner.declare_queryable(f"pft/{ROBOT}/tube", lambda q: q.reply(q.key_expr, b"tube"))
        time.sleep(GRACE)
        robot.put(f"pft/{ROBOT}/state", b"state")
        assert query_answers(operator, "pft/**", 1.0) == []
        time.sleep(GRACE)
        assert everything.got() == []


def test_the_committed_router_file_runs(certs: Path, tmp_path: Path) -> None:
    """deploy/secure/router.json5 as written: a learner's tube reaches the executor."""
    text = (DEPLOY / "router.json5").read_text().replace("/etc/pft/certs", str(certs / "router"))
    with deployment(certs, tmp_path, text) as dep:
        with dep.sessions(("learner", ROBOT), ("executor", ROBOT), ("robot", ROBOT)) as (
            learner,
            executor,
            robot,
        ):
            tubes = Inbox(executor, f"pft/{ROBOT}/tube")
            learner.declare_queryable(f"pft/{ROBOT}/tube", lambda q: q.reply(q.key_expr, b"real"))
            time.sleep(GRACE)
            robot.put(f"pft/{ROBOT}/tube", b"from the robot")
            learner.put(f"pft/{ROBOT}/tube", b"from the learner")
            tubes.wait_for(b"from the learner")
            assert query_answers(executor, f"pft/{ROBOT}/tube", WAIT) == [b"real"]
            assert tubes.got() == [b"from the learner"]


# ---- the learner's queries: the executor only, and a bounded number per environment


def replies(session: zenoh.Session, key: str, data: bytes | None = None) -> list[tuple]:
    out: list[tuple] = []
    for r in session.get(key, payload=data, timeout=WAIT if data is None else 60.0):
        if r.ok is not None:
            out.append(("ok", r.ok.payload.to_bytes()))
        elif r.err is not None:
            out.append(("err", r.err.payload.to_string()))
    return out


def test_the_learner_answers_the_executor_only_and_so_often(
    production: Deployment, tmp_path: Path
) -> None:
    """Only the executor's queries reach the learner; two tube computations per environment."""
    from learner.io.environment_file import environment_to_json, write_environment
    from pft.services.learner import LearnerSettings, run_learner
    from pft.sim import box_task

    box_task.write_set(tmp_path / "demos", 5, seed=1)
    rng = np.random.default_rng(5)
    first, second, third = (box_task.random_environment(rng) for _ in range(3))
    write_environment(tmp_path / "env.json", first)
    settings = LearnerSettings(
        demos=tmp_path / "demos",
        robot=ROBOT,
        environment=tmp_path / "env.json",
        progress=False,
        queries_per_environment=2,
    )
    stop = bus.StopFlag()
    service = threading.Thread(
        target=run_learner, args=(production.options("learner"), settings, stop), daemon=True
    )
    service.start()
    key = f"pft/{ROBOT}/tube"
    try:
        with production.sessions(("executor", ROBOT), ("operator", ROBOT), ("robot", ROBOT)) as (
            executor,
            operator,
            robot,
        ):
            assert bus.wait_alive(operator, ROBOT, ["learner"], timeout=120.0) == set()
            tubes = Inbox(operator, key)
            # the current tube, as often as asked: it costs no computation
            current = replies(executor, key)
            assert len(current) == 1 and current[0][0] == "ok"
            for _ in range(3):
                assert replies(executor, key) == current
            # nobody else reaches the learner, with or without an environment
            other_scene = environment_to_json(second)
            for other in (operator, robot):
                assert replies(other, key) == []
                assert replies(other, key, other_scene) == []
            # two tubes for other environments, then a refusal that says why
            for _ in range(2):
                assert [kind for kind, _ in replies(executor, key, other_scene)] == ["ok"]
            refusal = replies(executor, key, other_scene)
            assert refusal == [
                (
                    "err",
                    "query refused: the 2 tube computations of queries for this environment are "
                    "spent; ask again after the next environment",
                )
            ]
            assert replies(executor, key) == current  # the current tube still comes
            # a new environment: re-made, published, and two computations more
            operator.put(f"pft/{ROBOT}/environment", environment_to_json(third))
            deadline = time.monotonic() + 60.0
            while not tubes.got():
                assert time.monotonic() < deadline, "no tube for the new environment"
                time.sleep(0.05)
            assert replies(executor, key) == [("ok", tubes.got()[0])]
            assert [kind for kind, _ in replies(executor, key, other_scene)] == ["ok"]
    finally:
        stop.set()
        service.join(timeout=20.0)
    assert not service.is_alive()


# ---- the real processes under the production set


@pytest.mark.slow
def test_the_system_runs_under_the_production_set(
    certs: Path, tmp_path: Path, procs: Processes
) -> None:
    """pft router (the committed router.json5), learner, sim and executor over mutual TLS.

    The rules leave nothing the running system needs out: the executor gets the learner's tube,
    the robot's states and commands it, the operator sees every token, statuses and commands.
    """
    from learner.io.environment_file import write_environment
    from pft import codec
    from pft.launcher import pft_command
    from pft.sim import box_task

    box_task.write_set(tmp_path / "demos", 5, seed=1)
    write_environment(tmp_path / "env.json", box_task.random_environment(np.random.default_rng(5)))
    port = bus.free_tcp_port()
    router = tmp_path / "router.json5"
    text = (DEPLOY / "router.json5").read_text().replace("/etc/pft/certs", str(certs / "router"))
    router.write_text(text)
    configs = Deployment(port, tmp_path, certs)
    procs.start(
        "router",
        pft_command("router", "--config", str(router), "--listen", f"tls/127.0.0.1:{port}"),
    )

    def client(command: str, role: str, *args: str) -> list[str]:
        config = str(configs.options(role).config_file)
        flags = [
            "--config",
            config,
            "--connect",
            f"tls/localhost:{port}",
            "--connect-timeout",
            "60",
        ]
        return pft_command(command, *flags, *args)

    env = str(tmp_path / "env.json")
    procs.start("learner", client("learner", "learner", "--demos", str(tmp_path / "demos"),
                                  "--environment", env, "--no-progress"))  # fmt: skip
    procs.start("sim", client("sim", "robot", "--environment", env))
    procs.start("executor", client("executor", "executor"))
    deadline = time.monotonic() + 60.0
    while True:  # the router's port opens once its process has imported Zenoh
        try:
            operator = bus.open_session(configs.options("operator"))
            break
        except bus.BusConfigError:
            assert time.monotonic() < deadline, procs.tails()
            time.sleep(0.5)
    with operator:
        statuses = Inbox(operator, f"pft/{ROBOT}/status")
        commands = Inbox(operator, f"pft/{ROBOT}/command")
        everyone = ["learner", "executor", "robot", "router"]
        assert bus.wait_alive(operator, ROBOT, everyone, timeout=180.0) == set(), procs.tails()

        def tracking() -> bool:
            for raw in statuses.got()[-20:]:
                assert isinstance(raw, bytes)
                msg = codec.decode_status(raw)
                if msg.status.tube_id and msg.extra.get("learner_alive") and commands.got():
                    return msg.extra.get("tubes_rejected") == 0
            return False

        procs.wait_for(tracking, 180.0, "a status following the learner's tube, and commands")
    for name in ("executor", "sim", "learner", "router"):  # each exits cleanly on SIGTERM
        assert procs.stop(name).code == 0, name


# ---- the admin space


def _router_zid(session: zenoh.Session) -> str:
    return str(session.info.routers_zid()[0])


def _admin_replies(session: zenoh.Session) -> list[str]:
    zid = _router_zid(session)
    return [str(r.ok.key_expr) for r in session.get(f"@/{zid}/**", timeout=2.0) if r.ok]


def test_admin_space_is_off(certs: Path, production: Deployment, tmp_path: Path) -> None:
    """Nobody reads the router's admin space: refused by the rules, and off besides."""
    with production.sessions(("operator", ROBOT)) as (operator,):
        assert _admin_replies(operator) == []
    # without the access control, the admin space as set (off) still answers nothing ...
    config = acl.router_config(ROBOTS, certs=str(certs / "router"))
    config["access_control"]["enabled"] = False
    text = acl.render(config, ROBOTS)
    with deployment(certs, tmp_path / "no_acl", text) as dep:
        with dep.sessions(("operator", ROBOT)) as (operator,):
            assert _admin_replies(operator) == []
    # ... and Zenoh's admin space, when on, would answer (so the checks above can see it)
    config["adminspace"] = {"enabled": True, "permissions": {"read": True, "write": False}}
    with deployment(certs, tmp_path / "admin_on", acl.render(config, ROBOTS)) as dep:
        with dep.sessions(("operator", ROBOT)) as (operator,):
            assert _admin_replies(operator) != []


# ---- who may connect at all


def test_no_certificate_no_connection(production: Deployment) -> None:
    path = production.configs / "nocert.json5"
    text = production.options("learner").config_file.read_text()  # type: ignore[union-attr]
    lines = [ln for ln in text.splitlines() if "connect_private_key" not in ln]
    lines = [ln for ln in lines if "connect_certificate" not in ln]
    path.write_text("\n".join(lines).replace("enable_mtls: true", "enable_mtls: false"))
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(
            bus.BusOptions(
                config_file=path, connect=(f"tls/localhost:{production.port}",), connect_timeout=0
            )
        )


def test_certificate_of_another_ca_no_connection(production: Deployment, tmp_path: Path) -> None:
    foreign = tmp_path / "foreign"
    subprocess.run(
        ["bash", str(DEPLOY / "make-certs.sh"), str(foreign)], check=True, capture_output=True
    )
    text = (DEPLOY / "learner.json5").read_text().replace("/etc/pft/certs", str(foreign / ROBOT))
    # trusts the right CA, but shows a certificate of the foreign one named learner.athlete
    text = text.replace(f"{foreign / ROBOT}/ca.pem", f"{production.certs / ROBOT}/ca.pem")
    path = tmp_path / "impostor.json5"
    path.write_text(text)
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(
            bus.BusOptions(
                config_file=path, connect=(f"tls/localhost:{production.port}",), connect_timeout=0
            )
        )


def test_server_certificate_is_no_client_certificate(
    production: Deployment, tmp_path: Path
) -> None:
    """The router's certificate (server use only) does not open a client session."""
    text = (DEPLOY / "learner.json5").read_text().replace("/etc/pft/certs", str(production.certs))
    text = text.replace("learner.key", "router/router.key").replace(
        "learner.pem", "router/router.pem"
    )
    text = text.replace(f"{production.certs}/ca.pem", f"{production.certs}/router/ca.pem")
    path = tmp_path / "router_as_client.json5"
    path.write_text(text)
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(
            bus.BusOptions(
                config_file=path, connect=(f"tls/localhost:{production.port}",), connect_timeout=0
            )
        )


def test_client_certificate_is_no_server_certificate(certs: Path, tmp_path: Path) -> None:
    """A router showing a role's certificate (client use only) is refused by every client."""
    text = _router(False, certs)
    text = text.replace(f"{certs}/router/router.key", f"{certs}/{ROBOT}/learner.key")
    text = text.replace(f"{certs}/router/router.pem", f"{certs}/{ROBOT}/learner.pem")
    with deployment(certs, tmp_path, text) as dep:
        # the client does not check the router's name here, so only the certificate's use counts
        options = dep.options("executor")
        path = tmp_path / "no_name_check.json5"
        text = options.config_file.read_text()  # type: ignore[union-attr]
        path.write_text(
            text.replace("verify_name_on_connect: true", "verify_name_on_connect: false")
        )
        with pytest.raises(bus.BusConfigError, match="cannot open the session"):
            bus.open_session(replace(options, config_file=path))


def test_plain_tcp_no_connection(production: Deployment) -> None:
    with pytest.raises(bus.BusConfigError, match="cannot open the session"):
        bus.open_session(
            bus.BusOptions(
                mode="client", connect=(f"tcp/127.0.0.1:{production.port}",), multicast=False
            )
        )
