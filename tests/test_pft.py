import numpy as np
import pytest

from learner.construction import DEFAULT_FLOOR_RATIO, build_pft, learn_pft, make_pft
from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.demonstrators import sim2d
from learner.errors import KeyTimeMismatch, TubeConstructionError
from learner.io.tube_file import read_tube, write_tube
from learner.motion_vars import identify_motion_variables, scene_scale
from learner.similar import (
    extract_relevant_states,
    initial_condition_distances,
    similar_initial_condition_demos,
)


@pytest.fixture(scope="module")
def to_bin():
    demos = sim2d.generate("to_bin", 13, 21)
    return demos[:12], demos[12]


def transform(demos, env, rot, s):
    out = [
        Demonstration(
            d.name, d.label, d.t, {k: s * v @ rot.T for k, v in d.positions.items()}, d.contact
        )
        for d in demos
    ]
    return out, Environment({k: s * rot @ v for k, v in env.positions.items()})


def test_tube_meets_the_variables_in_the_new_scene(to_bin):
    train, test = to_bin
    env = test.initial_environment()
    vs = identify_motion_variables(train)
    start = test.effector[0]
    build = build_pft(train, env, vs, start=start)
    tube = build.tube
    assert tube.n_demonstrations == 10 and len(build.used) == 10
    assert tube.key_steps[0] == 0 and tube.key_steps[-1] == tube.n_steps - 1
    assert len(tube.key_steps) == 4
    grasp, release = tube.key_steps[1], tube.key_steps[2]
    assert tube.contact[grasp] == 1 and tube.contact[grasp - 1] == 0
    assert tube.contact[release] == 0 and tube.contact[release - 1] == 1
    # the start is pinned exactly; the grasp/release points are the box/bin (+ mean offset)
    np.testing.assert_allclose(tube.mean[0], start, atol=1e-12)
    box_target = env.positions["box"] + vs[0].mean
    bin_target = env.positions["bin"] + vs[1].mean
    assert np.linalg.norm(tube.mean[grasp] - box_target) < 0.05
    assert np.linalg.norm(tube.mean[release] - bin_target) < 0.05
    # every normalised demonstration passes through the targets exactly
    for nd in build.normalized:
        k = np.flatnonzero(np.diff(nd.contact)) + 1
        np.testing.assert_allclose(nd.effector[k[0]], box_target, atol=1e-9)
        np.testing.assert_allclose(nd.effector[k[1]], bin_target, atol=1e-9)
    # SPD covariances with the documented floor
    eig = np.linalg.eigvalsh(tube.covariance)
    floor = (DEFAULT_FLOOR_RATIO * scene_scale(train)) ** 2
    assert eig.min() >= floor * (1 - 1e-9)
    assert tube.dt == pytest.approx(
        np.median([d.t[-1] - d.t[0] for d in train if d.name in build.used]) / (tube.n_steps - 1)
    )
    assert tube.n_steps == int(np.median([d.n_samples for d in train if d.name in build.used]))


def test_identical_demonstrations_give_the_demonstration_back():
    d = sim2d.generate("to_x", 1, 3)[0]
    copies = [Demonstration(f"c{k}", d.label, d.t, d.positions, d.contact) for k in range(4)]
    env = d.initial_environment()
    vs = identify_motion_variables(copies)
    tube = make_pft(copies, env, vs)
    np.testing.assert_allclose(tube.mean, d.effector, atol=1e-12)
    floor = (DEFAULT_FLOOR_RATIO * scene_scale(copies)) ** 2
    np.testing.assert_allclose(tube.covariance, np.tile(floor * np.eye(2), (d.n_samples, 1, 1)))
    assert tube.contact.tolist() == d.contact.tolist()


