"""Recognition on demonstrations from a generator written here, independent of the project's.

The human model differs from both :mod:`learner.demonstrators.sim2d` (minimum-jerk strokes,
AR(1) tremor, jittered sampling) and :mod:`learner.demonstrators.loops` (a servo following an
intended point): every movement is a *primary submovement* that covers 85-95 % of the way with
a sin^2 speed profile and a duration by Fitts' law, then a *corrective submovement* onto the
target; the hand's noise is white noise through a first-order low-pass filter (slow drift);
samples come at exactly 60 Hz. Scenes are drawn by rules of their own.

Motions: the three of Table I (box to the bin, one unit left, to the mark x at (5, 5)) and
the loop of the issue: the operator carries the box to the bin's side, goes once around the
bin at a radius of his choosing (1.3-1.8 units) starting at the bin's bearing from the box,
and releases the box where the loop began, clockwise or counter-clockwise. The bars: held-out
loops >= 95 % and Table I >= 95 %.
"""

import numpy as np
import pytest

from learner.demonstration import EFFECTOR, Demonstration
from learner.recognition import Recognizer

RATE = 60.0
X_MARK = np.array([5.0, 5.0])
TABLE1 = ("to_bin", "left_one", "to_x")
LOOPS = ("loop_cw", "loop_ccw")


class Hand:
    """Submovements at 60 Hz, contact flags, low-pass filtered drift added at the end."""

    def __init__(self, start, rng):
        self.rng = rng
        self.p = [np.asarray(start, float)]
        self.c = [0]
        self.contact = 0
        self.speed = rng.uniform(0.8, 1.25)  # this operator's pace for the demonstration

    def _sample(self, pts):
        self.p.extend(pts)
        self.c.extend([self.contact] * len(pts))

    def _profile(self, duration):
        n = max(round(duration * RATE), 2)
        u = np.linspace(0.0, 1.0, n + 1)[1:]
        return u - np.sin(2 * np.pi * u) / (2 * np.pi)  # integral of sin^2: 0 -> 1, smooth

    def move(self, target, bow=0.0):
        a, b = self.p[-1], np.asarray(target, float)
        dist = float(np.linalg.norm(b - a))
        if dist < 1e-9:
            return
        frac = self.rng.uniform(0.85, 0.95)
        mid = a + frac * (b - a)
        fitts = (0.15 + 0.12 * np.log2(2.0 * dist / 0.1 + 1.0)) / self.speed
        s = self._profile(fitts)
        normal = np.array([-(b - a)[1], (b - a)[0]])
        self._sample(a + np.outer(s, mid - a) + np.outer(bow * np.sin(np.pi * s), normal))
        s = self._profile(self.rng.uniform(0.15, 0.3))  # the correction
        self._sample(mid + np.outer(s, b - mid))

    def around(self, center, turns):
        """Once (or ``turns``) around ``center`` from where the hand is, signed turns."""
        rel = self.p[-1] - center
        r, th0 = float(np.hypot(*rel)), float(np.arctan2(rel[1], rel[0]))
        s = self._profile(abs(turns) * 2 * np.pi * r / (2.2 * self.speed))
        th = th0 + 2 * np.pi * turns * s
        wob = 1.0 + self.rng.uniform(-0.04, 0.04) * np.sin(2 * np.pi * s)
        self._sample(center + np.column_stack([r * wob * np.cos(th), r * wob * np.sin(th)]))

    def wait(self, seconds):
        self._sample([self.p[-1]] * max(round(seconds * RATE), 1))

    def finish(self):
        eff = np.array(self.p)
        drift = np.zeros_like(eff)
        noise = self.rng.normal(0.0, 0.012, size=eff.shape)
        for i in range(1, len(eff)):
            drift[i] = 0.9 * drift[i - 1] + noise[i]
        return eff + drift, np.array(self.c, np.int8)


def scene(motion, rng):
    if motion in LOOPS:
        bin_ = rng.uniform(3.6, 6.4, size=2)
        ang = rng.uniform(-np.pi, np.pi)
        box = bin_ + rng.uniform(2.6, 3.6) * np.array([np.cos(ang), np.sin(ang)])
        return box, bin_
    while True:
        box, bin_ = rng.uniform(1.5, 8.5, size=(2, 2))
        if np.linalg.norm(box - bin_) > 2.5 and np.linalg.norm(box - X_MARK) > 1.5:
            return box, bin_


