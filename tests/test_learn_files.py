"""Files cut short and sets gone bad, as ``pft learn`` and the learner service meet them.

- A demonstration CSV cut at a row boundary reads as a valid, shorter demonstration: ``pft
  learn`` reports it on stderr and learns; ``pft learn --strict`` refuses the set (status 2,
  no tube written). A file without its final line break is reported the same way; the
  demonstrations of the project's sets and of the LASA data set are not.
- The learner service serving one label of ``DEMOS/`` leaves out, with a warning, another set
  that cannot be read (a CSV cut mid-row) instead of stopping; the label it serves must be
  good.
"""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from learner.demonstration import Demonstration
from learner.demonstrators import sim2d
from learner.errors import DemonstrationError
from learner.io.demo_files import write_demonstration
from pft.cli import main
from pft.services.learner import MotionModels


@pytest.fixture
def demos(tmp_path: Path) -> Path:
    root = tmp_path / "demos"
    sim2d.write_set(root, "to_bin", 10, 51)
    sim2d.write_set(root, "left_one", 10, 52)
    return root


def reach_set(folder: Path, n: int = 10, samples: int = 101) -> list[Path]:
    """``n`` reaches from near (0, 0) to near (1, 1) in 2 s, minimum-jerk, ending at rest."""
    rng = np.random.default_rng(3)
    s = np.linspace(0.0, 1.0, samples)
    profile = 10 * s**3 - 15 * s**4 + 6 * s**5
    paths = []
    for k in range(n):
        start = rng.normal(0.0, 0.05, 2)
        goal = np.array([1.0, 1.0]) + rng.normal(0.0, 0.05, 2)
        demo = Demonstration(
            name=f"reach_{k:03d}",
            label="reach",
            t=2.0 * s,
            positions={"effector": start + profile[:, None] * (goal - start)},
            contact=np.zeros(samples, np.int8),
        )
        paths.append(folder / f"reach_{k:03d}.csv")
        write_demonstration(paths[-1], demo)
    return paths


def cut(path: Path, keep: float) -> None:
    """Keep the header and the first ``keep`` of the rows: a cut at a row boundary."""
    lines = path.read_text().splitlines(keepends=True)
    path.write_text("".join(lines[: 1 + int(keep * (len(lines) - 1))]))


def test_a_truncated_csv_is_reported_and_refused_with_strict(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    files = reach_set(tmp_path / "demos" / "reach")
    (tmp_path / "env.json").write_text("{}")
    cut(files[2], 0.3)  # far fewer samples and a far shorter time than the others
    files[8].write_bytes(files[8].read_bytes().rstrip(b"\n"))  # the last line break gone
    out = tmp_path / "tube.json"
    args = ["learn", str(files[0].parent), "--env", str(tmp_path / "env.json"), "-o", str(out)]
    assert main(args) == 0
    err = capsys.readouterr().err.splitlines()
    warnings = {
        line.split(": ")[2]: line for line in err if line.startswith("pft learn: warning: ")
    }
    assert sorted(warnings) == sorted(str(files[k]) for k in (2, 8)), err
    assert warnings[str(files[2])] == (
        f"pft learn: warning: {files[2]}: looks truncated: 30 samples and 0.58 s, against "
        "medians of 101 samples and 2 s in the others"
    )
    assert warnings[str(files[8])] == (
        f"pft learn: warning: {files[8]}: looks truncated: the file does not end with a line break"
    )
    assert out.exists()
    out.unlink()
    assert main([*args, "--strict"]) == 2
    err = capsys.readouterr().err
    assert f"{files[2]}: looks truncated: 30 samples" in err
    assert "(and 1 more); --strict refuses the set" in err
    assert not out.exists()
    # a set whose demonstrations all look alike passes --strict
    good = reach_set(tmp_path / "good" / "reach")
    args = ["learn", str(good[0].parent), "--env", str(tmp_path / "env.json"), "-o", str(out)]
    assert main([*args, "--strict"]) == 0
    assert "warning" not in capsys.readouterr().err


def test_a_bad_set_not_served_is_left_out(demos: Path, caplog: pytest.LogCaptureFixture) -> None:
    bad = sorted((demos / "left_one").glob("*.csv"))[2]
    text = bad.read_text()
    bad.write_text(text[: text.index("\n", len(text) // 2) + 8])  # cut in the middle of a row
    caplog.set_level(logging.WARNING, logger="pft.learner")
    models = MotionModels.learn(demos, progress=False, label="to_bin")
    assert models.labels == ["to_bin"]
    lines = [r.getMessage() for r in caplog.records]
    assert any(
        line.startswith("set left_one left out (not the one served, to_bin): ") and str(bad) in line
        for line in lines
    ), lines
    # the set served must be good, and without a label every set must be
    with pytest.raises(DemonstrationError, match="too few cells"):
        MotionModels.learn(demos, progress=False, label="left_one")
    with pytest.raises(DemonstrationError, match="too few cells"):
        MotionModels.learn(demos, progress=False)


def test_the_projects_sets_and_lasa_do_not_look_truncated(tmp_path: Path) -> None:
    from learner.io.demo_files import read_demo_set, truncation_warnings
    from learner.io.lasa import lasa_file, lasa_shapes, read_lasa
    from pft.sim import box_task

    for motion in sim2d.TABLE1_MOTIONS:
        sim2d.write_set(tmp_path / "sim2d", motion, 10, 51)
        assert truncation_warnings(read_demo_set(tmp_path / "sim2d" / motion)) == []
    box_task.write_set(tmp_path / "box", 5, 1)
    (folder,) = (tmp_path / "box").iterdir()
    assert truncation_warnings(read_demo_set(folder)) == []
    for shape in lasa_shapes():
        assert truncation_warnings(read_lasa(lasa_file(shape))) == [], shape
