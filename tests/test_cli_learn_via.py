"""``pft learn --via/--goal`` (conditioning), its segment frames and ``pft recognize``'s floor,
through the real CLI."""

import json
import re

import numpy as np
import pytest

from learner.conditioning import correlation_length
from learner.construction import build_pft
from learner.demonstrators import loops, sim2d
from learner.frame_choice import choose_frames
from learner.io.demo_files import read_demo_set
from learner.io.environment_file import environment_to_obj, read_environment, write_environment
from learner.io.tube_file import read_tube
from learner.motion_vars import identify_motion_variables
from pft.cli import main


@pytest.fixture(scope="module")
def dirs(tmp_path_factory):
    root = tmp_path_factory.mktemp("cli_via")
    for m in sim2d.TABLE1_MOTIONS:
        sim2d.write_set(root / "train", m, 10, 61)
    sim2d.write_set(root / "test", "to_bin", 1, 62)
    env = sim2d.place_scene("to_bin", np.random.default_rng(7))
    write_environment(root / "env.json", env)
    loops.write_set(root / "loops", "loop_cw", 12, 53)
    loops.write_set(root / "loops_env", "loop_cw", 1, 54)
    return root


def _learn(dirs, out, *extra):
    argv = ["learn", str(dirs / "train" / "to_bin"), "--env", str(dirs / "env.json")]
    return main([*argv, "-o", str(out), "--start", "1", "2", *extra])


@pytest.fixture(scope="module")
def plain(dirs, tmp_path_factory):
    out = tmp_path_factory.mktemp("plain") / "tube.json"
    assert _learn(dirs, out) == 0
    return read_tube(out)


def _sd(tube):
    return np.sqrt(np.linalg.eigvalsh(tube.covariance)[:, -1])


def _widest(tube, lo, hi):
    """The step of [lo, hi) where the tube is widest and a point 1.5 sd out along its widest
    axis there."""
    s = lo + int(np.argmax(_sd(tube)[lo:hi]))
    w, v = np.linalg.eigh(tube.covariance[s])
    return s, tube.mean[s] + 1.5 * np.sqrt(w[-1]) * v[:, -1]


def _ell(dirs):
    """The correlation length of the tube's aligned demonstrations [steps]."""
    demos = read_demo_set(dirs / "train" / "to_bin")
    build = build_pft(
        demos, read_environment(dirs / "env.json"), identify_motion_variables(demos),
        start=[1.0, 2.0], frames=choose_frames(demos, identify_motion_variables(demos)),
    )  # fmt: skip
    return correlation_length(build.aligned)


def test_via_and_goal_condition_the_tube(dirs, plain, tmp_path, capsys):
    n = plain.n_steps
    s, point = _widest(plain, 1, plain.key_steps[1])  # the approach to the box
    phase = s / (n - 1)
    goal = plain.mean[-1] + 0.5 * _sd(plain)[-1] * np.array([1.0, 0.0])
    via = ",".join(repr(float(x)) for x in (phase, *point))
    capsys.readouterr()
    out = tmp_path / "via.json"
    assert _learn(dirs, out, "--via", via, "--goal", *(repr(float(x)) for x in goal)) == 0
    line = capsys.readouterr().out
    assert "conditioned on 2 via-points" in line and "frames [keys, keys, keys]" in line
    tube = read_tube(out)
    floor = float(np.sqrt(np.min(np.linalg.eigvalsh(plain.covariance))))
    np.testing.assert_allclose(tube.mean[s], point, atol=1e-3 * floor)
    np.testing.assert_allclose(tube.mean[-1], goal, atol=1e-3 * floor)
    sd0, sd1 = _sd(plain), _sd(tube)
    assert sd0[s] > 5 * floor and sd1[s] == pytest.approx(floor, rel=1e-6)
    assert sd1[-1] == pytest.approx(floor, rel=1e-6)
    assert np.all(sd1 <= sd0 * (1 + 1e-9))  # conditioning never widens the tube
    assert tube.label == plain.label and tube.key_steps == plain.key_steps
    np.testing.assert_array_equal(tube.contact, plain.contact)
    # the via-point alone: the tube moves near it and not far from it
    assert _learn(dirs, out, "--via", via) == 0
    tube = read_tube(out)
    moved = np.linalg.norm(tube.mean - plain.mean, axis=1)
    ell = _ell(dirs)
    far = np.abs(np.arange(n) - s) > 2 * ell
    assert far.sum() > n // 4
    assert moved[far].max() < 0.05 * moved[s]
    near = np.abs(np.arange(n) - s) <= 0.25 * ell
    assert moved[near].min() > 0.5 * moved[s]


def test_via_points_in_the_environment_file(dirs, plain, tmp_path, capsys):
    s, point = _widest(plain, plain.key_steps[1], plain.key_steps[2])  # on the carry
    env = environment_to_obj(sim2d.place_scene("to_bin", np.random.default_rng(7)))
    env["via"] = [{"phase": s / (plain.n_steps - 1), "point": point.tolist()}]
    (tmp_path / "env.json").write_text(json.dumps(env))
    out = tmp_path / "via.json"
    argv = ["learn", str(dirs / "train" / "to_bin"), "--env", str(tmp_path / "env.json")]
    assert main([*argv, "-o", str(out), "--start", "1", "2"]) == 0
    assert "conditioned on 1 via-point " in capsys.readouterr().out
    np.testing.assert_allclose(read_tube(out).mean[s], point, atol=1e-6)
    env["via"] = [{"phase": 0.5, "point": [1, 2, 3]}]
    (tmp_path / "env.json").write_text(json.dumps(env))
    assert main([*argv, "-o", str(tmp_path / "bad.json")]) == 2
    err = capsys.readouterr().err
    assert "env.json: via[0]: point is [1.0, 2.0, 3.0], expected 2 finite numbers" in err
    assert not (tmp_path / "bad.json").exists()


