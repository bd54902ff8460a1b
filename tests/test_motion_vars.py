import numpy as np
import pytest

from learner.demonstration import EFFECTOR, Demonstration
from learner.demonstrators import sim2d
from learner.errors import KeyTimeMismatch, MotionVariableError
from learner.motion_vars import (
    MotionVariable,
    analyze_motion_variables,
    identify_motion_variables,
    relevant_objects,
    scene_scale,
    variables_from_obj,
)
from learner.rotations import quat_exp, quat_log

# Hand-made scenes: box and bin anywhere, x fixed at (5, 5); straight strokes.
BOXES = [(1.0, 1.0), (8.0, 2.0), (2.0, 7.0), (6.0, 8.0), (4.0, 3.0)]
BINS = [(7.0, 7.0), (2.0, 9.0), (9.0, 4.0), (1.0, 2.0), (8.0, 8.0)]
STARTS = [(9.0, 1.0), (1.0, 5.0), (6.0, 1.0), (9.0, 9.0), (0.0, 9.0)]
AWAY = [(0.5, 0.5), (9.5, 9.5), (0.5, 9.5), (9.5, 0.5), (5.0, 0.5)]


def line(a, b, n):
    a, b = np.asarray(a, float), np.asarray(b, float)
    return a + np.linspace(0.0, 1.0, n)[:, None] * (b - a)


def pick_place(k, release, after, n=(6, 8, 5), yaw=None, quat=None):
    """start -> box (grasp) -> release (carry) -> after; contact during the carry."""
    start, box, bin_ = STARTS[k], BOXES[k], BINS[k]
    eff = np.vstack(
        [line(start, box, n[0]), line(box, release, n[1])[1:], line(release, after, n[2])[1:]]
    )
    m = eff.shape[0]
    g, r = n[0] - 1, n[0] + n[1] - 2
    contact = np.zeros(m, dtype=np.int8)
    contact[g:r] = 1
    boxp = np.tile(np.asarray(box, float), (m, 1))
    boxp[g:r] = eff[g:r]
    boxp[r:] = eff[r - 1]
    orientations = {}
    if yaw is not None:
        orientations[EFFECTOR], orientations["bin"] = yaw(m, g, r)
    if quat is not None:
        orientations[EFFECTOR] = quat(m, g, r)
    return Demonstration(
        name=f"d{k}",
        label="test",
        t=0.05 * np.arange(m),
        positions={
            EFFECTOR: eff,
            "box": boxp,
            "bin": np.tile(np.asarray(bin_, float), (m, 1)),
            "x": np.tile([5.0, 5.0], (m, 1)),
        },
        contact=contact,
        orientations=orientations,
    )


def to_bin_set():
    return [pick_place(k, BINS[k], AWAY[k]) for k in range(5)]


def summary(variables):
    return {(v.kind, v.quantity, v.key, v.ref_key, v.object) for v in variables}


def test_to_bin_by_hand():
    vs = identify_motion_variables(to_bin_set())
    assert summary(vs) == {
        ("relobj", "position", 1, None, "box"),
        ("relobj", "position", 2, None, "bin"),
    }
    for v in vs:
        np.testing.assert_allclose(v.mean, [0.0, 0.0], atol=1e-12)
        np.testing.assert_allclose(v.cov, np.zeros((2, 2)), atol=1e-12)
    assert relevant_objects(vs) == ["bin", "box"]


def test_left_one_by_hand():
    demos = [pick_place(k, np.add(BOXES[k], (-1.0, 0.0)), AWAY[k]) for k in range(5)]
    vs = identify_motion_variables(demos)
    assert summary(vs) == {
        ("relobj", "position", 1, None, "box"),
        ("relmot", "position", 2, 1, None),
    }
    rel = next(v for v in vs if v.kind == "relmot")
    np.testing.assert_allclose(rel.mean, [-1.0, 0.0], atol=1e-12)


