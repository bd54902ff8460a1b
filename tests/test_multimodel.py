import numpy as np
import pytest

from learner.construction import DEFAULT_FLOOR_RATIO, build_pft
from learner.demonstration import EFFECTOR, Demonstration, Environment
from learner.errors import TubeConstructionError
from learner.io.lasa import lasa_file, read_lasa
from learner.motion_vars import identify_motion_variables, scene_scale
from learner.multimodel import make_multi_pft, nearest_group, pattern_distances, split_patterns
from learner.recognition import Recognizer


def arc(name, start, bow, n, rng, label="mixed"):
    u = np.linspace(0.0, 1.0, n)[:, None]
    eff = (1 - u) * np.asarray(start, float) + np.outer(np.sin(np.pi * u[:, 0]), [0.0, bow])
    eff[:-1] += rng.normal(0.0, 0.05, size=(n - 1, 2))  # every stroke ends at the origin
    return Demonstration(name, label, 0.01 * np.arange(n), {EFFECTOR: eff}, np.zeros(n, np.int8))


def two_patterns(rng):
    """Strokes from the left and from the right, both bowing upwards (mirror images)."""
    left = [
        arc(f"l{k}", (-20 + rng.normal(0, 0.5), 0), 8 + rng.normal(0, 0.3), 60 + k, rng)
        for k in range(3)
    ]
    right = [
        arc(f"r{k}", (20 + rng.normal(0, 0.5), 0), 8 + rng.normal(0, 0.3), 62 + k, rng)
        for k in range(3)
    ]
    return left + right


def test_two_mirror_patterns_split():
    demos = two_patterns(np.random.default_rng(0))
    vs = identify_motion_variables(demos)
    split = split_patterns(demos, vs)
    assert split.groups == [[0, 1, 2], [3, 4, 5]]
    assert split.ratio >= split.split_ratio
    d = split.distances
    np.testing.assert_allclose(d, d.T)
    assert np.all(np.diag(d) == 0.0)
    assert d[:3, 3:].min() > 2 * max(d[:3, :3].max(), d[3:, 3:].max())


def test_one_pattern_stays_whole():
    rng = np.random.default_rng(1)
    demos = [
        arc(f"a{k}", (-20 + rng.normal(0, 1), 0), 8 + rng.normal(0, 0.5), 60 + k, rng)
        for k in range(6)
    ]
    split = split_patterns(demos, identify_motion_variables(demos))
    assert split.groups == [list(range(6))]
    assert split.n_groups == 1


@pytest.mark.parametrize(
    ("shape", "groups"),
    [
        ("Multi_Models_1", [[0, 1, 2], [3, 4], [5, 6]]),
        ("Multi_Models_2", [[0, 1, 2, 3], [4, 5, 6]]),
        ("Multi_Models_3", [[0, 1, 2, 3], [4, 5, 6]]),
        ("Multi_Models_4", [[0, 1, 2, 3], [4, 5, 6]]),
    ],
)
def test_lasa_multi_models_split_into_their_patterns(shape, groups):
    demos = read_lasa(lasa_file(shape))
    split = split_patterns(demos, identify_motion_variables(demos))
    assert split.groups == groups
    # measured 16.1, 28.4, 28.5 and 19.0 (docs/learner.md): at least twice the threshold
    assert split.ratio > 2 * split.split_ratio == 12.0


@pytest.mark.parametrize("shape", ["CShape", "Leaf_1", "Line", "Zshape"])
def test_lasa_single_shapes_stay_whole(shape):
    demos = read_lasa(lasa_file(shape))
    split = split_patterns(demos, identify_motion_variables(demos))
    assert split.n_groups == 1
    assert split.ratio < 4.0  # the largest of any single shape, Line, is 3.72


def test_a_single_demonstration_gets_the_pooled_covariance():
    demos = two_patterns(np.random.default_rng(2))
    vs = identify_motion_variables(demos)
    groups = [demos[:3], demos[3:4]]
    env = Environment({})
    start = demos[3].effector[0]
    tubes = make_multi_pft(groups, env, vs, start=start)
    big_l = scene_scale(demos[:4])  # the scale of the groups given
    ref = build_pft(demos[:3], env, vs, start=start, scale=big_l, min_demos=1)
    dev = ref.aligned - ref.aligned.mean(axis=0)
    pooled = np.einsum("knd,kne->de", dev, dev) / dev.shape[1] / 2  # weight n_g - 1 = 2
    floor = (DEFAULT_FLOOR_RATIO * big_l) ** 2
    w, v = np.linalg.eigh(pooled)
    pooled = (v * np.maximum(w, floor)) @ v.T
    single = tubes[1]
    np.testing.assert_allclose(
        single.covariance, np.tile(pooled, (single.n_steps, 1, 1)), rtol=1e-9, atol=1e-15
    )
    np.testing.assert_allclose(single.mean[0], start, atol=1e-12)
    # the group of three (< d + 2 = 4) is shrunk too: ((3 - 1) S + 1 * pooled) / 3
    np.testing.assert_allclose(
        tubes[0].covariance[0],
        (2 * ref.tube.covariance[0] + pooled) / 3,
        rtol=1e-6,
        atol=floor * 1e-6,
    )


def test_nearest_group_follows_the_start():
    demos = two_patterns(np.random.default_rng(3))
    vs = identify_motion_variables(demos)
    groups = [demos[:3], demos[3:]]
    assert nearest_group(groups, Environment({}), vs, start=[-19.0, 0.5]) == 0
    assert nearest_group(groups, Environment({}), vs, start=[21.0, -0.5]) == 1


def test_recogniser_scores_a_split_label_by_its_best_sub_tube():
    rng = np.random.default_rng(4)
    mixed = two_patterns(rng)
    other = [
        arc(
            f"o{k}",
            (0, 20 + rng.normal(0, 0.5)),
            8 + rng.normal(0, 0.3),
            60 + k,
            rng,
            label="other",
        )
        for k in range(6)
    ]
    test = mixed[4]
    recognizer = Recognizer({"mixed": mixed[:4] + mixed[5:], "other": other})
    assert len(recognizer.models["mixed"].groups) == 2
    ranked = recognizer.scores(test)
    assert ranked[0].label == "mixed"
    assert ranked[0].group == 1


def test_bad_arguments():
    demos = two_patterns(np.random.default_rng(5))
    vs = identify_motion_variables(demos)
    with pytest.raises(TubeConstructionError, match="split_ratio must be a number > 1"):
        split_patterns(demos, vs, split_ratio=1.0)
    with pytest.raises(TubeConstructionError, match=r"distances have shape \(2, 2\)"):
        split_patterns(demos, vs, distances=np.zeros((2, 2)))
    assert pattern_distances(demos[:1], vs).shape == (1, 1)
