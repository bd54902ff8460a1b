import numpy as np
import pytest

from learner.demonstration import EFFECTOR
from learner.demonstrators import sim2d
from learner.errors import LearnerError
from learner.io.demo_files import read_demo_set


@pytest.fixture(scope="module")
def sets():
    return {m: sim2d.generate(m, 12, seed=3) for m in sim2d.MOTIONS}


def _contact_changes(demo):
    c = demo.contact.astype(int)
    return np.flatnonzero(np.diff(c) == 1) + 1, np.flatnonzero(np.diff(c) == -1) + 1


def test_same_seed_same_demonstrations():
    a = sim2d.generate("to_bin", 3, seed=7)
    b = sim2d.generate("to_bin", 3, seed=7)
    for x, y in zip(a, b, strict=True):
        assert x.name == y.name
        np.testing.assert_array_equal(x.t, y.t)
        np.testing.assert_array_equal(x.contact, y.contact)
        for k in x.positions:
            np.testing.assert_array_equal(x.positions[k], y.positions[k])


def test_other_seed_or_motion_differs_and_prefix_is_stable():
    a = sim2d.generate("to_bin", 3, seed=7)
    b = sim2d.generate("to_bin", 3, seed=8)
    c = sim2d.generate("to_x", 3, seed=7)
    assert not np.array_equal(a[0].positions["box"][0], b[0].positions["box"][0])
    assert not np.array_equal(a[0].positions["box"][0], c[0].positions["box"][0])
    longer = sim2d.generate("to_bin", 5, seed=7)
    np.testing.assert_array_equal(longer[2].effector, a[2].effector)


def test_structure_bounds_and_sample_counts(sets):
    for motion, demos in sets.items():
        for d in demos:
            assert d.label == motion
            assert d.name.startswith(f"{motion}_")
            assert set(d.positions) == {EFFECTOR, "box", "bin", "x"}
            assert all(p.shape == (d.n_samples, 2) for p in d.positions.values())
            assert np.all(np.diff(d.t) > 0) and d.t[0] == 0.0
            assert 80 <= d.n_samples <= 420
            for p in d.positions.values():
                assert p.min() >= 0.0 and p.max() <= sim2d.REGION_SIZE
            np.testing.assert_array_equal(d.positions["x"], np.tile([5.0, 5.0], (d.n_samples, 1)))
            assert np.ptp(d.positions["bin"], axis=0).max() == 0.0


def test_scene_placement_rules():
    rng = np.random.default_rng(0)
    for _ in range(200):
        env = sim2d.place_scene("to_bin", rng)
        box, bin_ = env.positions["box"], env.positions["bin"]
        assert np.all((box >= 1.5) & (box <= 8.5)) and np.all((bin_ >= 1.5) & (bin_ <= 8.5))
        assert np.linalg.norm(box - bin_) >= sim2d.MIN_SEPARATION
        assert np.linalg.norm(box - np.array([5.0, 5.0])) >= sim2d.X_CLEARANCE
        env = sim2d.place_scene("encircle_cw", rng)
        r = np.linalg.norm(env.positions["box"] - env.positions["bin"])
        assert 1.5 <= r <= 2.5


def test_exactly_one_grasp_and_one_release(sets):
    for demos in sets.values():
        for d in demos:
            grasps, releases = _contact_changes(d)
            assert len(grasps) == 1 and len(releases) == 1
            assert d.contact[0] == 0 and d.contact[-1] == 0
            assert 0 < grasps[0] < releases[0] < d.n_samples - 1


def test_press_lands_on_the_box_after_a_dwell(sets):
    for d in sets["to_bin"]:
        (g,), _ = _contact_changes(d)
        off = d.effector[g] - d.positions["box"][g]
        assert np.all(np.abs(off) <= sim2d.BOX_HALF_SIZE)
        # hesitation: the samples just before the press move far less than the stroke does
        step = np.linalg.norm(np.diff(d.effector[g - 3 : g + 1], axis=0), axis=1)
        assert step.max() < 0.1


def test_box_moves_with_effector_only_during_contact(sets):
    for demos in sets.values():
        for d in demos:
            (g,), (r,) = _contact_changes(d)
            box, eff = d.positions["box"], d.effector
            rel = box[g:r] - eff[g:r]
            np.testing.assert_allclose(rel, np.tile(rel[0], (r - g, 1)), atol=1e-12)
            np.testing.assert_array_equal(box[:g], np.tile(box[0], (g, 1)))
            np.testing.assert_array_equal(box[r:], np.tile(box[r - 1], (d.n_samples - r, 1)))
            assert np.linalg.norm(box[r - 1] - box[0]) > 0.5


