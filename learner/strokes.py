"""Timing of a human stroke, shared by the scripted demonstrators (2D mouse, 3D teleoperator).

A person's point-to-point movement follows a minimum-jerk speed profile (Flash & Hogan, 1985);
real strokes are uneven around it, which :func:`time_warp` adds as a smooth random monotone
re-timing.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from learner.demonstration import FloatArray


def min_jerk(s: FloatArray) -> FloatArray:
    """Minimum-jerk progress ``10 s^3 - 15 s^4 + 6 s^5`` of a phase s in [0, 1], same shape."""
    return s**3 * (10.0 + s * (-15.0 + 6.0 * s))


def time_warp(rng: np.random.Generator, amplitude: float) -> Callable[[FloatArray], FloatArray]:
    """A random smooth monotone map of [0, 1] onto itself (uneven speed along a stroke).

    Args:
        rng: the random source.
        amplitude: largest relative speed change of each of the two harmonics; below 0.5 the
            map stays monotone (its derivative is at least ``1 - 2 * amplitude``).

    Returns:
        The map, applied element-wise to a phase array in [0, 1].
    """
    amp = rng.uniform(-amplitude, amplitude, size=2)
    phase = rng.uniform(0.0, 2 * np.pi, size=2)

    def warp(tau: FloatArray) -> FloatArray:
        out = tau.copy()
        for k in range(2):
            w = 2 * np.pi * (k + 1)
            out = out + amp[k] / w * (np.sin(w * tau + phase[k]) - np.sin(phase[k]))
        return np.clip(out, 0.0, 1.0)

    return warp
