"""``pft show-tube``: a tube drawn with its demonstrations, 2-D and 3-D, and its mistakes."""

import json
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from PIL import Image

from learner.demonstration import Environment
from learner.demonstrators import sim2d
from learner.io.demo_files import write_demonstration
from learner.io.tube_file import read_tube, write_tube
from learner.tube import Tube
from pft.cli import main as pft
from pft.figures import boundary, draw_tube_figure

ENV_2D = {"box": [2.0, 7.5], "bin": [7.5, 2.5], "x": [5.0, 5.0]}


@pytest.fixture(scope="module")
def learned(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """A 2-D to_bin set of the paper's simulator and the tube ``pft learn`` made from it."""
    root = tmp_path_factory.mktemp("show_tube")
    for demo in sim2d.generate("to_bin", 12, seed=1):
        write_demonstration(root / "demos" / "to_bin" / f"{demo.name}.csv", demo)
    (root / "env.json").write_text(json.dumps(ENV_2D))
    tube = root / "tube.json"
    assert pft(["learn", str(root / "demos" / "to_bin"), "--env", str(root / "env.json"),
                "-o", str(tube)]) == 0  # fmt: skip
    return {"root": root, "tube": tube, "demos": root / "demos"}


def tube_3d(n: int = 30) -> Tube:
    s = np.linspace(0.0, 1.0, n)[:, None]
    mean = np.array([0.5, 0.0, 0.4]) + s * np.array([0.0, 0.3, -0.2])
    contact = np.zeros(n, np.int8)
    contact[10:20] = 1
    return Tube(
        label="carry", dt=0.1, frame="world", mean=mean,
        covariance=np.repeat((1e-4 * np.eye(3))[None], n, axis=0), contact=contact,
        key_steps=[0, 10, 20, n - 1], variables=[],
        environment=Environment(positions={"box": mean[10], "platform": mean[19]}),
        n_demonstrations=5, created="2025-01-01T00:00:00.000Z",
    )  # fmt: skip


def legend(ax: Any) -> list[str]:
    return [t.get_text() for t in ax.get_legend().get_texts()]


def caption(fig: Any) -> str:
    return " ".join(" ".join(t.get_text().split()) for t in fig.texts)


def test_a_2d_tube_with_its_demonstrations(learned: dict[str, Path], capsys: Any) -> None:
    out = learned["root"] / "fig" / "tube.png"
    code = pft(["show-tube", str(learned["tube"]), "--demos", str(learned["demos"]), "-o",
                str(out), "--units", "region units"])  # fmt: skip
    assert code == 0
    assert capsys.readouterr().out.startswith(f"{out}: tube 'to_bin' (2-D, ")
    with Image.open(out) as im:
        assert im.size == (750, 720)
    tube = read_tube(learned["tube"])
    from learner.io.demo_files import read_demo_set

    demos = read_demo_set(learned["demos"] / "to_bin")
    fig = draw_tube_figure(tube, demos, units="region units", source="tube.json")
    ax: Any = fig.axes[0]
    assert ax.get_xlabel() == "x [region units]" and ax.get_ylabel() == "y [region units]"
    entries = legend(ax)
    for entry in ("demonstrations (12)", "tube boundary, 95 %", "tube mean", "start", "grasp",
                  "release", "end", "environment point"):  # fmt: skip
        assert entry in entries, entries
    text = caption(fig)
    assert f"sqrt(chi2_2(0.95)) = {boundary(2):.2f}" in text and "2.45" in text
    assert "grey: 12 demonstration(s), each recorded in its own scene" in text
    # the mean is drawn over the demonstrations
    lines = {line.get_label(): line for line in ax.get_lines()}
    grey = [line for line in ax.get_lines() if line.get_color() == "0.55"]
    assert all(lines["tube mean"].get_zorder() > g.get_zorder() for g in grey)
    # the grasp marker sits where the tube's contact begins
    grasp: Any = next(c for c in ax.collections if c.get_label() == "grasp")
    onset = int(np.flatnonzero(tube.contact)[0])
    np.testing.assert_allclose(grasp.get_offsets()[0], tube.mean[onset])


def test_the_set_of_the_tubes_label_or_the_set_itself(learned: dict[str, Path]) -> None:
    out = learned["root"] / "set.png"
    assert pft(["show-tube", str(learned["tube"]), "--demos", str(learned["demos"] / "to_bin"),
                "-o", str(out)]) == 0  # fmt: skip
    assert out.stat().st_size > 10_000


def test_a_3d_tube_gets_a_3d_view_and_a_top_view(tmp_path: Path) -> None:
    tube = tube_3d()
    write_tube(tmp_path / "t.json", tube)
    assert pft(["show-tube", str(tmp_path / "t.json"), "-o", str(tmp_path / "t.png")]) == 0
    fig = draw_tube_figure(tube)
    ax3: Any
    ax3, ax2 = fig.axes[:2]
    assert (ax3.get_xlabel(), ax3.get_ylabel(), ax3.get_zlabel()) == ("x [m]", "y [m]", "z [m]")
    assert ax2.get_title() == "top view (x, y)"
    entries = legend(ax2)
    assert "tube boundary, 95 % (shadow)" in entries and "release" in entries
    assert f"sqrt(chi2_3(0.95)) = {boundary(3):.2f}" in caption(fig)
    # equal metres on every axis
    spans = [np.ptp(lim) for lim in (ax3.get_xlim(), ax3.get_ylim(), ax3.get_zlim())]
    np.testing.assert_allclose(ax3.get_box_aspect() / ax3.get_box_aspect()[0],
                               np.array(spans) / spans[0], rtol=1e-6)  # fmt: skip


def test_mistakes_are_one_line_naming_what_is_wrong(
    learned: dict[str, Path], tmp_path: Path, capsys: Any
) -> None:
    write_tube(tmp_path / "t3.json", tube_3d())
    cases = [
        (["show-tube", str(tmp_path / "t3.json"), "--demos", str(learned["demos"] / "to_bin")],
         "demonstration "),
        (["show-tube", str(learned["tube"]), "--demos", str(tmp_path / "no")], "not a folder"),
        (["show-tube", str(learned["tube"]), "--demos", str(tmp_path)], "no demonstration sets"),
        (["show-tube", str(tmp_path / "none.json")], "none.json"),
    ]  # fmt: skip
    (tmp_path / "sets" / "other").mkdir(parents=True)
    for demo in sim2d.generate("to_x", 2, seed=2):
        write_demonstration(tmp_path / "sets" / "other" / f"{demo.name}.csv", demo)
    wrong = "no demonstration set named like the tube's label 'to_bin' (it has other)"
    cases.append((["show-tube", str(learned["tube"]), "--demos", str(tmp_path / "sets")], wrong))
    for argv, fragment in cases:
        assert pft([*argv, "-o", str(tmp_path / "x.png")]) == 2
        err = capsys.readouterr().err
        assert err.startswith("pft show-tube: error: ") and err.count("\n") == 1, err
        assert fragment in err, err
    assert not (tmp_path / "x.png").exists()
