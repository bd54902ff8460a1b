"""The systemd units of deploy/systemd: rated "OK" or better by ``systemd-analyze security``.

``systemd-analyze security --offline=true UNIT`` rates a unit file on its own (no running
systemd): 0 is the most sandboxed, 10 the least; up to 4.9 reads "OK" or better. Each unit
must be at most 4.9, and no directive of it may be unknown to systemd (a misspelt one would
be ignored, and the sandbox would be weaker than it reads).
"""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

UNITS = sorted((Path(__file__).resolve().parents[1] / "deploy" / "systemd").glob("*.service"))
WORST: float = 4.9
"""The highest exposure still rated "OK"."""
_LEVEL = re.compile(r"Overall exposure level for (\S+): (\d+\.\d+) (\w+)")


def _analyze(unit: Path, cwd: Path) -> subprocess.CompletedProcess[str]:
    if shutil.which("systemd-analyze") is None:
        pytest.fail("this test needs systemd-analyze (apt-get install -y systemd)")
    return subprocess.run(
        ["systemd-analyze", "security", "--offline=true", "--no-pager", str(unit)],
        capture_output=True,
        text=True,
        cwd=cwd,
        timeout=120,
    )


def test_the_four_units() -> None:
    assert [u.name for u in UNITS] == [
        "pft-executor.service",
        "pft-learner.service",
        "pft-router.service",
        "pft-sim.service",
    ]


@pytest.mark.parametrize("unit", UNITS, ids=[u.stem for u in UNITS])
def test_unit_is_rated_ok(unit: Path, tmp_path: Path) -> None:
    done = _analyze(unit, tmp_path)
    match = _LEVEL.search(done.stdout)
    assert match is not None, f"no exposure level in: {done.stdout[-500:]} {done.stderr[-500:]}"
    name, level, rating = match.group(1), float(match.group(2)), match.group(3)
    assert name == unit.name
    failed = [ln.strip() for ln in done.stdout.splitlines() if ln.lstrip().startswith("✗")]
    assert level <= WORST, f"{unit.name}: {level} {rating}; open: " + "; ".join(failed)
    assert rating in {"OK", "SAFE", "PERFECT"}


@pytest.mark.parametrize("unit", UNITS, ids=[u.stem for u in UNITS])
def test_unit_has_no_unknown_directive(unit: Path, tmp_path: Path) -> None:
    done = _analyze(unit, tmp_path)
    complaints = [
        ln
        for ln in done.stderr.splitlines()
        if "Unknown" in ln or "ignoring" in ln or "Failed to parse" in ln
    ]
    assert complaints == []


@pytest.mark.parametrize("unit", UNITS, ids=[u.stem for u in UNITS])
def test_unit_runs_as_pft_without_capabilities(unit: Path) -> None:
    lines = set(unit.read_text().splitlines())
    assert {"User=pft", "Group=pft", "NoNewPrivileges=yes", "CapabilityBoundingSet="} <= lines
    assert "AmbientCapabilities=" in lines and "ProtectSystem=strict" in lines
