"""What the scripted demonstrators (2D mouse, 3D teleoperator) share: human strokes, recorded.

A person's point-to-point movement follows a minimum-jerk speed profile (Flash & Hogan, 1985);
real strokes are uneven around it, which :func:`time_warp` adds as a smooth random monotone
re-timing. :class:`Recorder` samples strokes and dwells at a jittered sample period into the
nominal effector path and contact of one demonstration, :func:`tremor` is the hand's AR(1)
tremor added on top, :func:`carried_path` is the path of an object the hand holds, and
:func:`scene_points` checks and reads the scene a demonstrator is given.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from learner.demonstration import Environment, FloatArray

__all__ = ["Recorder", "carried_path", "min_jerk", "time_warp", "tremor"]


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


class Recorder:
    """Accumulates jittered sample times, nominal effector positions and contact.

    The recording starts at time 0 at ``start`` with contact 0. Every new sample comes one
    sample period later, the period drawn uniformly within ``jitter`` (relative) of
    ``sample_period``.

    Args:
        start: the effector's first position, shape (d,) [data units].
        sample_period: nominal sample period [s], > 0.
        jitter: relative jitter of the sample period, in [0, 1).
        warp: amplitude of the random time warp of every stroke (:func:`time_warp`), < 0.5.
        rng: the random source (advanced by every sample and stroke).

    Attributes:
        t: sample times [s], one per sample.
        p: nominal effector positions, shape (d,) each.
        c: contact flags (0/1), one per sample.
    """

    def __init__(
        self,
        start: FloatArray,
        sample_period: float,
        jitter: float,
        warp: float,
        rng: np.random.Generator,
    ) -> None:
        self.sample_period = float(sample_period)
        self.jitter = float(jitter)
        self.warp = float(warp)
        self.rng = rng
        self.t: list[float] = [0.0]
        self.p: list[FloatArray] = [np.asarray(start, dtype=float).copy()]
        self.c: list[int] = [0]

    @property
    def here(self) -> FloatArray:
        """The latest nominal effector position, shape (d,)."""
        return self.p[-1]

    def _next_dt(self) -> float:
        return float(self.sample_period * (1.0 + self.rng.uniform(-self.jitter, self.jitter)))

    def _hold(self, contact: int) -> None:
        self.t.append(self.t[-1] + self._next_dt())
        self.p.append(self.here.copy())
        self.c.append(contact)

    def dwell(self, n: int, contact: int) -> None:
        """Hold still for ``n`` samples with the given contact flag."""
        for _ in range(n):
            self._hold(contact)

    def dwell_for(self, duration: float, contact: int) -> None:
        """Hold still for about ``duration`` [s]: until within half a period of its end."""
        end = self.t[-1] + duration
        while self.t[-1] + 0.5 * self.sample_period < end:
            self._hold(contact)

    def stroke(
        self, path: Callable[[FloatArray], FloatArray], duration: float, contact: int
    ) -> None:
        """Sample a stroke along ``path`` over ``duration`` [s].

        The progress along the path is minimum jerk in a randomly warped phase; the last
        sample is the first at or after the end of the duration, at progress 1.

        Args:
            path: progress in [0, 1], shape (k,) -> effector positions, shape (k, d).
            duration: the stroke's duration [s], > 0.
            contact: contact flag of the stroke's samples.
        """
        times = [self.t[-1]]
        while True:
            times.append(times[-1] + self._next_dt())
            if times[-1] >= self.t[-1] + duration:
                break
        rel = np.array(times[1:]) - self.t[-1]
        pts = path(min_jerk(time_warp(self.rng, self.warp)(rel / rel[-1])))
        self.t.extend(float(v) for v in times[1:])
        self.p.extend(pts)
        self.c.extend([contact] * len(rel))


def tremor(n: int, dim: int, sigma: float, rho: float, rng: np.random.Generator) -> FloatArray:
    """AR(1) hand tremor of stationary standard deviation ``sigma`` per axis.

    Args:
        n: number of samples.
        dim: number of axes.
        sigma: stationary standard deviation [data units].
        rho: AR(1) coefficient per sample, in [0, 1).
        rng: the random source (advanced).

    Returns:
        The tremor, shape (n, dim).
    """
    e = np.empty((n, dim))
    e[0] = rng.normal(0.0, sigma, size=dim)
    k = np.sqrt(1.0 - rho**2) * sigma
    for i in range(1, n):
        e[i] = rho * e[i - 1] + rng.normal(0.0, k, size=dim)
    return e


def carried_path(effector: FloatArray, start: FloatArray, grasp: int, release: int) -> FloatArray:
    """Path of an object that waits at ``start``, is held from ``grasp`` until ``release``.

    While held (samples ``grasp`` to ``release - 1``) it keeps its offset to the effector at
    the grasp; from the release on it stays where it was last held.

    Args:
        effector: effector path, shape (n, d).
        start: the object's position before the grasp, shape (d,).
        grasp: first sample in contact, 0 < grasp < release.
        release: first sample after the contact, release <= n.

    Returns:
        The object's path, shape (n, d).
    """
    out = np.empty_like(effector)
    out[:grasp] = start
    out[grasp:release] = effector[grasp:release] + (start - effector[grasp])
    out[release:] = out[release - 1]
    return out


def scene_points(
    env: Environment, names: tuple[str, ...], dim: int, error: type[Exception]
) -> list[FloatArray]:
    """The positions of the named points of a demonstrator's scene, checked.

    Args:
        env: the scene.
        names: the points the demonstrator needs, e.g. ``("box", "platform")``.
        dim: their dimension (2 or 3).
        error: the simulator's error class, raised with a message naming the point.

    Returns:
        One position per name, in order, each a new array of shape (dim,).

    Raises:
        error: a point is missing or has the wrong shape.
    """
    out: list[FloatArray] = []
    for name in names:
        if name not in env.positions:
            raise error(
                f"scene lacks {name!r}; it has {sorted(env.positions)} (needs {', '.join(names)})"
            )
        p = np.array(env.positions[name], dtype=float)
        if p.shape != (dim,):
            raise error(f"scene position {name!r} has shape {p.shape}, expected ({dim},)")
        out.append(p)
    return out