@pytest.mark.parametrize(("angle", "s"), [(np.pi / 2, 2.0), (0.7, 3.7)])
def test_invariance_to_rotation_and_scale(to_bin, angle, s):
    train, test = to_bin
    rot = np.array([[np.cos(angle), -np.sin(angle)], [np.sin(angle), np.cos(angle)]])
    env = test.initial_environment()
    start = test.effector[0]
    a = learn_pft(train, env, start=start)
    train2, env2 = transform(train, env, rot, s)
    b = learn_pft(train2, env2, start=s * rot @ start)
    assert a.n_steps == b.n_steps and a.key_steps == b.key_steps
    np.testing.assert_allclose(b.mean, s * a.mean @ rot.T, rtol=1e-9, atol=1e-9 * s)
    expected = s**2 * np.einsum("ij,njk,lk->nil", rot, a.covariance, rot)
    np.testing.assert_allclose(b.covariance, expected, rtol=1e-7, atol=1e-9 * s**2)


def test_lasa_like_tube_ends_at_the_common_end_point():
    rng = np.random.default_rng(2)
    demos = []
    for k in range(6):
        n = 80 + 5 * k
        u = np.linspace(0.0, 1.0, n)[:, None]
        start = np.array([20.0, 10.0]) + rng.normal(0, 1.0, 2)
        eff = (1 - u) * start + np.outer(np.sin(np.pi * u[:, 0]), [-4.0, 6.0])
        demos.append(
            Demonstration(
                f"s{k}", "shape", 0.01 * np.arange(n), {EFFECTOR: eff}, np.zeros(n, np.int8)
            )
        )
    tube = learn_pft(demos, Environment({}))
    np.testing.assert_allclose(tube.mean[-1], [0.0, 0.0], atol=1e-12)
    assert tube.key_steps == [0, tube.n_steps - 1]
    assert tube.variables[-1]["kind"] == "abs"


def test_tube_round_trips_through_a_file(to_bin, tmp_path):
    train, test = to_bin
    tube = learn_pft(train, test.initial_environment())
    write_tube(tmp_path / "t.json", tube)
    assert read_tube(tmp_path / "t.json") == tube


def test_yaw_is_carried_into_the_tube():
    base = sim2d.generate("to_bin", 6, 4)
    demos = [
        Demonstration(
            d.name,
            d.label,
            d.t,
            d.positions,
            d.contact,
            orientations={EFFECTOR: np.linspace(0.0, 0.5, d.n_samples)},
        )
        for d in base
    ]
    tube = learn_pft(demos, base[0].initial_environment())
    assert tube.orientation is not None and tube.orientation["kind"] == "yaw"
    mean = np.asarray(tube.orientation["mean"])
    assert mean.shape == (tube.n_steps, 1)


def test_similar_initial_conditions_rank_by_relative_geometry(to_bin):
    train, _ = to_bin
    vs = identify_motion_variables(train)
    env = train[3].initial_environment()
    dist = initial_condition_distances(train, env, vs)
    assert dist[3] == pytest.approx(0.0, abs=1e-12)
    # a scene made by moving demo 5's box and bin together is as similar as demo 5 itself
    shifted = Environment({k: v + 7.0 for k, v in train[5].initial_environment().positions.items()})
    assert initial_condition_distances(train, shifted, vs)[5] == pytest.approx(0.0, abs=1e-9)
    chosen = similar_initial_condition_demos(train, env, vs, 4)
    assert chosen[0] is train[3] and len(chosen) == 4
    order = np.argsort(dist, kind="stable")[:4]
    assert [d.name for d in chosen] == [train[i].name for i in order]


def test_missing_object_is_named(to_bin):
    train, test = to_bin
    vs = identify_motion_variables(train)
    env = Environment({"box": test.initial_environment().positions["box"]})
    with pytest.raises(TubeConstructionError, match=r"needs object 'bin'.*it has \['box'\]"):
        make_pft(train, env, vs)
    with pytest.raises(TubeConstructionError, match="needs object 'bin'"):
        extract_relevant_states(env, vs)


