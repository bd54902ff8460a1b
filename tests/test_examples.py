"""The examples run as written: ``examples/python_api.py`` learns, reads and executes a tube."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from learner.io.environment_file import read_environment
from learner.io.tube_file import read_tube

ROOT = Path(__file__).resolve().parents[1]


def test_the_python_api_example_learns_reads_and_executes_a_tube(tmp_path: Path) -> None:
    """As the README says: ``.venv/bin/python examples/python_api.py OUT_DIR``."""
    out = tmp_path / "out"
    run = subprocess.run(
        [sys.executable, str(ROOT / "examples" / "python_api.py"), str(out)],
        capture_output=True, text=True, timeout=900, cwd=ROOT,
    )  # fmt: skip
    assert run.returncode == 0, run.stderr
    first, last = run.stdout.splitlines()[0], run.stdout.splitlines()[-1]
    tube = read_tube(out / "tube.json")
    assert first.startswith(f"tube {tube.id()}: {tube.n_steps} steps")
    assert tube.label == "box_to_platform" and tube.n_demonstrations == 5
    assert len(list((out / "demos" / "box_to_platform").glob("*.csv"))) == 5
    assert (out / "tube.png").stat().st_size > 10_000
    # executed to the end, the box on the platform, the tool inside the tube nearly throughout
    assert last.startswith("executed: done after ") and last.endswith("box platform"), last
    inside = float(last.split("inside the tube ")[1].split(" %")[0])
    assert inside > 95.0


@pytest.mark.parametrize("name", ["environment.json"])
def test_the_local_example_environment_is_valid_and_in_reach(name: str) -> None:
    from pft.sim import box_task

    path = ROOT / "deploy" / "local" / name
    env = read_environment(path)
    assert sorted(env.positions) == ["box", "platform"]
    assert box_task.in_reach(env, "athlete")
    assert json.loads(path.read_text()) == {k: v.tolist() for k, v in env.positions.items()}
