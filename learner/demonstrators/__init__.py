"""Scripted demonstrators: simulated people who demonstrate a motion in a 2D scene.

:mod:`learner.demonstrators.sim2d` holds the scenes and operators of the paper's 2D
experiments; :mod:`learner.demonstrators.strokes` what the paper's demonstrators share (human
strokes: minimum jerk, time warp, tremor, the recorder). :mod:`learner.demonstrators.loops`
is a demonstrator of its own, sharing none of their code: loops about the bin, clockwise or
counter-clockwise, whose radius, entry, number of turns, release point and speed vary.
"""
