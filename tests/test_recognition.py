import numpy as np
import pytest

from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.demonstrators import sim2d
from learner.errors import LearnerError
from learner.recognition import Recognizer, tube_log_likelihood
from learner.tube import Tube, utc_now_iso


def line_tube(sigma):
    n = 5
    mean = np.column_stack([np.arange(n, dtype=float), np.zeros(n)])
    return Tube(
        label="line",
        dt=0.1,
        frame="world",
        mean=mean,
        covariance=np.tile(sigma**2 * np.eye(2), (n, 1, 1)),
        contact=np.zeros(n, np.int8),
        key_steps=[0, n - 1],
        variables=[],
        environment=Environment({}),
        n_demonstrations=3,
        created=utc_now_iso(),
    )


def test_log_likelihood_by_hand():
    tube = line_tube(0.5)
    # on the mean: log N(0; 0, 0.25 I) = -log(2 pi) - 2 log 0.5
    base = -np.log(2 * np.pi) - 2 * np.log(0.5)
    assert tube_log_likelihood(tube, tube.mean) == pytest.approx(base)
    # shifted sideways by 0.3: each step loses 0.3^2 / (2 * 0.25) = 0.18
    shifted = tube.mean + np.array([0.0, 0.3])
    assert tube_log_likelihood(tube, shifted) == pytest.approx(base - 0.18)
    # a slower test (every sample twice) scores the same: a mean per step, not a sum
    slow = np.repeat(shifted, 2, axis=0)
    assert tube_log_likelihood(tube, slow) == pytest.approx(base - 0.18)


@pytest.fixture(scope="module")
def table1():
    train = {m: sim2d.generate(m, 12, 31) for m in sim2d.TABLE1_MOTIONS}
    tests = {m: sim2d.generate(m, 15, 32)[12:] for m in sim2d.TABLE1_MOTIONS}
    return Recognizer(train), tests


def test_recognises_the_table1_motions(table1):
    recognizer, tests = table1
    for motion, demos in tests.items():
        for d in demos:
            ranked = recognizer.scores(d)
            assert ranked[0].label == motion, [(s.label, s.log_likelihood) for s in ranked]
            assert recognizer.classify(d) == motion
            assert [s.log_likelihood for s in ranked] == sorted(
                (s.log_likelihood for s in ranked), reverse=True
            )


def test_structure_mismatch_scores_minus_infinity(table1):
    recognizer, tests = table1
    d = tests["to_bin"][0]
    flat = Demonstration("flat", "?", d.t, d.positions, np.zeros_like(d.contact))
    ranked = recognizer.scores(flat)
    assert all(s.log_likelihood == -np.inf for s in ranked)
    assert "the test has 2 key times" in ranked[0].reason
    with pytest.raises(LearnerError, match="no label explains demonstration 'flat'"):
        recognizer.classify(flat)


def test_missing_object_scores_minus_infinity_for_that_label_only(table1):
    recognizer, tests = table1
    d = tests["to_x"][0]
    no_bin = Demonstration(
        "no_bin", "?", d.t, {k: v for k, v in d.positions.items() if k != "bin"}, d.contact
    )
    scores = {s.label: s for s in recognizer.scores(no_bin)}
    assert scores["to_bin"].log_likelihood == -np.inf
    assert "needs object 'bin'" in scores["to_bin"].reason
    assert np.isfinite(scores["to_x"].log_likelihood)
    assert recognizer.classify(no_bin) == "to_x"


def test_tubes_are_cached_per_relevant_scene(table1):
    recognizer, tests = table1
    d = tests["left_one"][0]
    env, start = d.initial_environment(), d.effector[0]
    a = recognizer.tubes("left_one", env, start)
    # left_one depends on the box only: moving the bin does not make a new tube
    moved = Environment({**env.positions, "bin": env.positions["bin"] + 1.0})
    assert recognizer.tubes("left_one", moved, start) is a
    assert recognizer.tubes("to_bin", moved, start) is not recognizer.tubes("to_bin", env, start)
    with pytest.raises(LearnerError, match="unknown label 'nope'"):
        recognizer.tubes("nope", env, start)


def test_clockwise_and_counter_clockwise_are_told_apart():
    train = {m: sim2d.generate(m, 12, 41) for m in ("encircle_cw", "encircle_ccw")}
    recognizer = Recognizer(train)
    for m in train:
        for d in sim2d.generate(m, 15, 42)[12:]:
            assert recognizer.classify(d) == m


def test_unusable_label_does_not_break_the_others():
    good = sim2d.generate("to_bin", 8, 5)
    mixed = sim2d.generate("to_x", 4, 6)
    mixed.append(
        Demonstration(
            "flat", "to_x", mixed[0].t, mixed[0].positions, np.zeros_like(mixed[0].contact)
        )
    )
    recognizer = Recognizer({"to_bin": good, "to_x": mixed})
    assert recognizer.models["to_x"].error
    scores = {s.label: s for s in recognizer.scores(sim2d.generate("to_bin", 9, 5)[8])}
    assert scores["to_x"].log_likelihood == -np.inf
    assert scores["to_x"].reason.startswith("label unusable")
    assert np.isfinite(scores["to_bin"].log_likelihood)
    with pytest.raises(LearnerError, match="labels without demonstrations"):
        Recognizer({"a": []})


def test_three_dimensional_test_against_planar_labels(table1):
    recognizer, tests = table1
    d = tests["to_bin"][0]
    three = Demonstration(
        "3d",
        "?",
        d.t,
        {k: np.column_stack([v, np.zeros(len(v))]) for k, v in d.positions.items()},
        d.contact,
    )
    assert all(s.log_likelihood == -np.inf for s in recognizer.scores(three))
    assert EFFECTOR in three.positions
