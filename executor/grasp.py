"""The grasp gate: the gripper follows the tube's contact schedule, closing only at the object.

Where contact starts, the gripper closes only when the tool is within ``grasp_tolerance`` of
the object: the point of the tube's environment nearest to the tube mean where contact starts,
or the position given to :meth:`GraspGate.set_object_position`. Until then the tube clock waits
at the contact's first step, for at most ``grasp_timeout``; then it goes on with the gripper
open, and says so on the status. Rationale: ``docs/tube_clock.md`` (grasp gate).
"""

from __future__ import annotations

import math

import numpy as np

from executor.config import ExecutorConfig
from executor.errors import NonFiniteError, TubeShapeError
from executor.state import Mode
from executor.tube import TASK_DIM, TubeData, nonfinite_indices
from robot_models import FloatArray


class GraspGate:
    """The gripper's state and the clock's wait at a grasp.

    Args:
        config: the configuration (``grasp_tolerance``, ``grasp_timeout``, ``dt``).

    Attributes:
        closed: the gripper command (True: closed).
    """

    def __init__(self, config: ExecutorConfig) -> None:
        self.config = config
        self.closed = False
        self._override: FloatArray | None = None
        self._wait = 0.0
        self._given_up = -1  # the contact onset whose grasp timed out

    def reset(self) -> None:
        """Forget the waits and time-outs (a new tube); the gripper stays as it is."""
        self._given_up = -1
        self._wait = 0.0

    def object_position(self, tube: TubeData) -> FloatArray | None:
        """Where the object to grasp is [m], shape (3,), or None (no object, no contact)."""
        if self._override is not None:
            return self._override
        if not tube.environment:
            return None
        onsets = np.flatnonzero(tube.contact)
        if onsets.size == 0:
            return None
        grasp = tube.mean[int(onsets[0])]
        names = sorted(tube.environment)
        dists = [float(np.linalg.norm(tube.environment[k] - grasp)) for k in names]
        return tube.environment[names[int(np.argmin(dists))]]

    def set_object_position(self, position: FloatArray | None) -> None:
        """Where the object to grasp is [m], shape (3,) (None: the tube's environment).

        Raises:
            TubeShapeError: for a shape other than (3,).
            NonFiniteError: for NaN or infinite numbers.
        """
        if position is None:
            self._override = None
            return
        p = np.array(position, dtype=np.float64)
        if p.shape != (TASK_DIM,):
            raise TubeShapeError("object_position", p.shape, "(3,)")
        bad = nonfinite_indices(p)
        if bad:
            raise NonFiniteError("object position", bad)
        self._override = p

    def can_close(self, tube: TubeData, tool: FloatArray) -> bool:
        """True when the tool is within ``grasp_tolerance`` of the object (or there is none)."""
        obj = self.object_position(tube)
        if obj is None:
            return True
        return bool(np.linalg.norm(tool - obj) <= self.config.grasp_tolerance)

    def pending(self, tube: TubeData, step: float) -> bool:
        """True while the clock waits at a contact's first step for the gripper to close."""
        return (
            tube.contact_at(step) and not self.closed and self._given_up != tube.contact_onset(step)
        )

    def gate(
        self, tube: TubeData, tool: FloatArray, step: float, new_step: float
    ) -> tuple[float, str | None]:
        """Hold the clock at a contact's first step until the gripper can close.

        Args:
            tube: the tube.
            tool: the measured tool position [m], shape (3,).
            step: the clock now [tube steps].
            new_step: where the clock would move this tick.

        Returns:
            ``(step the clock moves to, a message when the wait timed out this tick)``.
        """
        cfg = self.config
        if not tube.contact_at(new_step) or self.closed:
            self._wait = 0.0
            return new_step, None
        onset = tube.contact_onset(new_step)
        if self._given_up == onset or self.can_close(tube, tool):
            return new_step, None
        self._wait += cfg.dt
        if self._wait > cfg.grasp_timeout:
            self._given_up = onset
            obj = self.object_position(tube)
            gap = float(np.linalg.norm(tool - obj)) if obj is not None else math.nan
            return new_step, (
                f"grasp: the tool stayed {gap:.3f} m from the object (tolerance "
                f"{cfg.grasp_tolerance} m) for {cfg.grasp_timeout} s; going on with the "
                "gripper open"
            )
        return max(step, min(new_step, float(onset))), None

    def command(self, tube: TubeData, mode: Mode, step: float, tool: FloatArray) -> bool:
        """This tick's gripper command (also kept in :attr:`closed`).

        Args:
            tube: the tube.
            mode: the executor's mode this tick.
            step: the clock [tube steps].
            tool: the measured tool position [m], shape (3,).
        """
        if mode in ("idle", "unreachable"):
            return self.closed
        want = tube.contact_at(step if mode != "approach" else 0.0)
        if not want:
            self.closed = False
        elif not self.closed:
            onset = tube.contact_onset(step)
            if self._given_up != onset and self.can_close(tube, tool):
                self.closed = True
        return self.closed
