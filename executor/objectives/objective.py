"""The contract between the QP's cost terms and :class:`executor.qp.QP`.

OSQP minimises ``1/2 x^T P x + q^T x``; a term ``w |D x - b|^2`` contributes
``P = 2 w D^T D`` and ``q = -2 w D^T b``. A term's Hessian sparsity pattern is fixed in its
constructor (upper triangle only; duplicate entries are summed by the QP), and every tick it
returns new values in the same order, as the constraint terms do
(:mod:`executor.constraints.constraint`).
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from executor.constraints.constraint import SparseBlock
from executor.horizon import HorizonProblem, Linearization
from executor.structure import IntArray
from robot_models import FloatArray


class Objective(NamedTuple):
    """A cost term ``1/2 x^T P x + q^T x``.

    Attributes:
        P: upper-triangle entries of the Hessian block (duplicates are summed).
        q: linear part, shape (n,).
    """

    P: SparseBlock
    q: FloatArray


class ObjectiveTerm(ABC):
    """A cost term with a fixed Hessian pattern.

    Attributes:
        name: a short name for messages and tests.
        n: size of the decision vector.
        rows: row of every Hessian pattern entry (row <= col), shape (nnz,).
        cols: column of every Hessian pattern entry, shape (nnz,).
    """

    name: str = "objective"

    def __init__(self, n: int, rows: IntArray, cols: IntArray) -> None:
        self.n = int(n)
        r = np.asarray(rows, dtype=np.int64)
        c = np.asarray(cols, dtype=np.int64)
        self.rows = np.minimum(r, c)
        self.cols = np.maximum(r, c)
        self.rows.setflags(write=False)
        self.cols.setflags(write=False)

    def block(self, data: FloatArray) -> SparseBlock:
        """Wrap values given in pattern order as this term's Hessian block."""
        return SparseBlock(self.rows, self.cols, data, (self.n, self.n))

    @abstractmethod
    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        """The term's Hessian values (pattern order) and linear part for one tick."""
