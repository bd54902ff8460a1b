"""The tube clock: where along the tube the robot is, and how fast that moves on.

The clock is a fractional tube step. Each tick it advances by ``rate * dt / tube.dt`` steps,
the rate in [0, 1] the least of:

- the *distance rate*: 1 while the larger of the tool's Mahalanobis distance d and that of its
  stopping point (:meth:`TubeClock.stopping_distance`) is below ``clock_full_speed * r``,
  falling linearly to 0 at the tube radius r, and 0 outside;
- the *speed rate* (:meth:`TubeClock.speed_rate`): below 1 where the tube's mean would outrun
  what the tool can follow, or trail behind the servos' lag by more than half the radius.

The horizon's nodes sample the tube ahead at the same rate. The rationale (a pushed robot
returns to where it left the tube, no catch-up lunge; the clock waits until the tool can stop
inside) is in ``docs/tube_clock.md``.
"""

from __future__ import annotations

import math

import numpy as np

from executor.config import ExecutorConfig
from executor.feed_forward import FeedForward
from executor.structure import RobotStructure
from executor.tube import TubeData
from robot_models import FloatArray


class TubeClock:
    """The clock along the tube being executed; it owns that tube.

    Args:
        config: the configuration (``dt``, ``horizon``, the tube radius, ``clock_full_speed``,
            ``clock_speed_fraction``, ``servo_lag``).
        structure: the robot's structure (the tool chain's limits).
        tube: the tube to run.

    Attributes:
        step: the clock [tube steps], in [0, n_steps - 1].
    """

    def __init__(self, config: ExecutorConfig, structure: RobotStructure, tube: TubeData) -> None:
        self.config = config
        self.step = 0.0
        t = structure.tool
        self._stop_gain = 1.0 / (2.0 * structure.a_max[t])
        self._v_tool_min = float(np.min(structure.v_max[t]))
        self._tube = tube
        self._lag_rate = self._lag_rates()

    @property
    def tube(self) -> TubeData:
        """The tube the clock runs along."""
        return self._tube

    def set_tube(self, tube: TubeData, step: float) -> None:
        """Run along another tube, from ``step``."""
        self._tube = tube
        self._lag_rate = self._lag_rates()
        self.step = step

    @property
    def step_rate(self) -> float:
        """Tube steps per control tick at rate 1, ``dt / tube.dt``."""
        return self.config.dt / self._tube.dt

    def rate(self, tool: FloatArray, v_tool: FloatArray, d: float, ff: FeedForward) -> float:
        """This tick's clock rate in [0, 1] (see the module docstring).

        Args:
            tool: the measured tool position [m], shape (3,).
            v_tool: the tool chain's last commanded velocities [rad/s], shape (n_tool,).
            d: the tool's Mahalanobis distance to the tube at :attr:`step`.
            ff: this tick's feed-forward (Jacobian) and the last one's first interval.
        """
        d_stop = self.stopping_distance(tool, v_tool, d, ff)
        return min(self.distance_rate(max(d, d_stop)), self.speed_rate(ff))

    def advanced(self, rate: float) -> float:
        """The clock one tick on at ``rate``, at most the tube's last step."""
        return min(self.step + rate * self.step_rate, self._tube.n_steps - 1.0)

    def node_steps(self, rate: float, horizon: int) -> FloatArray:
        """The clock now (node 0) and at the horizon's nodes at ``rate``, shape (horizon + 1,)."""
        out: FloatArray = self.step + rate * self.step_rate * np.arange(
            horizon + 1, dtype=np.float64
        )
        return out

    def stopping_distance(
        self, tool: FloatArray, v_tool: FloatArray, d: float, ff: FeedForward
    ) -> float:
        """Mahalanobis distance of where the tool would stop if the tool chain braked now.

        Each tool-chain joint brakes from its velocity relative to the last feed-forward
        (``v = v_tool - b``) at its acceleration limit behind the servo's lag, over
        ``v |v| / (2 a_max) + servo_lag v``; the displacements are mapped by the tool chain's
        Jacobian at the measured configuration. The distance is a norm, so it is at most
        ``d + sigma_max(J) |travel| / sigma_min(Sigma)``; when that bound cannot slow the
        clock (the usual case while tracking) it is returned instead of the exact value.

        Args:
            tool: the measured tool position [m], shape (3,).
            v_tool: the tool chain's last commanded velocities [rad/s], shape (n_tool,).
            d: the tool's own Mahalanobis distance now.
            ff: the feed-forward (this tick's Jacobian, the last horizon's first interval).
        """
        rel = v_tool - ff.now
        stop = rel * (np.abs(rel) * self._stop_gain + self.config.servo_lag)
        u, sv, vt = ff.svd
        tube = self._tube
        k = min(max(math.floor(self.step), 0), tube.n_steps - 2)
        # an interpolated covariance's smallest eigenvalue is at least its ends' smaller one
        sigma = min(float(tube.sigma_min[k]), float(tube.sigma_min[k + 1]))
        bound = d + float(sv[0] * np.linalg.norm(stop)) / sigma
        if bound <= self.config.clock_full_speed * self.config.radius:
            return bound
        point = tool + (u * sv) @ (vt @ stop)
        return tube.mahalanobis(point, self.step)

    def distance_rate(self, d: float) -> float:
        """1 up to ``clock_full_speed * r``, linearly down to 0 at the radius r, 0 beyond."""
        r, full = self.config.radius, self.config.clock_full_speed
        if d <= full * r:
            return 1.0
        if d >= r:
            return 0.0
        return (r - d) / ((1.0 - full) * r)

    def speed_rate(self, ff: FeedForward) -> float:
        """The clock rate that keeps the tube mean at a speed the tool can follow (<= 1).

        Two limits over the steps the horizon spans: (1) the tool can surely move at
        ``sigma_min(J) * min(v_max)`` in any direction (J: the tool Jacobian w.r.t. the tool
        chain at the measured configuration), and the mean may use ``clock_speed_fraction``
        of that; (2) a servo lags its command by about ``servo_lag``, so at speed v the tool
        trails by ``v * servo_lag``, which must stay within half the tube's radius in its
        narrowest direction (``0.5 r sigma_min(Sigma)``).
        """
        tube, cfg = self._tube, self.config
        first = max(math.floor(self.step), 0)
        last = min(math.floor(self.step + cfg.horizon * cfg.dt / tube.dt) + 1, tube.n_steps - 1)
        if last <= first:
            return 1.0
        # (2), precomputed per step by _lag_rates
        rate = min(1.0, float(self._lag_rate[first:last].min()))
        frac = cfg.clock_speed_fraction
        top = float(tube.speed[first:last].max())
        if frac > 0.0 and top > 0.0:
            sure = float(ff.svd[1][-1]) * self._v_tool_min
            rate = min(rate, frac * sure / top)
        return rate

    def _lag_rates(self) -> FloatArray:
        """Per tube step, the clock rate that keeps the servos' lag within half the radius.

        ``0.5 r sigma_min / (servo_lag * speed)`` (see :meth:`speed_rate`), infinite where
        the mean stands still or ``servo_lag`` is 0; shape (n_steps - 1,).
        """
        tube, lag = self._tube, self.config.servo_lag
        allowed = 0.5 * self.config.radius * tube.sigma_min[:-1]
        moving = tube.speed * lag
        out: FloatArray = np.full(tube.speed.shape, np.inf)
        np.divide(allowed, moving, out=out, where=moving > 0.0)
        return out
