import numpy as np
import pytest

from learner.demonstrators.strokes import Recorder, carried_path, min_jerk, time_warp, tremor


def test_min_jerk_and_time_warp_keep_the_ends():
    np.testing.assert_allclose(min_jerk(np.array([0.0, 0.5, 1.0])), [0.0, 0.5, 1.0])
    warp = time_warp(np.random.default_rng(0), 0.25)
    s = np.linspace(0.0, 1.0, 201)
    w = warp(s)
    assert w[0] == 0.0 and w[-1] == pytest.approx(1.0, abs=1e-12)
    assert np.all(np.diff(w) > 0.0)  # monotone below amplitude 0.5


def test_recorder_without_jitter_samples_on_the_period():
    rec = Recorder(np.array([0.0, 0.0]), 0.1, 0.0, 0.0, np.random.default_rng(0))
    rec.dwell(2, contact=0)
    assert rec.t == pytest.approx([0.0, 0.1, 0.2])
    # a 0.35 s dwell holds until within half a period of its end: samples at 0.3, 0.4, 0.5
    rec.dwell_for(0.35, contact=1)
    assert rec.t == pytest.approx([0.0, 0.1, 0.2, 0.3, 0.4, 0.5])
    assert rec.c == [0, 0, 0, 1, 1, 1]
    # a 0.25 s stroke along a straight line ends at the first sample at or after its end
    # (0.8 s), at progress 1; without a warp the middle follows minimum jerk
    rec.stroke(lambda s: np.outer(s, [3.0, 0.0]), 0.25, contact=1)
    assert rec.t[-3:] == pytest.approx([0.6, 0.7, 0.8])
    x = [p[0] for p in rec.p[-3:]]
    np.testing.assert_allclose(x, 3.0 * min_jerk(np.array([1 / 3, 2 / 3, 1.0])), atol=1e-12)
    np.testing.assert_allclose(rec.here, [3.0, 0.0])
    assert len(rec.t) == len(rec.p) == len(rec.c) == 9


def test_recorder_jitter_stays_in_its_band():
    rec = Recorder(np.zeros(3), 0.1, 0.1, 0.2, np.random.default_rng(1))
    rec.dwell(200, contact=0)
    dt = np.diff(rec.t)
    assert np.all((dt >= 0.09) & (dt <= 0.11))
    assert np.ptp(dt) > 0.015  # the period does jitter


def test_tremor_has_the_stationary_standard_deviation():
    e = tremor(20000, 3, 0.002, 0.85, np.random.default_rng(2))
    assert e.shape == (20000, 3)
    np.testing.assert_allclose(e.std(axis=0), 0.002, rtol=0.05)
    # AR(1): the lag-one correlation is rho
    r = [np.corrcoef(e[:-1, k], e[1:, k])[0, 1] for k in range(3)]
    np.testing.assert_allclose(r, 0.85, atol=0.02)


def test_carried_object_keeps_its_grip_offset_and_stays_where_released():
    eff = np.array([[0.0, 0.0], [1.0, 0.0], [2.0, 1.0], [3.0, 1.0], [4.0, 0.0]])
    box = carried_path(eff, np.array([1.0, -0.5]), grasp=1, release=3)
    # held from sample 1 (offset (0, -0.5) to the hand) to 2; from the release on where it was
    np.testing.assert_allclose(box, [[1, -0.5], [1, -0.5], [2, 0.5], [2, 0.5], [2, 0.5]])


def test_scene_points_are_checked_and_named():
    from learner.demonstration import Environment
    from learner.demonstrators.strokes import scene_points
    from learner.errors import LearnerError

    env = Environment({"box": np.array([1.0, 2.0]), "bin": np.array([3.0, 4.0, 5.0])})
    (box,) = scene_points(env, ("box",), 2, LearnerError)
    assert box.tolist() == [1.0, 2.0]
    with pytest.raises(LearnerError, match=r"scene lacks 'x'; it has \['bin', 'box'\]"):
        scene_points(env, ("box", "x"), 2, LearnerError)
    with pytest.raises(LearnerError, match=r"'bin' has shape \(3,\), expected \(2,\)"):
        scene_points(env, ("bin",), 2, LearnerError)