@pytest.mark.parametrize(
    ("flags", "message"),
    [
        (["--via", "0.5,20,20"], "--via 0.5,20,20: outside the demonstrations' support: the "
         "point is "),
        (["--goal", "9", "9"], "--goal 9,9: outside the demonstrations' support"),
        (["--via", "1.5,6,5"], "--via 1.5,6,5: the phase T = 1.5 is outside the tube: T is in "
         "[0, 1]"),
        (["--via", "-0.1", "6", "5"], "--via -0.1,6,5: the phase T = -0.1 is outside the tube"),
        (["--via", "0.5,6"], "--via 0.5,6: expected T and 2 coordinates"),
        (["--via", "0.5,a,b"], "--via 0.5,a,b: expected numbers"),
        (["--goal", "1", "2", "3"], "--goal 1,2,3: expected 2 coordinates"),
        (["--via", "1,6.9,3.1", "--goal", "6.9,3.1"], "--goal 6.9,3.1: at the same phase 1 as "
         "--via 1,6.9,3.1"),
    ],
)  # fmt: skip
def test_a_via_point_the_tube_cannot_pass_is_an_error(dirs, tmp_path, capsys, flags, message):
    out = tmp_path / "t.json"
    assert _learn(dirs, out, *flags) == 2
    err = capsys.readouterr().err
    assert err.startswith("pft learn: error: ") and message in err, err
    assert not out.exists()


def test_learn_chooses_the_segment_frames(dirs, tmp_path, capsys):
    env = tmp_path / "env.json"
    demo = loops.generate("loop_cw", 1, 54)[0]
    write_environment(env, demo.initial_environment())
    out = tmp_path / "loop.json"
    argv = ["learn", str(dirs / "loops" / "loop_cw"), "--env", str(env), "-o", str(out)]
    assert main([*argv, "--start", *map(str, demo.effector[0])]) == 0
    line = capsys.readouterr().out
    assert "frames [keys, object(bin), keys]" in line
    # the loop goes around the new bin: the mean's angle about it turns clockwise by at
    # least one turn over the carry
    tube = read_tube(out)
    bin_at = demo.initial_environment().positions["bin"]
    a, b = tube.key_steps[1], tube.key_steps[2]
    rel = tube.mean[a:b] - bin_at
    turn = np.sum(np.diff(np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))))
    assert turn < -1.8 * np.pi
    assert main([*argv, "--split"]) == 0
    assert "frames [keys, object(bin), keys]" in capsys.readouterr().out


def _recognize(dirs, capsys, *extra):
    tests = sorted((dirs / "test").glob("*/*.csv"))
    assert main(["recognize", str(dirs / "train"), "--demo", *map(str, tests), *extra]) == 0
    got = capsys.readouterr()
    line = json.loads(got.out.splitlines()[0])
    return {s["label"]: s["log_likelihood"] for s in line["scores"]}, line["label"], got.err


def test_recognize_uses_the_cross_validated_floor_unless_given(dirs, capsys):
    scores, label, err = _recognize(dirs, capsys)
    assert label == "to_bin"
    m = re.search(r"covariance floor ([0-9.e-]+) of the scene scale \(chosen by cross-", err)
    assert m is not None, err
    chosen = float(m.group(1))
    same, _, err = _recognize(dirs, capsys, "--floor-ratio", repr(chosen))
    assert "(given by --floor-ratio)" in err
    for k, v in scores.items():
        assert same[k] == pytest.approx(v, rel=1e-4, abs=1e-4)
    other = 0.08 if chosen < 0.05 else 0.005
    wide, _, _ = _recognize(dirs, capsys, "--floor-ratio", str(other))
    assert abs(wide["to_bin"] - scores["to_bin"]) > 0.05
    assert main(["recognize", str(dirs / "train"), "--demo", "x.csv", "--floor-ratio", "0"]) == 2
    assert "--floor-ratio 0.0: expected a positive fraction" in capsys.readouterr().err


def test_the_learner_service_models_use_the_same_frames(dirs, tmp_path, capsys):
    from pft.services.learner import MotionModels

    models = MotionModels.learn(dirs / "loops", progress=False)
    assert [f.describe() for f in models.frames["loop_cw"]] == ["keys", "object(bin)", "keys"]
    demo = loops.generate("loop_cw", 1, 54)[0]
    env = demo.initial_environment()
    write_environment(tmp_path / "env.json", env)
    out = tmp_path / "loop.json"
    argv = ["learn", str(dirs / "loops" / "loop_cw"), "--env", str(tmp_path / "env.json")]
    assert main([*argv, "-o", str(out)]) == 0
    np.testing.assert_allclose(models.tube("loop_cw", env).mean, read_tube(out).mean, atol=1e-9)
