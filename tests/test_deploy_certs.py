"""deploy/secure/make-certs.sh, run for real with openssl: layout, modes, usages, refusals.

Whether the certificates open (or fail to open) TLS sessions with the router is
tests/system/test_secure.py; here: what the script writes and what it refuses to write.
"""

from __future__ import annotations

import os
import shutil
import stat
import subprocess
from pathlib import Path

import pytest

SCRIPT = Path(__file__).resolve().parents[1] / "deploy" / "secure" / "make-certs.sh"
ROLES = ("learner", "executor", "robot", "operator")


def make_certs(*args: str | Path, env: dict[str, str] | None = None) -> subprocess.CompletedProcess:
    if shutil.which("openssl") is None:
        pytest.fail("this test needs openssl (apt-get install -y openssl)")
    return subprocess.run(
        ["bash", str(SCRIPT), *map(str, args)],
        capture_output=True,
        text=True,
        env=env,
        timeout=120,
    )


def mode(path: Path) -> int:
    return stat.S_IMODE(path.stat().st_mode)


def openssl(*args: str | Path) -> str:
    done = subprocess.run(["openssl", *map(str, args)], capture_output=True, text=True)
    return done.stdout + done.stderr


def extension(cert: Path, name: str) -> str:
    return openssl("x509", "-in", cert, "-noout", "-ext", name)


def subject(cert: Path) -> str:
    out = openssl("x509", "-in", cert, "-noout", "-subject", "-nameopt", "RFC2253").strip()
    return out.removeprefix("subject=")


def verifies(ca: Path, cert: Path, purpose: str) -> bool:
    out = openssl("verify", "-CAfile", ca, "-purpose", purpose, cert)
    return out.strip().endswith(": OK")


def snapshot(root: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(root)): p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()
    }


