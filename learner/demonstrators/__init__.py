"""Scripted demonstrators: simulated people who demonstrate a motion in a 2D scene.

:mod:`learner.demonstrators.sim2d` holds the scenes and operators of the paper's 2D
experiments; :mod:`learner.demonstrators.strokes` what every scripted demonstrator shares (human
strokes: minimum jerk, time warp, tremor, the recorder).
"""
