"""The access-control generator (pft.bus.acl, pft acl) and the committed router files it made.

What the rules let through on a real router is tests/system/test_secure.py; here: the shape of
the rules (concrete keys of one robot, each role its own token, the test-rig keys only in the
test-rig set), the committed files being the generator's output, and the command's mistakes.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest
import zenoh

from pft.bus import acl
from pft.bus.errors import BusConfigError
from pft.cli import main

ROOT = Path(__file__).resolve().parents[1]
SECURE = ROOT / "deploy" / "secure"
COMMITTED = {"router.json5": False, "router-test-rig.json5": True}
"""Committed router file -> whether it is the test-rig set; both made for ``athlete``."""


def rules_of(config: dict, subject: str) -> list[dict]:
    """The rules of the policy of ``subject``."""
    by_id = {r["id"]: r for r in config["rules"]}
    (policy,) = [p for p in config["policies"] if p["subjects"] == [subject]]
    return [by_id[i] for i in policy["rules"]]


def keys_of(
    config: dict, subject: str, flow: str = "ingress", message: str | None = None
) -> set[str]:
    return {
        k
        for r in rules_of(config, subject)
        if flow in r["flows"] and (message is None or message in r["messages"])
        for k in r["key_exprs"]
    }


@pytest.mark.parametrize("name", COMMITTED)
def test_committed_router_files_are_the_generators_output(name: str) -> None:
    test_rig = COMMITTED[name]
    flag = "--test-rig " if test_rig else ""
    expected = acl.render_router(["athlete"], test_rig=test_rig)
    assert (SECURE / name).read_text() == expected, (
        f"deploy/secure/{name} is not what `pft acl {flag}athlete` makes; "
        f"make it again: pft acl {flag}athlete -o deploy/secure/{name}"
    )


@pytest.mark.parametrize("test_rig", [False, True])
def test_zenoh_reads_the_rendered_configuration(tmp_path: Path, test_rig: bool) -> None:
    path = tmp_path / "router.json5"
    path.write_text(acl.render_router(["athlete", "ur5"], test_rig=test_rig))
    config = zenoh.Config.from_file(str(path))
    got = json.loads(config.get_json("access_control"))
    assert got["default_permission"] == "deny" and got["enabled"] is True
    assert len(got["subjects"]) == 8 and len(got["policies"]) == 8
    assert json.loads(config.get_json("adminspace")) == acl.ADMINSPACE


def test_deny_by_default_and_admin_space_off() -> None:
    config = acl.router_config(["athlete"])
    assert config["access_control"]["default_permission"] == "deny"
    assert config["adminspace"] == {
        "enabled": False,
        "permissions": {"read": False, "write": False},
    }
    assert all(r["permission"] == "allow" for r in config["access_control"]["rules"])
    assert config["transport"]["link"]["protocols"] == ["tls"]
    assert config["transport"]["link"]["tls"]["enable_mtls"] is True


def test_a_subject_per_role_and_robot_named_by_its_certificate() -> None:
    config = acl.access_control(["athlete", "ur5"])
    cns = [s["cert_common_names"] for s in config["subjects"]]
    assert cns == [[f"{role}.{robot}"] for robot in ("athlete", "ur5") for role in acl.ACL_ROLES]
    assert [s["id"] for s in config["subjects"]] == [p["id"] for p in config["policies"]]
    assert len({r["id"] for r in config["rules"]}) == len(config["rules"])


@pytest.mark.parametrize("test_rig", [False, True])
def test_every_key_is_a_concrete_key_of_the_subjects_robot(test_rig: bool) -> None:
    config = acl.access_control(["athlete", "ur5"], test_rig=test_rig)
    for subject in config["subjects"]:
        role, robot = subject["id"].split(".")
        for flow in ("ingress", "egress"):
            for key in keys_of(config, subject["id"], flow):
                assert "**" not in key
                assert key.startswith((f"pft/{robot}/", f"pft/alive/{robot}/")), (subject, key)
                # the only wildcard: the operator's and the egress rule's tokens of its robot
                if "*" in key:
                    assert key == f"pft/alive/{robot}/*"
                    assert flow == "egress" or role == "operator"


def test_each_role_declares_only_its_own_token() -> None:
    config = acl.access_control(["athlete", "ur5"], test_rig=True)
    for subject in config["subjects"]:
        role, robot = subject["id"].split(".")
        tokens = keys_of(config, subject["id"], message="liveliness_token")
        assert tokens == {f"pft/alive/{robot}/{role}"}


def test_only_the_executor_queries_and_only_the_learner_answers_for_a_tube() -> None:
    config = acl.access_control(["athlete"], test_rig=True)
    askers = {
        s["id"]
        for s in config["subjects"]
        if "pft/athlete/tube" in keys_of(config, s["id"], message="query")
    }
    servers = {
        s["id"]
        for s in config["subjects"]
        if "pft/athlete/tube" in keys_of(config, s["id"], message="declare_queryable")
    }
    assert (askers, servers) == ({"executor.athlete"}, {"learner.athlete"})


def test_one_writer_per_production_topic() -> None:
    config = acl.access_control(["athlete"])
    writers = {
        topic: sorted(
            s["id"]
            for s in config["subjects"]
            if f"pft/athlete/{topic}" in keys_of(config, s["id"], message="put")
        )
        for topic in acl.PRODUCTION_TOPICS
    }
    assert writers == {
        "tube": ["learner.athlete"],
        "environment": ["operator.athlete"],
        "state": ["robot.athlete"],
        "command": ["executor.athlete"],
        "status": ["executor.athlete"],
    }


def test_the_test_rig_keys_only_in_the_test_rig_set() -> None:
    production = json.dumps(acl.router_config(["athlete", "ur5"]))
    rig = json.dumps(acl.router_config(["athlete", "ur5"], test_rig=True))
    for topic in acl.TEST_RIG_TOPICS:
        for robot in ("athlete", "ur5"):
            assert f"pft/{robot}/{topic}" not in production
            assert f"pft/{robot}/{topic}" in rig
    # and the test-rig set is the production set plus its own rules
    small = acl.access_control(["athlete"])
    big = acl.access_control(["athlete"], test_rig=True)
    ids = {r["id"] for r in big["rules"]}
    assert {r["id"] for r in small["rules"]} <= ids
    added = [r for r in big["rules"] if r["id"] not in {x["id"] for x in small["rules"]}]
    assert all(r["id"].endswith("_rig") for r in added)


def test_generator_mistakes_are_named() -> None:
    with pytest.raises(BusConfigError, match="no robot given"):
        acl.access_control([])
    with pytest.raises(BusConfigError, match="'ur5' given twice"):
        acl.access_control(["ur5", "ur5"])
    with pytest.raises(BusConfigError, match="invalid robot name 'a/b'"):
        acl.access_control(["a/b"])
    with pytest.raises(BusConfigError, match="unknown role 'router'"):
        acl.common_name("router", "ur5")
    assert acl.common_name("robot", "ur5") == "robot.ur5"


def test_pft_acl_prints_writes_and_checks(tmp_path: Path, capsys: pytest.CaptureFixture) -> None:
    assert main(["acl", "athlete"]) == 0
    assert capsys.readouterr().out == (SECURE / "router.json5").read_text()
    out = tmp_path / "router.json5"
    assert main(["acl", "--test-rig", "athlete", "ur5", "-o", str(out)]) == 0
    assert out.read_text() == acl.render_router(["athlete", "ur5"], test_rig=True)
    assert main(["acl", "--test-rig", "athlete", "ur5", "--check", str(out)]) == 0
    # a robot more, or the production set, is not that file: status 1 and where it differs
    assert main(["acl", "--test-rig", "athlete", "ur5", "panda", "--check", str(out)]) == 1
    err = capsys.readouterr().err
    assert f"{out} differs from `pft acl --test-rig athlete ur5 panda`: line 4" in err
    assert main(["acl", "athlete", "ur5", "--check", str(out)]) == 1


def test_pft_acl_takes_a_robot_file_for_its_name(tmp_path: Path) -> None:
    robot_file = ROOT / "robot_models" / "robots" / "ur5.toml"
    out = tmp_path / "router.json5"
    assert main(["acl", str(robot_file), "--listen", "tls/10.0.0.1:7447", "-o", str(out)]) == 0
    assert out.read_text() == acl.render_router(["ur5"], listen="tls/10.0.0.1:7447")


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["acl", "bad/name"], "--robot: not a robot file"),
        (["acl", "two words"], "invalid robot name 'two words'"),
        (["acl", "a", "a"], "robot 'a' given twice"),
        (["acl", "a", "--listen", "tcp/0.0.0.0:7447"], "listens on tls/ADDRESS only"),
        (["acl", "a", "--check", "/nonexistent/router.json5"], "cannot read"),
        (["acl", "a", "-o", "/nonexistent/dir/router.json5"], "cannot write"),
    ],
)
def test_pft_acl_mistakes_are_one_line(
    argv: list[str], message: str, capsys: pytest.CaptureFixture
) -> None:
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert err.startswith("pft acl: error: ") and message in err and err.count("\n") == 1
