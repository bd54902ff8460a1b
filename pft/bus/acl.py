"""The access control of the secured router: rules per role and per robot, made from a list.

The router of ``deploy/secure/`` reads the common name (CN) of each client's certificate. A
certificate names one role of one robot, ``<role>.<robot>`` (:func:`common_name`; e.g.
``executor.athlete``), and its subject may use only the concrete keys of that robot,
``pft/<robot>/<topic>`` and ``pft/alive/<robot>/...``, for what its role does (:data:`GRANTS`):

- ``learner``: puts ``tube``, answers queries on ``tube``, listens to ``environment``;
- ``executor``: puts ``command`` and ``status``, listens to ``tube`` and ``state``, and is the
  only role that may query the learner for a tube; it watches the learner's token;
- ``robot``: puts ``state``, listens to ``command``;
- ``operator`` (perception, monitoring): puts ``environment``, listens to every production
  topic of its robot, watches every token of its robot;
- each role declares its own liveliness token ``pft/alive/<robot>/<role>`` and no other.

The test-rig keys (:data:`TEST_RIG_TOPICS`: ``disturb``, ``sim``, ``pause``) appear only in the
test-rig set (``test_rig=True``): the simulator puts and serves ``sim`` and listens to
``disturb``, the executor listens to ``pause``, the operator puts ``disturb`` and ``pause``,
listens to and queries ``sim``. Nothing else is allowed (``default_permission: "deny"``); in
particular no rule names ``@/**`` or a wildcard over robots, and the router's admin space is
off, set explicitly (:data:`ADMINSPACE`).

:func:`access_control` makes the ``access_control`` section for a list of robots,
:func:`router_config` the whole router configuration, :func:`render` its JSON5 text
(``pft acl``; ``deploy/secure/router.json5`` and ``router-test-rig.json5`` are its output and
a test keeps them so). Why: ``docs/security.md``.
"""

from __future__ import annotations

import json
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from typing import Any, Final

from pft.bus.errors import BusConfigError
from pft.bus.keys import PREFIX, Keys

ACL_ROLES: Final = ("learner", "executor", "robot", "operator")
"""The roles that hold a certificate of their own, one per robot."""

PRODUCTION_TOPICS: Final = ("tube", "environment", "state", "command", "status")
"""The topics of ``pft/<robot>/`` in the production rule set."""

TEST_RIG_TOPICS: Final = ("disturb", "sim", "pause")
"""The topics of a test rig (pushes, the simulator's facts, the pause), in the test set only."""

MESSAGES: Final = (
    "put",
    "delete",
    "query",
    "reply",
    "declare_subscriber",
    "declare_queryable",
    "liveliness_token",
    "liveliness_query",
    "declare_liveliness_subscriber",
)
"""Every message kind Zenoh's access control filters."""

ADMINSPACE: Final[dict[str, Any]] = {
    "enabled": False,
    "permissions": {"read": False, "write": False},
}
"""The router's admin space (``@/<zid>/router/**``): off, neither readable nor writable."""

CERTS_DIR: Final = "/etc/pft/certs"
"""Where the deployed router reads ``ca.pem``, ``router.pem`` and ``router.key``."""

LISTEN: Final = "tls/0.0.0.0:7447"
"""The deployed router's endpoint."""


@dataclass(frozen=True)
class Grant:
    """What one role may send to the router, on which keys of its robot.

    Attributes:
        name: the grant's name in the rule's id, ``<robot>.<role>.<name>``.
        messages: message kinds of :data:`MESSAGES` (ingress: sent by the role).
        keys: key templates with ``{robot}``, e.g. ``"pft/{robot}/tube"``.
        test_rig: the grant is part of the test-rig set only.
    """

    name: str
    messages: tuple[str, ...]
    keys: tuple[str, ...]
    test_rig: bool = False


def _topics(*names: str) -> tuple[str, ...]:
    return tuple(f"{PREFIX}/{{robot}}/{n}" for n in names)


def _alive(role: str) -> tuple[str, ...]:
    return (f"{PREFIX}/alive/{{robot}}/{role}",)


