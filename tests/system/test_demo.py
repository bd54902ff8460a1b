"""The whole system: `pft demo` runs learner, simulated robot and executor as three processes
over an embedded Zenoh on loopback, pushes once, and must report success (the shared run of
``demo_run``, with ``--ros2``)."""

import json
from pathlib import Path

import pytest


@pytest.mark.slow
def test_demo_completes_the_task_and_recovers_the_push(demo_run):
    out = demo_run.out
    assert demo_run.returncode == 0, demo_run.stdout
    assert "result: SUCCESS" in demo_run.stdout
    report = json.loads((out / "report.json").read_text())
    assert report["schema"] == "pft.demo/1" and report["success"] is True
    assert all(report["checks"].values()), report["checks"]
    # the push threw the tool out of the tube and it came back
    push = report["push"]
    assert push["left_tube"] is True
    assert push["peak_mahalanobis"] > report["containment"]["boundary"]
    assert push["recovery_time_s"] is not None and push["recovery_time_s"] <= 5.0
    # the executor followed the tube while undisturbed, within every joint limit
    assert report["containment"]["inside_undisturbed"] >= 0.95
    assert report["limits"]["max_state_excess_rad"] <= 1e-6
    assert report["box_state"] == "platform"
    assert [p["role"] for p in report["processes"]] == ["learner", "robot", "executor"]
    for p in report["processes"]:
        assert p["exit_code"] == 0 and p["stop_time_s"] < 2.0
    for name in ("tube_path.png", "mahalanobis.png", "joints.png"):
        assert (out / name).stat().st_size > 10_000
    assert demo_run.wall < 60.0
    # no process left behind: nothing still runs with the demo's folder on its command line
    left = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if str(out) in cmdline.read_bytes().decode(errors="replace"):
                left.append(cmdline.parent.name)
        except OSError:
            continue
    assert left == []