@pytest.fixture(scope="module")
def made(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("certs") / "out"
    done = make_certs(out, "--robot", "athlete", "--robot", "ur5", "DNS:router.pft.lan")
    assert done.returncode == 0, done.stderr
    return out


def test_layout_and_modes(made: Path) -> None:
    files = {str(p.relative_to(made)) for p in made.rglob("*") if p.is_file()}
    expected = {"ca/ca.key", "ca/ca.pem", "router/ca.pem", "router/router.pem", "router/router.key"}
    for robot in ("athlete", "ur5"):
        expected |= {f"{robot}/ca.pem"} | {
            f"{robot}/{r}.{x}" for r in ROLES for x in ("pem", "key")
        }
    assert files == expected
    for path in made.rglob("*"):
        if path.is_dir():
            assert mode(path) == 0o700, path
        elif path.suffix == ".key":
            assert mode(path) == 0o600, path
        else:
            assert mode(path) == 0o644, path


def test_the_ca_key_is_only_in_its_own_folder(made: Path) -> None:
    assert [p.relative_to(made) for p in made.rglob("ca.key")] == [Path("ca/ca.key")]
    for folder in ("router", "athlete", "ur5"):
        assert (made / folder / "ca.pem").read_bytes() == (made / "ca" / "ca.pem").read_bytes()


def test_router_certificate_is_for_servers_only(made: Path) -> None:
    cert = made / "router" / "router.pem"
    assert subject(cert) == "CN=router,O=pft"
    assert "TLS Web Server Authentication" in extension(cert, "extendedKeyUsage")
    assert "Client" not in extension(cert, "extendedKeyUsage")
    sans = extension(cert, "subjectAltName")
    assert "DNS:localhost" in sans and "IP Address:127.0.0.1" in sans
    assert "DNS:router.pft.lan" in sans
    ca = made / "ca" / "ca.pem"
    assert verifies(ca, cert, "sslserver") and not verifies(ca, cert, "sslclient")


@pytest.mark.parametrize("robot", ["athlete", "ur5"])
@pytest.mark.parametrize("role", ROLES)
def test_role_certificates_are_for_clients_only(made: Path, role: str, robot: str) -> None:
    cert = made / robot / f"{role}.pem"
    assert subject(cert) == f"CN={role}.{robot},O=pft"
    assert "TLS Web Client Authentication" in extension(cert, "extendedKeyUsage")
    assert "Server" not in extension(cert, "extendedKeyUsage")
    ca = made / "ca" / "ca.pem"
    assert verifies(ca, cert, "sslclient") and not verifies(ca, cert, "sslserver")


def test_ca_certificate_signs_only_certificates(made: Path) -> None:
    ca = made / "ca" / "ca.pem"
    assert "CA:TRUE" in extension(ca, "basicConstraints")
    usage = extension(ca, "keyUsage")
    assert "Certificate Sign" in usage and "Digital Signature" not in usage


def test_refuses_to_overwrite_without_force(made: Path) -> None:
    before = snapshot(made)
    done = make_certs(made, "--robot", "athlete")
    assert done.returncode == 1
    assert "refusing to overwrite" in done.stderr and "use --force" in done.stderr
    assert str(made / "athlete" / "executor.key") in done.stderr
    assert snapshot(made) == before


def test_force_rewrites_keys_0600_and_keeps_the_ca(tmp_path: Path) -> None:
    out = tmp_path / "out"
    assert make_certs(out).returncode == 0  # default: the router and athlete
    key = out / "athlete" / "robot.key"
    key.chmod(0o644)  # loosened by hand: a rewrite must not keep this mode
    old_key, old_ca = key.read_bytes(), (out / "ca" / "ca.pem").read_bytes()
    done = make_certs(out, "--force")
    assert done.returncode == 0, done.stderr
    assert "using the CA of" in done.stdout
    assert mode(key) == 0o600 and key.read_bytes() != old_key
    assert (out / "ca" / "ca.pem").read_bytes() == old_ca
    assert verifies(out / "ca" / "ca.pem", out / "athlete" / "robot.pem", "sslclient")


def test_keys_are_0600_before_any_content(tmp_path: Path) -> None:
    """Every key file openssl writes into already exists, empty, with mode 0600."""
    wrapper = tmp_path / "bin" / "openssl"
    wrapper.parent.mkdir()
    log = tmp_path / "modes.log"
    real = shutil.which("openssl")
    wrapper.write_text(
        "#!/usr/bin/env bash\n"
        'if [[ "$1" == genpkey ]]; then\n'
        "  for ((i = 1; i <= $#; i++)); do\n"
        '    if [[ "${!i}" == -out ]]; then j=$((i + 1)); f="${!j}";\n'
        f'      echo "$(stat -c \'%a %s\' "$f" 2>/dev/null || echo missing)" >> {log}; fi\n'
        "  done\n"
        "fi\n"
        f'exec {real} "$@"\n'
    )
    wrapper.chmod(0o755)
    env = dict(os.environ, PATH=f"{wrapper.parent}:{os.environ['PATH']}")
    out = tmp_path / "out"
    assert make_certs(out, env=env).returncode == 0
    (out / "athlete" / "learner.key").chmod(0o644)
    assert make_certs(out, "--force", env=env).returncode == 0
    seen = log.read_text().splitlines()
    # the CA, the router and four roles; then the router and four roles again
    assert seen == ["600 0"] * (1 + 1 + 4 + 1 + 4)


def test_ca_dir_elsewhere_and_a_robot_added_later(tmp_path: Path) -> None:
    out, ca = tmp_path / "out", tmp_path / "offline" / "ca"
    assert make_certs(out, "--ca-dir", ca).returncode == 0
    assert sorted(p.name for p in ca.iterdir()) == ["ca.key", "ca.pem"]
    assert not list(out.rglob("ca.key"))
    router = snapshot(out / "router")
    done = make_certs(out, "--ca-dir", ca, "--no-router", "--robot", "panda")
    assert done.returncode == 0, done.stderr
    assert snapshot(out / "router") == router
    assert verifies(ca / "ca.pem", out / "panda" / "executor.pem", "sslclient")
    assert subject(out / "panda" / "executor.pem") == "CN=executor.panda,O=pft"


def test_half_a_ca_is_refused(tmp_path: Path) -> None:
    ca = tmp_path / "ca"
    ca.mkdir()
    (ca / "ca.key").write_text("")
    done = make_certs(tmp_path / "out", "--ca-dir", ca)
    assert done.returncode == 1 and "holds only one of ca.key and ca.pem" in done.stderr
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize(
    ("args", "message"),
    [
        ((), "missing OUT_DIR"),
        (("--robot", "a/b", "OUT"), "--robot 'a/b': use letters, digits, '_' or '-'"),
        (("--robot", "router", "OUT"), "--robot 'router': reserved"),
        (("--robot", "x", "--robot", "x", "OUT"), "--robot 'x' given twice"),
        (("--days", "0", "OUT"), "--days: expected a positive whole number"),
        (("--colour", "OUT"), "unknown option --colour"),
        (("OUT", "router.lan"), "EXTRA_SAN 'router.lan': expected DNS:NAME or IP:ADDRESS"),
    ],
)
def test_mistakes_are_one_line(tmp_path: Path, args: tuple[str, ...], message: str) -> None:
    argv = [str(tmp_path / a) if a == "OUT" else a for a in args]
    done = make_certs(*argv)
    assert done.returncode == 1
    assert done.stderr == f"make-certs.sh: {message}" + done.stderr.split(message, 1)[1]
    assert done.stderr.count("\n") == 1
    assert not (tmp_path / "OUT").exists()
