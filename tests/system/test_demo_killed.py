"""A ``pft demo`` killed by SIGKILL takes its learner, simulator and executor with it
(:mod:`pft.parent`): nothing of it is left running to load the machine."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest


def processes_naming(text: str) -> list[int]:
    """Ids of the running processes whose command line contains ``text``."""
    found = []
    for cmdline in Path("/proc").glob("[0-9]*/cmdline"):
        try:
            if text in cmdline.read_bytes().decode(errors="replace"):
                found.append(int(cmdline.parent.name))
        except OSError:
            continue
    return found


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="prctl is Linux's")
def test_the_services_of_a_killed_demo_stop_with_it(tmp_path):
    out = tmp_path / "demo_out"
    demo = subprocess.Popen(
        [sys.executable, "-m", "pft", "demo", "--out", str(out), "--no-progress", "--no-record"],
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )
    try:
        assert demo.stdout is not None
        for line in demo.stdout:
            if line.startswith("demo: bus on "):
                break
        deadline = time.monotonic() + 60.0
        while len(processes_naming(str(out))) < 3 and time.monotonic() < deadline:
            time.sleep(0.1)  # the sim's and the learner's command lines name the folder
        children = [p for p in processes_naming(str(out)) if p != demo.pid]
        assert len(children) >= 2, children
    finally:
        os.kill(demo.pid, signal.SIGKILL)
        demo.wait()
    # SIGTERM at once, and each stops cleanly within 2 s (without it they went on until their
    # bus link timed out, or for good)
    killed = time.monotonic()
    while time.monotonic() < killed + 5.0 and processes_naming(str(out)):
        time.sleep(0.05)
    assert processes_naming(str(out)) == []
    print(f"FIGURE killed demo: its services gone {time.monotonic() - killed:.2f} s after")
