"""The contract between the QP's constraint terms and :class:`executor.qp.QP`.

A term owns a block of rows of the QP's constraint matrix. Its sparsity pattern (``rows``,
``cols``) is made once, in the constructor, and never changes: every tick the term returns new
values in the same order, so the QP can hand them to OSQP's ``update(Ax=...)`` without a new
setup. Entries whose value happens to be zero stay in the pattern.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import NamedTuple

import numpy as np

from executor.horizon import HorizonProblem, Linearization
from executor.structure import IntArray
from robot_models import FloatArray

OSQP_INFINITY = 1e30
"""What stands for an absent bound: OSQP clips to its own infinity (1e30) and treats a row
with both bounds at infinity as absent."""


class SparseBlock(NamedTuple):
    """A sparse matrix block in coordinate form with a fixed pattern.

    Attributes:
        rows: row of every entry (local to the block), shape (nnz,).
        cols: column of every entry (a column of the QP's decision vector), shape (nnz,).
        data: value of every entry, shape (nnz,).
        shape: (rows of the block, size of the decision vector).
    """

    rows: IntArray
    cols: IntArray
    data: FloatArray
    shape: tuple[int, int]

    def to_dense(self) -> FloatArray:
        """The block as a dense array (duplicates summed), for tests and small problems."""
        out = np.zeros(self.shape)
        np.add.at(out, (self.rows, self.cols), self.data)
        return out


class Constraint(NamedTuple):
    """Rows ``l <= A x <= u`` of the QP.

    Attributes:
        A: the rows' matrix block.
        l: lower bounds, shape (rows,); ``-inf`` for none.
        u: upper bounds, shape (rows,); ``+inf`` for none.
    """

    A: SparseBlock
    l: FloatArray  # noqa: E741 (the QP's own name for its lower bounds)
    u: FloatArray


class ConstraintTerm(ABC):
    """A block of QP rows with a fixed sparsity pattern.

    Subclasses set ``rows`` and ``cols`` (the pattern) in their constructor and implement
    :meth:`compute`.

    Attributes:
        name: a short name for messages and tests.
        n_rows: number of rows.
        n_cols: size of the decision vector.
        rows: row of every pattern entry, shape (nnz,).
        cols: column of every pattern entry, shape (nnz,).
    """

    name: str = "constraint"

    def __init__(self, n_rows: int, n_cols: int, rows: IntArray, cols: IntArray) -> None:
        self.n_rows = int(n_rows)
        self.n_cols = int(n_cols)
        self.rows = np.asarray(rows, dtype=np.int64)
        self.cols = np.asarray(cols, dtype=np.int64)
        self.rows.setflags(write=False)
        self.cols.setflags(write=False)

    def block(self, data: FloatArray) -> SparseBlock:
        """Wrap values given in pattern order as this term's :class:`SparseBlock`."""
        return SparseBlock(self.rows, self.cols, data, (self.n_rows, self.n_cols))

    @abstractmethod
    def compute(self, problem: HorizonProblem, lin: Linearization) -> Constraint:
        """The rows' values and bounds for one tick.

        Args:
            problem: the tick's horizon data.
            lin: the kinematics at the linearisation point.

        Returns:
            The constraint, its ``A.data`` in the order of the fixed pattern.
        """
