import numpy as np
import pytest

from learner.demonstration import EFFECTOR, Demonstration
from learner.errors import KeyTimeMismatch, MotionVariableError
from learner.keytimes import contact_at_keys, key_time_table, key_times


def make(name, contact):
    contact = np.asarray(contact, dtype=np.int8)
    n = contact.shape[0]
    return Demonstration(
        name=name,
        label="test",
        t=0.1 * np.arange(n),
        positions={EFFECTOR: np.zeros((n, 2))},
        contact=contact,
    )


def contact_changing_at(n, changes_1based):
    """Contact flags of n samples that change at the given 1-based steps (paper notation)."""
    c = np.zeros(n, dtype=np.int8)
    state = 0
    for step in range(2, n + 1):
        if step in changes_1based:
            state = 1 - state
        c[step - 1] = state
    return c


def test_paper_example():
    d1 = make("demo1", contact_changing_at(20, {2, 8}))
    d2 = make("demo2", contact_changing_at(25, {3, 12}))
    table = key_time_table([d1, d2])
    # the paper's [[1, 2, 8, 20], [1, 3, 12, 25]] in 1-based numbering
    assert (table + 1).tolist() == [[1, 2, 8, 20], [1, 3, 12, 25]]
    assert table.tolist() == [[0, 1, 7, 19], [0, 2, 11, 24]]
    assert contact_at_keys([d1, d2], table).tolist() == [0, 1, 0, 0]


def test_no_contact_gives_first_and_last():
    assert key_times(make("a", np.zeros(7))) == [0, 6]


def test_change_at_last_sample_is_not_counted_twice():
    assert key_times(make("a", [0, 0, 0, 1])) == [0, 3]


def test_one_sample():
    assert key_times(make("a", [0])) == [0]


def test_mismatch_names_the_demonstrations():
    a = make("alpha", [0, 1, 1, 0, 0])
    b = make("beta", [0, 0, 0, 0, 0])
    c = make("gamma", [0, 1, 0, 0, 0])
    with pytest.raises(KeyTimeMismatch) as err:
        key_time_table([a, b, c])
    assert err.value.counts == {"alpha": 4, "beta": 2, "gamma": 4}
    assert "2 key times: beta" in str(err.value)
    assert "4 key times: alpha, gamma" in str(err.value)


def test_duplicate_names_are_made_unique():
    with pytest.raises(KeyTimeMismatch) as err:
        key_time_table([make("d", [0, 1, 0]), make("d", [0, 0, 0])])
    assert err.value.counts == {"d#0": 3, "d#1": 2}


def test_contact_pattern_must_agree():
    a = make("a", [0, 1, 1, 0])
    b = make("b", [1, 0, 0, 1])
    table = key_time_table([a, b])
    with pytest.raises(MotionVariableError, match=r"'a' has \[0, 1, 0\], 'b' has \[1, 0, 1\]"):
        contact_at_keys([a, b], table)


def test_empty_set_and_bad_contact_shape():
    with pytest.raises(MotionVariableError, match="no demonstrations"):
        key_time_table([])
    bad = Demonstration(
        name="bad",
        label="x",
        t=np.arange(3.0),
        positions={EFFECTOR: np.zeros((3, 2))},
        contact=np.zeros(2, dtype=np.int8),
    )
    with pytest.raises(MotionVariableError, match=r"contact has shape \(2,\), expected \(3,\)"):
        key_times(bad)