GRANTS: Final[dict[str, tuple[Grant, ...]]] = {
    "learner": (
        Grant("publish", ("put",), _topics("tube")),
        Grant("serve", ("declare_queryable", "reply"), _topics("tube")),
        Grant("listen", ("declare_subscriber",), _topics("environment")),
        Grant("alive", ("liveliness_token",), _alive("learner")),
    ),
    "executor": (
        Grant("publish", ("put",), _topics("command", "status")),
        Grant("listen", ("declare_subscriber",), _topics("tube", "state")),
        Grant("ask", ("query",), _topics("tube")),
        Grant("watch", ("declare_liveliness_subscriber", "liveliness_query"), _alive("learner")),
        Grant("alive", ("liveliness_token",), _alive("executor")),
        Grant("listen_rig", ("declare_subscriber",), _topics("pause"), test_rig=True),
    ),
    "robot": (
        Grant("publish", ("put",), _topics("state")),
        Grant("listen", ("declare_subscriber",), _topics("command")),
        Grant("alive", ("liveliness_token",), _alive("robot")),
        Grant("publish_rig", ("put", "declare_queryable", "reply"), _topics("sim"), test_rig=True),
        Grant("listen_rig", ("declare_subscriber",), _topics("disturb"), test_rig=True),
    ),
    "operator": (
        Grant("publish", ("put",), _topics("environment")),
        Grant("listen", ("declare_subscriber",), _topics(*PRODUCTION_TOPICS)),
        Grant("watch", ("declare_liveliness_subscriber", "liveliness_query"), _alive("*")),
        Grant("alive", ("liveliness_token",), _alive("operator")),
        Grant("publish_rig", ("put",), _topics("disturb", "pause"), test_rig=True),
        Grant("listen_rig", ("declare_subscriber",), _topics(*TEST_RIG_TOPICS), test_rig=True),
        Grant("ask_rig", ("query",), _topics("sim"), test_rig=True),
    ),
}
"""The ingress grants of each role of :data:`ACL_ROLES` (everything not granted is denied)."""

_ROBOT = re.compile(r"^[A-Za-z0-9_\-]+$")


def common_name(role: str, robot: str) -> str:
    """The certificate CN of ``role`` for ``robot``: ``<role>.<robot>``, e.g. ``robot.ur5``.

    Raises:
        BusConfigError: ``role`` is not one of :data:`ACL_ROLES` or ``robot`` is not a key
            chunk (``[A-Za-z0-9_-]+``).
    """
    if role not in ACL_ROLES:
        raise BusConfigError("access control", f"unknown role {role!r}; valid: {ACL_ROLES}")
    _check_robot(robot)
    return f"{role}.{robot}"


def _check_robot(robot: str) -> None:
    if not isinstance(robot, str) or not _ROBOT.match(robot):
        raise BusConfigError(
            "access control",
            f"invalid robot name {robot!r}; use letters, digits, '_' or '-'",
        )


def _checked(robots: Iterable[str]) -> list[str]:
    names = list(robots)
    if not names:
        raise BusConfigError("access control", "no robot given; name at least one")
    seen: set[str] = set()
    for name in names:
        _check_robot(name)
        if name in seen:
            raise BusConfigError("access control", f"robot {name!r} given twice")
        seen.add(name)
    return names


def egress_keys(robot: str, *, test_rig: bool = False) -> list[str]:
    """The keys of ``robot`` the router may send to that robot's subjects.

    ``pft/<robot>/<topic>`` of :data:`PRODUCTION_TOPICS` (and :data:`TEST_RIG_TOPICS` in the
    test-rig set) and ``pft/alive/<robot>/*``.
    """
    topics = PRODUCTION_TOPICS + (TEST_RIG_TOPICS if test_rig else ())
    keys = Keys(robot)
    return [f"{PREFIX}/{keys.robot}/{t}" for t in topics] + [keys.alive_all]


def access_control(robots: Sequence[str], *, test_rig: bool = False) -> dict[str, Any]:
    """The ``access_control`` section of the router for ``robots``.

    Args:
        robots: robot names (key chunks), each given once.
        test_rig: add the test-rig grants (:data:`TEST_RIG_TOPICS`).

    Returns:
        A JSON-able dict with ``enabled``, ``default_permission: "deny"``, ``rules``,
        ``subjects`` (one per role and robot, matched by :func:`common_name`) and
        ``policies`` (one per subject: its role's grants and the robot's egress rule).

    Raises:
        BusConfigError: no robot, a robot twice, or a name that is not a key chunk.
    """
    rules: list[dict[str, Any]] = []
    subjects: list[dict[str, Any]] = []
    policies: list[dict[str, Any]] = []
    for robot in _checked(robots):
        receive = f"{robot}.receive"
        rules.append(
            {
                "id": receive,
                "permission": "allow",
                "flows": ["egress"],
                "messages": list(MESSAGES),
                "key_exprs": egress_keys(robot, test_rig=test_rig),
            }
        )
        for role in ACL_ROLES:
            ids = [receive]
            for grant in GRANTS[role]:
                if grant.test_rig and not test_rig:
                    continue
                rule_id = f"{robot}.{role}.{grant.name}"
                rules.append(
                    {
                        "id": rule_id,
                        "permission": "allow",
                        "flows": ["ingress"],
                        "messages": list(grant.messages),
                        "key_exprs": [k.format(robot=robot) for k in grant.keys],
                    }
                )
                ids.append(rule_id)
            cn = common_name(role, robot)
            subjects.append({"id": cn, "cert_common_names": [cn]})
            policies.append({"id": cn, "rules": ids, "subjects": [cn]})
    return {
        "enabled": True,
        "default_permission": "deny",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    }