def test_to_x_prefers_abs_over_the_fixed_landmark():
    demos = [pick_place(k, (5.0, 5.0), AWAY[k]) for k in range(5)]
    analysis = analyze_motion_variables(demos)
    assert summary(analysis.variables) == {
        ("relobj", "position", 1, None, "box"),
        ("abs", "position", 2, None, None),
    }
    np.testing.assert_allclose(analysis.variables[-1].mean, [5.0, 5.0], atol=1e-12)
    x_at_release = [
        c
        for c in analysis.candidates
        if c.variable.kind == "relobj" and c.variable.object == "x" and c.variable.key == 2
    ]
    assert [c.status for c in x_at_release] == ["redundant"]
    assert "abs position @ key 2" in x_at_release[0].note


def test_box_in_hand_is_trivial_at_release_but_not_at_grasp():
    analysis = analyze_motion_variables(to_bin_set())
    assert analysis.carried == {1: "box"}
    status = {
        c.variable.key: c.status
        for c in analysis.candidates
        if c.variable.kind == "relobj" and c.variable.object == "box"
    }
    assert status[1] == "relevant"
    assert status[2] == "trivial"


def test_resting_after_release_adds_no_variable():
    # the effector stays where it released: the last key coincides with the release key
    demos = [pick_place(k, BINS[k], BINS[k]) for k in range(5)]
    analysis = analyze_motion_variables(demos)
    assert summary(analysis.variables) == {
        ("relobj", "position", 1, None, "box"),
        ("relobj", "position", 2, None, "bin"),
    }
    at_end = [c for c in analysis.candidates if c.variable.key == 3 and c.status != "wide"]
    assert at_end and all(c.status in ("redundant", "trivial") for c in at_end)
    assert any("coincides with key 2" in c.note for c in at_end)


def test_threshold_does_not_depend_on_units():
    demos = to_bin_set()
    big = [
        Demonstration(
            d.name, d.label, d.t, {k: 1000.0 * v for k, v in d.positions.items()}, d.contact
        )
        for d in demos
    ]
    a, b = analyze_motion_variables(demos), analyze_motion_variables(big)
    assert summary(a.variables) == summary(b.variables)
    assert b.scale == pytest.approx(1000.0 * a.scale)
    assert b.position_threshold == pytest.approx(1000.0 * a.position_threshold)
    wide = {c.variable.describe(): c.status for c in a.candidates}
    assert wide == {c.variable.describe(): c.status for c in b.candidates}


def test_scene_scale_is_rms_distance_from_centroid():
    # one demo, two points: effector at (0,0),(2,0); object at (1,1),(1,1): centroid (1, 0.5)
    d = Demonstration(
        "a",
        "t",
        np.array([0.0, 1.0]),
        {EFFECTOR: np.array([[0.0, 0.0], [2.0, 0.0]]), "o": np.array([[1.0, 1.0], [1.0, 1.0]])},
        np.zeros(2, np.int8),
    )
    # squared distances: 1.25, 1.25, 0.25, 0.25 -> mean 0.75
    assert scene_scale([d]) == pytest.approx(np.sqrt(0.75))


def test_relevance_moves_the_threshold():
    demos = sim2d.generate("to_bin", 12, 5)
    tight = identify_motion_variables(demos, relevance=0.001)
    assert tight == []
    analysis = analyze_motion_variables(demos, relevance=0.3)
    assert analysis.position_threshold == pytest.approx(0.3 * analysis.scale)
    assert all(
        c.spread < analysis.position_threshold
        for c in analysis.candidates
        if c.status == "relevant"
    )


@pytest.mark.parametrize(
    ("motion", "expected"),
    [
        ("to_bin", {("relobj", 1, None, "box"), ("relobj", 2, None, "bin")}),
        ("left_one", {("relobj", 1, None, "box"), ("relmot", 2, 1, None)}),
        ("to_x", {("relobj", 1, None, "box"), ("abs", 2, None, None)}),
        ("encircle_cw", {("relobj", 1, None, "box"), ("relobj", 2, None, "bin")}),
    ],
)
def test_simulated_table1_sets(motion, expected):
    for seed in (1, 2):
        vs = identify_motion_variables(sim2d.generate(motion, 30, seed))
        assert {(v.kind, v.key, v.ref_key, v.object) for v in vs} == expected
    if motion == "left_one":
        rel = next(v for v in vs if v.kind == "relmot")
        np.testing.assert_allclose(rel.mean, [-1.0, 0.0], atol=0.1)
    if motion == "to_x":
        np.testing.assert_allclose(vs[-1].mean, [5.0, 5.0], atol=0.1)


