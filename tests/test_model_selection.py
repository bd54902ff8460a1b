"""The covariance floor and the number of demonstrations, chosen by cross-validation."""

import dataclasses

import numpy as np
import pytest

from learner.construction import build_pft
from learner.covariance import regularize_covariances
from learner.demonstrators import sim2d
from learner.model_selection import FLOOR_GRID, TubeSettings, floor_scores, select_tube_settings
from learner.motion_vars import identify_motion_variables, scene_scale
from learner.recognition import LabelModel, Recognizer, common_floor, tube_log_likelihood


@pytest.fixture(scope="module")
def to_x():
    return sim2d.generate("to_x", 12, 21)


def test_one_match_scores_every_floor_as_the_recogniser_would(to_x):
    train, test = to_x[:11], to_x[11]
    variables = identify_motion_variables(train)
    big_l = scene_scale(train)
    env, start = test.initial_environment(), test.effector[0]
    low = build_pft(train, env, variables, start=start, scale=big_l, floor_ratio=0.0025).tube
    floors = [0.0025, 0.01, 0.04]
    got = floor_scores(low, test.effector, (np.array(floors) * big_l) ** 2)
    for f, value in zip(floors, got, strict=True):
        made = build_pft(train, env, variables, start=start, scale=big_l, floor_ratio=f).tube
        assert value == pytest.approx(tube_log_likelihood(made, test.effector), rel=1e-9)
        lifted = dataclasses.replace(
            low, covariance=regularize_covariances(low.covariance, (f * big_l) ** 2)
        )
        assert value == pytest.approx(tube_log_likelihood(lifted, test.effector), rel=1e-9)


def test_the_choice_and_its_evidence(to_x):
    variables = identify_motion_variables(to_x)
    st = select_tube_settings(to_x, variables)
    assert st.floor_ratio in FLOOR_GRID
    assert st.candidates == [10, 11]  # the paper's 10 most similar, or all 11 others
    assert st.scores.shape == (2, len(FLOOR_GRID)) and np.isfinite(st.scores).all()
    assert len(st.folds) == 8 and len(set(st.folds)) == 8
    c, f = np.unravel_index(int(np.argmax(st.scores)), st.scores.shape)
    assert st.floor_ratio == FLOOR_GRID[f]
    assert st.all_demos == (c == 1) and st.n_similar == (12 if c == 1 else None)
    # the held-out scores rise from the narrowest floor and fall again: a real optimum
    row = st.scores[c]
    assert row[0] < row[f] and (f == len(row) - 1 or row[-1] < row[f])
    assert st.to_obj()["floor_ratio"] == st.floor_ratio
    few = select_tube_settings(to_x[:2], variables)
    assert few.floor_ratio == 0.02 and few.n_similar is None and few.folds == []


def _model(label, scores):
    st = TubeSettings(0.0, None, False, np.array([0.01, 0.02, 0.04]), [10], np.array([scores]),
                      [])  # fmt: skip
    return LabelModel(label, [], [], 4, np.zeros(4, np.int8), [], 1.0, "", [], st)


def test_one_floor_for_every_label_by_the_sum_of_their_scores():
    # label a alone would take 0.01, label b 0.04; the sum is best at 0.02
    models = [_model("a", [1.0, 0.9, -2.0]), _model("b", [-3.0, 0.5, 0.6])]
    assert common_floor(models) == 0.02
    assert common_floor([_model("a", [1.0, 0.9, -2.0])]) == 0.01
    assert common_floor([]) is None


def test_the_recogniser_uses_the_chosen_floor_unless_told(to_x):
    train = {"to_x": to_x[:10], "to_bin": sim2d.generate("to_bin", 10, 22)}
    chosen = Recognizer(train)
    assert chosen.chosen_floor in FLOOR_GRID
    assert chosen.settings_of("to_x")[1] == chosen.chosen_floor
    told = Recognizer(train, floor_ratio=0.03, n_similar=6)
    assert told.settings_of("to_bin") == (6, 0.03)
    plain = Recognizer(train, cross_validate=False)
    assert plain.models["to_x"].settings is None and plain.settings_of("to_x") == (None, 0.02)
    tube = chosen.tubes("to_x", to_x[11].initial_environment(), to_x[11].effector[0])[0]
    assert not isinstance(tube, Exception)
    floor = chosen.chosen_floor * chosen.models["to_x"].scale
    assert np.min(np.linalg.eigvalsh(tube.covariance)) >= floor**2 * (1 - 1e-9)
