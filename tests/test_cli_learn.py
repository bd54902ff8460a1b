import json

import numpy as np
import pytest

from learner.demonstration import Demonstration
from learner.demonstrators import loops, sim2d
from learner.io.demo_files import write_demonstration
from learner.io.environment_file import write_environment
from learner.io.tube_file import read_tube
from pft.cli import main


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli")
    for m in sim2d.TABLE1_MOTIONS:
        sim2d.write_set(root / "train", m, 10, 51)
        sim2d.write_set(root / "test", m, 1, 52)
    env = sim2d.place_scene("to_bin", np.random.default_rng(7))
    write_environment(root / "env.json", env)
    loops.write_set(root / "loops", "loop_cw", 12, 53)
    return root


def test_vars_prints_the_variables(dirs, capsys):
    assert main(["vars", str(dirs / "train" / "to_bin")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["label"] == "to_bin" and out["n_demonstrations"] == 10
    assert len(out["key_times"]) == 10 and all(len(r) == 4 for r in out["key_times"])
    got = [(v["kind"], v["key"], v["object"]) for v in out["variables"]]
    assert got == [("relobj", 1, "box"), ("relobj", 2, "bin")]
    assert all(v["spread"] < out["position_threshold"] for v in out["variables"])
    assert out["position_threshold"] == pytest.approx(0.15 * out["scale"])


def test_vars_reports_the_frame_of_every_segment(dirs, capsys):
    assert main(["vars", str(dirs / "train" / "to_bin")]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [f["frame"] for f in out["frames"]] == ["keys", "keys", "keys"]
    assert [f["keys"] for f in out["frames"]] == [[0, 1], [1, 2], [2, 3]]
    assert 0.0 < out["frame_critical_ratio"] < 1.0
    # the loop about the bin is in the bin's frame: far tighter there than in the world's
    assert main(["vars", str(dirs / "loops" / "loop_cw"), "--all"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert [f["frame"] for f in out["frames"]] == ["keys", "object(bin)", "keys"]
    assert out["frames"][1]["ratio_to_world"] < 0.5
    carry = out["frame_candidates"][1]["candidates"]
    assert [c["frame"] for c in carry][:3] == ["keys", "world", "start"]
    spreads = {c["frame"]: c["spread"] for c in carry}
    assert spreads["object(bin)"] < out["frame_critical_ratio"] * spreads["keys"]


def test_vars_all_and_relevance(dirs, capsys):
    assert main(["vars", str(dirs / "train" / "left_one"), "--all", "--relevance", "0.001"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["variables"] == []
    statuses = {c["status"] for c in out["candidates"]}
    assert statuses <= {"wide", "trivial", "redundant", "relevant"} and "wide" in statuses


def test_learn_writes_a_tube(dirs, tmp_path, capsys):
    out = tmp_path / "tube.json"
    argv = [
        "learn",
        str(dirs / "train" / "to_bin"),
        "--env",
        str(dirs / "env.json"),
        "-o",
        str(out),
        "--start",
        "1.0",
        "2.0",
        "--n-similar",
        "6",
    ]
    assert main(argv) == 0
    assert "tube 'to_bin'" in capsys.readouterr().out
    tube = read_tube(out)
    assert tube.label == "to_bin" and tube.n_demonstrations == 6
    np.testing.assert_allclose(tube.mean[0], [1.0, 2.0], atol=1e-12)
    assert [v["object"] for v in tube.variables] == ["box", "bin"]


def test_learn_split_uses_one_pattern(dirs, tmp_path, capsys):
    out = tmp_path / "tube.json"
    argv = [
        "learn",
        str(dirs / "train" / "to_x"),
        "--env",
        str(dirs / "env.json"),
        "-o",
        str(out),
        "--split",
    ]
    assert main(argv) == 0
    assert "pattern 1 of 1" in capsys.readouterr().out
    assert read_tube(out).label == "to_x"


def test_learn_reports_a_missing_object(dirs, tmp_path, capsys):
    env = tmp_path / "env.json"
    env.write_text('{"box": [2.0, 3.0]}')
    argv = ["learn", str(dirs / "train" / "to_bin"), "--env", str(env), "-o", str(tmp_path / "t")]
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "needs object 'bin'" in err and "['box']" in err
    assert not (tmp_path / "t").exists()
    argv = [
        "learn",
        str(dirs / "train" / "to_bin"),
        "--env",
        str(dirs / "env.json"),
        "-o",
        str(tmp_path / "t"),
        "--start",
        "1",
        "2",
        "3",
    ]
    assert main(argv) == 2
    assert "--start has 3 numbers" in capsys.readouterr().err


def test_recognize_prints_one_line_per_demo(dirs, tmp_path, capsys):
    tests = sorted((dirs / "test").glob("*/*.csv"))
    odd = sim2d.generate("to_bin", 1, 9)[0]
    flat = Demonstration("flat", "x", odd.t, odd.positions, np.zeros_like(odd.contact))
    write_demonstration(tmp_path / "flat.csv", flat)
    assert (
        main(
            [
                "recognize",
                str(dirs / "train"),
                "--demo",
                *map(str, tests),
                str(tmp_path / "flat.csv"),
            ]
        )
        == 0
    )
    lines = [json.loads(x) for x in capsys.readouterr().out.splitlines()]
    assert len(lines) == len(tests) + 1
    for path, line in zip(tests, lines, strict=False):
        assert line["demo"] == str(path)
        assert line["label"] == path.parent.name
        lls = [s["log_likelihood"] for s in line["scores"]]
        assert lls == sorted(lls, reverse=True) and len(lls) == 3
    last = lines[-1]
    assert last["label"] is None
    assert all(s["log_likelihood"] is None and "key times" in s["reason"] for s in last["scores"])