def test_lasa_like_end_point_is_abs():
    rng = np.random.default_rng(0)
    demos = []
    for k in range(5):
        start = rng.uniform(-30, 30, size=2)
        eff = line(start, (0.0, 0.0), 50) + np.outer(np.sin(np.linspace(0, np.pi, 50)), [3.0, -2.0])
        demos.append(
            Demonstration(
                f"s{k}", "shape", 0.01 * np.arange(50), {EFFECTOR: eff}, np.zeros(50, np.int8)
            )
        )
    vs = identify_motion_variables(demos)
    assert summary(vs) == {("abs", "position", 1, None, None)}
    np.testing.assert_allclose(vs[0].mean, [0.0, 0.0], atol=1e-12)


def test_yaw_relative_to_the_bin():
    rng = np.random.default_rng(3)
    bin_yaw = rng.uniform(-np.pi, np.pi, size=5)

    def yaw_for(k):
        def yaw(m, g, r):
            y = rng.uniform(-np.pi, np.pi, size=m)
            y[r] = bin_yaw[k] + 0.3  # aligned with the bin at the release
            return y, np.full(m, bin_yaw[k])

        return yaw

    demos = [pick_place(k, BINS[k], AWAY[k], yaw=yaw_for(k)) for k in range(5)]
    vs = identify_motion_variables(demos)
    ori = [v for v in vs if v.quantity == "orientation"]
    assert summary(ori) == {("relobj", "orientation", 2, None, "bin")}
    assert ori[0].mean == pytest.approx([0.3])


def test_quaternion_absolute_at_grasp():
    rng = np.random.default_rng(4)
    q0 = quat_exp([0.0, 0.0, 1.0])  # 1 rad about z

    def quat(m, g, r):
        q = quat_exp(rng.normal(0.0, 1.0, size=(m, 3)))
        q[g] = -q0 if rng.random() < 0.5 else q0  # the sign of a quaternion does not matter
        return q

    demos = [pick_place(k, BINS[k], AWAY[k], quat=quat) for k in range(5)]
    ori = [v for v in identify_motion_variables(demos) if v.quantity == "orientation"]
    assert summary(ori) == {("abs", "orientation", 1, None, None)}
    np.testing.assert_allclose(ori[0].mean, quat_log(q0), atol=1e-9)
    np.testing.assert_allclose(ori[0].cov, np.zeros((3, 3)), atol=1e-12)


def test_json_round_trip_and_validation():
    vs = identify_motion_variables(to_bin_set())
    objs = [v.to_obj() for v in vs]
    assert objs[0] == {
        "kind": "relobj",
        "quantity": "position",
        "key": 1,
        "ref_key": None,
        "object": "box",
        "mean": [0.0, 0.0],
        "covariance": [[0.0, 0.0], [0.0, 0.0]],
    }
    back = variables_from_obj(objs)
    assert summary(back) == summary(vs)
    with pytest.raises(MotionVariableError, match="unknown motion variable kind 'near'"):
        MotionVariable.from_obj({**objs[0], "kind": "near"})
    with pytest.raises(MotionVariableError, match="relmot at key 2 needs ref_key"):
        MotionVariable.from_obj({**objs[0], "kind": "relmot", "object": None, "key": 2})
    with pytest.raises(MotionVariableError, match="needs an object name"):
        MotionVariable.from_obj({**objs[0], "object": None})
    with pytest.raises(MotionVariableError, match=r"covariance \(1, 1\)"):
        MotionVariable.from_obj({**objs[0], "covariance": [[1.0]]})
    with pytest.raises(MotionVariableError, match="must be a list"):
        variables_from_obj("abs")


def test_bad_inputs():
    demos = to_bin_set()
    with pytest.raises(MotionVariableError, match="at least 2 demonstrations"):
        identify_motion_variables(demos[:1])
    with pytest.raises(MotionVariableError, match="relevance must be a positive number"):
        identify_motion_variables(demos, relevance=0.0)
    no_contact = Demonstration(
        "flat", "test", demos[0].t, demos[0].positions, np.zeros_like(demos[0].contact)
    )
    with pytest.raises(KeyTimeMismatch, match="2 key times: flat"):
        identify_motion_variables([*demos, no_contact])
