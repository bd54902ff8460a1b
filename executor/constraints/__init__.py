"""The QP's hard constraints, one module per kind (each returns ``Constraint(A, l, u)``).

- :mod:`executor.constraints.joint_limits`: position, velocity and acceleration limits of every
  joint, with terminal braking rows, feasible even from a state outside the limits;
- :mod:`executor.constraints.stance`: the stance wheels held still (linearised contact);
- :mod:`executor.constraints.tube`: the tool inside a polytope inscribed in each node's tube
  ellipsoid, with an L1 slack.
"""

from executor.constraints.constraint import Constraint, ConstraintTerm, SparseBlock
from executor.constraints.joint_limits import JointLimitConstraint, braking_profile
from executor.constraints.stance import StanceConstraint
from executor.constraints.tube import (
    TubeConstraint,
    inscribed_offset,
    polytope_normals,
    polytope_vertices,
)

__all__ = [
    "Constraint",
    "ConstraintTerm",
    "JointLimitConstraint",
    "SparseBlock",
    "StanceConstraint",
    "TubeConstraint",
    "braking_profile",
    "inscribed_offset",
    "polytope_normals",
    "polytope_vertices",
]