def demonstrate(motion, name, rng):
    box, bin_ = scene(motion, rng)
    while True:
        start = rng.uniform(0.5, 9.5, size=2)
        if np.linalg.norm(start - box) > 1.5:
            break
    hand = Hand(start, rng)
    hand.move(box + rng.normal(0.0, 0.03, size=2), bow=rng.normal(0.0, 0.1))
    hand.wait(rng.uniform(0.1, 0.3))
    grip = box - hand.p[-1]
    i_grasp = len(hand.p)
    hand.contact = 1
    hand.wait(rng.uniform(0.05, 0.1))
    if motion in LOOPS:
        radius = rng.uniform(1.3, 1.8)
        entry = bin_ + radius * (box - bin_) / np.linalg.norm(box - bin_)  # the bin's side
        hand.move(entry)
        hand.around(bin_, -1.0 if motion == "loop_cw" else 1.0)
    else:
        target = {"to_bin": bin_, "left_one": box + np.array([-1.0, 0.0]), "to_x": X_MARK}
        hand.move(target[motion] - grip + rng.normal(0.0, 0.08, size=2), bow=rng.normal(0, 0.1))
    hand.wait(rng.uniform(0.05, 0.15))
    i_release = len(hand.p)
    hand.contact = 0
    hand.wait(rng.uniform(0.05, 0.1))
    away = rng.uniform(-np.pi, np.pi)
    hand.move(hand.p[-1] + rng.uniform(0.4, 1.2) * np.array([np.cos(away), np.sin(away)]))
    eff, contact = hand.finish()
    n = len(eff)
    held = np.empty_like(eff)
    held[:i_grasp] = box
    held[i_grasp:i_release] = eff[i_grasp:i_release] + grip
    held[i_release:] = held[i_release - 1]
    positions = {EFFECTOR: eff, "box": held, "bin": np.tile(bin_, (n, 1)),
                 "x": np.tile(X_MARK, (n, 1))}  # fmt: skip
    return Demonstration(name, motion, np.arange(n) / RATE, positions, contact)


def generate(motions, n, seed):
    out = {}
    for k, m in enumerate(motions):
        rng = np.random.default_rng([seed, 4242, k])
        out[m] = [demonstrate(m, f"{m}_{i:02d}", rng) for i in range(n)]
    return out


def _accuracy(motions, n_train, n_test, seed):
    sets = generate(motions, n_train + n_test, seed)
    recognizer = Recognizer({m: d[:n_train] for m, d in sets.items()})
    tests = [d for m in motions for d in sets[m][n_train:]]
    wrong = [(d.name, recognizer.classify(d)) for d in tests if recognizer.classify(d) != d.label]
    return 1.0 - len(wrong) / len(tests), wrong, recognizer


def test_the_generator_makes_what_it_says():
    sets = generate(LOOPS, 2, 0)
    for m, demos in sets.items():
        for d in demos:
            assert np.all(np.diff(d.t) == pytest.approx(1 / RATE))
            carry = d.effector[d.contact == 1]
            rel = carry - d.positions["bin"][0]
            ang = np.unwrap(np.arctan2(rel[:, 1], rel[:, 0]))
            turns = (ang[-1] - ang[0]) / (2 * np.pi)
            assert turns == pytest.approx(-1.0 if m == "loop_cw" else 1.0, abs=0.15)


def test_held_out_loops_of_the_independent_demonstrator():
    accuracy, wrong, recognizer = _accuracy(LOOPS, 12, 8, 1)
    assert accuracy >= 0.95, wrong
    assert all(f.describe() == "object(bin)" for m in LOOPS
               for f in recognizer.models[m].frames[1:2])  # fmt: skip


def test_table1_of_the_independent_demonstrator():
    accuracy, wrong, _ = _accuracy(TABLE1, 12, 6, 2)
    assert accuracy >= 0.95, wrong
