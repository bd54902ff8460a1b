"""The loop demonstrator: loops about the bin, clockwise or counter-clockwise."""

import numpy as np
import pytest

from learner.demonstration import Environment
from learner.demonstrators import loops
from learner.errors import LearnerError
from learner.keytimes import key_times
from learner.recognition import Recognizer


@pytest.fixture(scope="module")
def sets():
    return {m: loops.generate(m, 18, 0) for m in loops.MOTIONS}


def test_every_demonstration_is_a_loop_about_the_bin(sets):
    for motion, demos in sets.items():
        sign = -1 if motion == "loop_cw" else 1
        turns, radii = [], []
        for d in demos:
            k = key_times(d)
            assert len(k) == 4 and d.contact[k].tolist() == [0, 1, 0, 0]
            carry = d.effector[k[1] : k[2]]
            bin_ = d.positions["bin"][0]
            turns.append(sign * loops.winding_about(carry, bin_))
            dist = np.linalg.norm(carry - bin_, axis=1)
            radii.append(float(np.median(dist[len(dist) // 3 :])))
            # the box keeps its grip offset while held and stays where it was released
            offset = d.positions["box"][k[1] : k[2]] - d.effector[k[1] : k[2]]
            np.testing.assert_allclose(offset, np.repeat(offset[:1], len(offset), 0))
            after = d.positions["box"][k[2] :]
            np.testing.assert_allclose(after, np.repeat(after[:1], len(after), 0))
            assert np.all(np.diff(d.t) > 0)
        # one to two turns (plus the lead-in's bearing, up to ENTRY_SPREAD); the intended
        # radius is 1.3-1.8 and the lagging hand cuts a little inside it at speed
        assert 0.85 < min(turns) and max(turns) < 2.15
        assert max(turns) - min(turns) > 0.5  # the release point varies along the loop
        assert 1.05 < min(radii) and max(radii) < 1.95


def test_generation_is_deterministic_and_prefix_stable():
    a = loops.generate("loop_cw", 3, 11)
    b = loops.generate("loop_cw", 2, 11)
    for x, y in zip(a, b, strict=False):
        assert x.name == y.name
        np.testing.assert_array_equal(x.effector, y.effector)
    assert a[0].name == "loop_cw_000" and a[0].label == "loop_cw"
    assert not np.array_equal(loops.generate("loop_ccw", 1, 11)[0].effector[:5], a[0].effector[:5])


def test_mistakes_are_named():
    with pytest.raises(LearnerError, match="unknown motion 'loop_up'; available: loop_cw"):
        loops.generate("loop_up", 1, 0)
    with pytest.raises(LearnerError, match="needs 'bin'"):
        loops.demonstrate(
            "loop_cw", Environment({"box": np.zeros(2)}), loops.OPERATORS[0],
            np.random.default_rng(0),
        )  # fmt: skip
    with pytest.raises(LearnerError, match=">= 0"):
        loops.generate("loop_cw", -1, 0)


def test_held_out_loops_are_told_apart(sets):
    train = {m: d[:12] for m, d in sets.items()}
    tests = [d for m in loops.MOTIONS for d in sets[m][12:]]
    recognizer = Recognizer(train)
    for m in loops.MOTIONS:
        assert [f.describe() for f in recognizer.models[m].frames] == [
            "keys", "object(bin)", "keys"
        ]  # fmt: skip
    wrong = [d.name for d in tests if recognizer.classify(d) != d.label]
    assert wrong == []