def router_config(
    robots: Sequence[str],
    *,
    test_rig: bool = False,
    listen: str = LISTEN,
    certs: str = CERTS_DIR,
) -> dict[str, Any]:
    """The whole configuration of the secured router for ``robots``.

    Router mode on ``listen`` only, no scouting, mutual TLS only (certificates in ``certs``),
    a 2.5 s lease, the admin space off (:data:`ADMINSPACE`) and :func:`access_control`.

    Raises:
        BusConfigError: as :func:`access_control`.
    """
    return {
        "mode": "router",
        "listen": {"endpoints": [listen]},
        "connect": {"endpoints": []},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {
            "link": {
                "protocols": ["tls"],
                "tls": {
                    "root_ca_certificate": f"{certs}/ca.pem",
                    "listen_private_key": f"{certs}/router.key",
                    "listen_certificate": f"{certs}/router.pem",
                    "enable_mtls": True,
                    "verify_name_on_connect": True,
                    "close_link_on_expiration": True,
                },
                "tx": {"lease": 2500, "keep_alive": 4},
            },
        },
        "adminspace": dict(ADMINSPACE, permissions=dict(ADMINSPACE["permissions"])),
        "access_control": access_control(robots, test_rig=test_rig),
    }


def _header(robots: Sequence[str], test_rig: bool) -> str:
    flag = " --test-rig" if test_rig else ""
    which = (
        "The TEST-RIG set: the production rules plus the test rig's keys (the simulator's sim,\n"
        "// the pushes on disturb, the pause); never for a real robot."
        if test_rig
        else "The production set: the test rig's keys (disturb, sim, pause) are refused."
    )
    return (
        "// pft, secured: the router (`pft router --config router.json5`).\n"
        f"// {which}\n"
        f"// Made by `pft acl{flag} {' '.join(robots)}`: do not edit; make it again, naming every\n"
        "// robot. Mutual TLS only: a client needs a certificate of the deployment's CA\n"
        "// (deploy/secure/make-certs.sh). Its CN `<role>.<robot>` is its subject: it may send\n"
        "// only what its role does, on its robot's concrete keys pft/<robot>/... (rules\n"
        "// <robot>.<role>.*), and receive its robot's keys (<robot>.receive); everything else\n"
        "// is denied. The admin space is off. Rules and reasons: docs/security.md.\n"
    )


def _key(name: str) -> str:
    return name if re.match(r"^[A-Za-z_][A-Za-z0-9_]*$", name) else json.dumps(name)


def _inline(value: Any) -> str:
    """``value`` as JSON5 on one line."""
    if isinstance(value, dict):
        if not value:
            return "{}"
        return "{ " + ", ".join(f"{_key(k)}: {_inline(v)}" for k, v in value.items()) + " }"
    if isinstance(value, list):
        return "[" + ", ".join(_inline(v) for v in value) + "]"
    return json.dumps(value)


def _json5(value: Any, indent: int, lead: int, width: int = 100) -> str:
    """``value`` as JSON5 at ``indent`` levels, after ``lead`` characters on its first line.

    On one line when it fits in ``width`` (with its trailing comma), else one member a line;
    keys unquoted where they are identifiers.
    """
    flat = _inline(value)
    if not isinstance(value, (dict, list)) or not value or lead + len(flat) + 1 <= width:
        return flat
    pad = "  " * indent
    if isinstance(value, dict):
        lines = []
        for key, item in value.items():
            head = f"{pad}  {_key(key)}: "
            lines.append(head + _json5(item, indent + 1, len(head), width) + ",")
        return "{\n" + "\n".join(lines) + f"\n{pad}}}"
    if all(not isinstance(v, (dict, list)) for v in value):  # scalars: fill the lines
        rows: list[str] = []
        for v in value:
            word = json.dumps(v) + ","
            if rows and len(rows[-1]) + 1 + len(word) <= width:
                rows[-1] += " " + word
            else:
                rows.append(f"{pad}  {word}")
        return "[\n" + "\n".join(rows) + f"\n{pad}]"
    items = [f"{pad}  {_json5(v, indent + 1, len(pad) + 2, width)}," for v in value]
    return "[\n" + "\n".join(items) + f"\n{pad}]"


def render(config: dict[str, Any], robots: Sequence[str], *, test_rig: bool = False) -> str:
    """The JSON5 text of a router configuration made by :func:`router_config`, with its header.

    Zenoh reads it as it reads any JSON5 configuration (``pft router --config FILE``).
    """
    return _header(robots, test_rig) + _json5(config, 0, 0) + "\n"


def render_router(
    robots: Sequence[str],
    *,
    test_rig: bool = False,
    listen: str = LISTEN,
    certs: str = CERTS_DIR,
) -> str:
    """:func:`render` of :func:`router_config`: the router file for ``robots``.

    Raises:
        BusConfigError: as :func:`access_control`.
    """
    config = router_config(robots, test_rig=test_rig, listen=listen, certs=certs)
    return render(config, robots, test_rig=test_rig)