def test_left_one_release_is_one_unit_left_of_the_grasp():
    demos = sim2d.generate("left_one", 40, seed=11)
    disp = []
    for d in demos:
        (g,), (r,) = _contact_changes(d)
        disp.append(d.positions["box"][r] - d.positions["box"][g])
    disp = np.array(disp)
    # release scatter sigma 0.1 plus a little tremor: every one within 5 sigma,
    # and the sample mean within 4 standard errors of (-1, 0)
    assert np.all(np.abs(disp - [-1.0, 0.0]) < 5 * sim2d.RELEASE_SIGMA)
    np.testing.assert_allclose(disp.mean(axis=0), [-1.0, 0.0], atol=4 * 0.12 / np.sqrt(40))
    assert 0.05 < disp.std(axis=0).mean() < 0.2


def test_to_bin_and_to_x_set_the_box_down_on_the_target(sets):
    for motion in ("to_bin", "to_x"):
        for d in sets[motion]:
            target = sim2d.box_target(motion, d.initial_environment())
            assert np.linalg.norm(d.positions["box"][-1] - target) < 5 * sim2d.RELEASE_SIGMA


@pytest.mark.parametrize(("motion", "sign"), [("encircle_cw", -1), ("encircle_ccw", 1)])
def test_encircle_winds_once_in_its_direction(sets, motion, sign):
    for d in sets[motion]:
        (g,), (r,) = _contact_changes(d)
        bin_ = d.positions["bin"][0]
        w = sim2d.winding_number(d.positions["box"][g:r], bin_)
        # one full turn, then on to the release side: between one and two turns
        assert 1.0 < sign * w < 2.0, (d.name, w)
        # set down on the bin's lower side
        np.testing.assert_allclose(
            d.positions["box"][-1] - bin_, sim2d.ENCIRCLE_RELEASE_OFFSET, atol=0.5
        )


def test_winding_number_of_a_hand_made_circle():
    th = np.linspace(0, 2 * np.pi, 50)
    ccw = np.column_stack([3.0 + np.cos(th), 4.0 + np.sin(th)])
    assert sim2d.winding_number(ccw, np.array([3.0, 4.0])) == pytest.approx(1.0)
    assert sim2d.winding_number(ccw[::-1], np.array([3.0, 4.0])) == pytest.approx(-1.0)
    assert sim2d.winding_number(ccw, np.array([9.0, 9.0])) == pytest.approx(0.0, abs=1e-12)


def test_two_users_are_used():
    # the quick user's sample period is shorter: both kinds of median period appear
    demos = sim2d.generate("to_x", 30, seed=5)
    periods = np.array([np.median(np.diff(d.t)) for d in demos])
    assert periods.min() < 0.0235 < periods.max()


def test_unknown_motion_and_bad_arguments():
    with pytest.raises(sim2d.UnknownMotion, match=r"'spin'.*available: to_bin") as exc:
        sim2d.generate("spin", 3, seed=0)
    assert exc.value.available == list(sim2d.MOTIONS)
    assert isinstance(exc.value, LearnerError)
    with pytest.raises(sim2d.SimulationError, match="must be >= 0, got -1"):
        sim2d.generate("to_x", -1, seed=0)


def test_write_set_round_trips(tmp_path):
    paths = sim2d.write_set(tmp_path / "DEMOS", "left_one", 3, seed=2)
    assert [p.name for p in paths] == [f"left_one_{k:03d}.csv" for k in range(3)]
    assert all(p.parent == tmp_path / "DEMOS" / "left_one" for p in paths)
    back = read_demo_set(tmp_path / "DEMOS" / "left_one")
    orig = sim2d.generate("left_one", 3, seed=2)
    assert len(back) == 3
    for a, b in zip(sorted(back, key=lambda d: d.name), orig, strict=True):
        assert a.label == "left_one"
        np.testing.assert_array_equal(a.contact, b.contact)
        np.testing.assert_allclose(a.effector, b.effector, atol=1e-9)
        np.testing.assert_allclose(a.positions["box"], b.positions["box"], atol=1e-9)