def test_too_few_demonstrations_and_bad_arguments(to_bin):
    train, test = to_bin
    env = test.initial_environment()
    vs = identify_motion_variables(train)
    with pytest.raises(
        TubeConstructionError, match=r"3 demonstration\(s\) given; a 2-D tube needs"
    ):
        make_pft(train[:3], env, vs)
    with pytest.raises(TubeConstructionError, match="n_similar = 2 is below the minimum of 4"):
        make_pft(train, env, vs, n_similar=2)
    with pytest.raises(TubeConstructionError, match="start is"):
        make_pft(train, env, vs, start=[1.0, 2.0, 3.0])
    with pytest.raises(TubeConstructionError, match="no demonstrations"):
        make_pft([], env, vs)
    flat = Demonstration(
        "flat", "to_bin", train[0].t, train[0].positions, np.zeros_like(train[0].contact)
    )
    with pytest.raises(KeyTimeMismatch):
        make_pft([*train, flat], env, vs)


def test_variables_as_json_objects(to_bin):
    train, test = to_bin
    env = test.initial_environment()
    vs = identify_motion_variables(train)
    a = make_pft(train, env, vs)
    b = make_pft(train, env, [v.to_obj() for v in vs])
    np.testing.assert_array_equal(a.mean, b.mean)


def test_quaternions_are_carried_into_a_3d_tube():
    from learner.rotations import quat_exp
    from pft.sim import box_task

    base = box_task.generate(5, 1)
    demos = []
    for d in base:
        angle = np.linspace(0.0, 0.8, d.n_samples)
        q = quat_exp(np.column_stack([np.zeros_like(angle), np.zeros_like(angle), angle]))
        demos.append(
            Demonstration(d.name, d.label, d.t, d.positions, d.contact, orientations={EFFECTOR: q})
        )
    tube = learn_pft(demos, base[0].initial_environment())
    assert tube.dim == 3
    assert tube.orientation is not None and tube.orientation["kind"] == "quaternion"
    q = np.asarray(tube.orientation["mean"])
    assert q.shape == (tube.n_steps, 4)
    np.testing.assert_allclose(np.linalg.norm(q, axis=1), 1.0, atol=1e-9)


def test_contact_schedule_majority_and_flicker_fallback():
    from learner.construction import _contact_schedule

    # three demonstrations, 6 steps; contact 0 0 1 1 0 0 by majority -> keys 0, 2, 4, 5
    frac = np.array([[0, 0, 1, 1, 0, 0], [0, 1, 1, 1, 0, 0], [0, 0, 1, 0, 0, 0]], float)
    key_step = np.array([[0, 2, 4, 5]] * 3)
    contact, keys = _contact_schedule(frac, key_step, 4, 6)
    assert contact.tolist() == [0, 0, 1, 1, 0, 0] and keys == [0, 2, 4, 5]
    # a flicker (0 1 0 1 0 0) gives too many changes: the median key steps are used instead
    frac = np.array([[0, 1, 0, 1, 0, 0]] * 3, float)
    contact, keys = _contact_schedule(frac, np.array([[0, 1, 4, 5]] * 3), 4, 6)
    assert keys == [0, 1, 4, 5]
    assert contact.tolist() == [0, 1, 1, 1, 0, 0]


def test_3d_similarity_counts_the_turn_the_normalisation_applies():
    from learner.similar import _chain_distance

    # chord (1, 0, 0) onto (0, 2, 2): scale 2 sqrt 2; the normalisation turns by yaw 90 deg
    # about z, then tilts 45 deg, R = Rx(45) Rz(90), trace cos 45, so the angle is
    # arccos((cos 45 - 1) / 2) = 98.4 deg (the plain angle between the chords is 90 deg)
    own = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]])
    new = np.array([[0.0, 0.0, 0.0], [0.0, 2.0, 2.0]])
    phi = np.arccos((np.cos(np.pi / 4) - 1.0) / 2.0)
    expected = np.log(2.0 * np.sqrt(2.0)) ** 2 + phi**2
    assert _chain_distance(own, new, 1e-9) == pytest.approx(expected, rel=1e-12)
    # a pure change of heading counts its angle, in 3D as in 2D
    turned = np.array([[0.0, 0.0, 0.0], [np.cos(2.5), np.sin(2.5), 0.0]])
    assert _chain_distance(own, turned, 1e-9) == pytest.approx(2.5**2, rel=1e-12)
    assert _chain_distance(own[:, :2], turned[:, :2], 1e-9) == pytest.approx(2.5**2, rel=1e-12)
