"""The demonstration and environment data types shared by every part of the learner.

A demonstration is the time series of the points of interest of one human trial (Section II of
the paper): positions of the effector and of every object, optional orientations and the contact
flag. An environment is the state of the points of interest other than the effector at one
instant (the new situation ``S_new`` of Algorithm 3).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray

EFFECTOR = "effector"
"""Name of the robot's point in demonstrations (``docs/formats.md``)."""

OrientationKind = Literal["yaw", "quaternion"]

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class Demonstration:
    """One demonstrated trial.

    Attributes:
        name: a short identifier, usually the file stem.
        label: the motion label (the folder name of the demonstration set).
        t: sample times [s], shape (n,), strictly increasing.
        positions: point name -> positions [m or data units], shape (n, dim); always holds
            ``"effector"``; every entry has the same dim (2 or 3).
        orientations: point name -> orientation: planar yaw [rad] shape (n,), or unit
            quaternion (w, x, y, z) shape (n, 4). Points without orientation are absent.
        contact: 1 while the effector holds an object, shape (n,), dtype int8.
        path: the source file, or "" when made in memory.
    """

    name: str
    label: str
    t: FloatArray
    positions: dict[str, FloatArray]
    contact: NDArray[np.int8]
    orientations: dict[str, FloatArray] = field(default_factory=dict)
    path: str = ""

    @property
    def n_samples(self) -> int:
        """Number of samples n."""
        return int(self.t.shape[0])

    @property
    def dim(self) -> int:
        """Spatial dimension of positions (2 or 3)."""
        return int(self.positions[EFFECTOR].shape[1])

    @property
    def effector(self) -> FloatArray:
        """Effector positions, shape (n, dim)."""
        return self.positions[EFFECTOR]

    @property
    def objects(self) -> list[str]:
        """Names of the points of interest other than the effector, sorted."""
        return sorted(k for k in self.positions if k != EFFECTOR)

    def orientation_kind(self, point: str) -> OrientationKind | None:
        """Return "yaw", "quaternion" or None for a point's orientation."""
        q = self.orientations.get(point)
        if q is None:
            return None
        return "yaw" if q.ndim == 1 else "quaternion"

    def initial_environment(self) -> Environment:
        """The state of every object at the first sample (the demo's own ``S_new``)."""
        return Environment(
            positions={k: self.positions[k][0].copy() for k in self.objects},
            orientations={k: v[0].copy() for k, v in self.orientations.items() if k != EFFECTOR},
        )


@dataclass(frozen=True)
class Environment:
    """The points of interest other than the effector at one instant.

    Attributes:
        positions: name -> position, shape (dim,).
        orientations: name -> yaw [rad] as a shape-() array, or quaternion (w, x, y, z) shape (4,).
    """

    positions: dict[str, FloatArray]
    orientations: dict[str, FloatArray] = field(default_factory=dict)

    @property
    def dim(self) -> int:
        """Spatial dimension of the positions (0 when empty)."""
        for v in self.positions.values():
            return int(v.shape[0])
        return 0
