"""The OSQP problem: constraint and objective terms stacked once, updated in place every tick.

:class:`QP` only stacks: it asks every term for its values, sums the objectives, stacks the
constraints' rows, and hands OSQP the result. The first solve sets OSQP up
(``osqp.OSQP().setup``); every later one calls ``update(q=, l=, u=, Px=, Ax=)`` with values in
the same fixed sparsity pattern and warm-starts from the caller's guess (the MPC's shifted
previous solution). The index maps from the terms' coordinate entries to OSQP's
compressed-column storage are computed once; an update is then a ``numpy.bincount`` per
matrix. Why, and when a capped solve is used: ``docs/mpc.md`` (the QP and OSQP).
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any, Final

import numpy as np
import osqp
import scipy.sparse as sp

from executor.constraints.constraint import ConstraintTerm
from executor.errors import SolverSetupError
from executor.horizon import HorizonProblem, Linearization
from executor.objectives import ObjectiveTerm
from executor.structure import IntArray
from robot_models import FloatArray

_SOLVED = {"solved", "solved inaccurate"}
_CAPPED = {"maximum iterations reached", "run time limit reached"}

UPDATABLE_SETTINGS: Final = (
    "alpha",
    "check_termination",
    "delta",
    "eps_abs",
    "eps_dual_inf",
    "eps_prim_inf",
    "eps_rel",
    "max_iter",
    "polish_refine_iter",
    "polishing",
    "rho",
    "scaled_termination",
    "time_limit",
    "verbose",
    "warm_starting",
)
"""OSQP settings that :meth:`QP.update_settings` may change once OSQP is set up (the others,
e.g. ``scaling``, ``sigma`` or ``adaptive_rho``, shape the factorisation made at setup)."""


@dataclass(frozen=True)
class QPSolution:
    """The outcome of one solve (check ``found`` before using ``x``).

    Attributes:
        found: True when the solution can be used: OSQP reports it solved (to tolerance, or
            inaccurately), or it stopped at its iteration or time cap with an iterate that
            meets every row's bounds to ``accept_residual`` (a plan within the limits, not
            yet optimal; the next tick's warm start carries on from it).
        x: primal solution, shape (n,) (OSQP's last iterate when not found).
        y: dual solution, shape (m,).
        status: OSQP's status text.
        iterations: ADMM iterations.
        solve_time: OSQP's update and solve time [s].
        objective: ``1/2 x^T P x + q^T x`` at x.
        primal_residual: OSQP's primal residual ``|A x - z|_inf`` (the ADMM consensus; for
            a capped solve it can be much larger than the rows' actual violation).
        optimal: True only when OSQP reports the problem solved to tolerance.
        violation: the largest violation of a row's bounds at x, ``max(A x - u, l - A x,
            0)`` in the rows' units, for a capped solve (NaN otherwise: OSQP's tolerances
            bound it).
    """

    found: bool
    x: FloatArray
    y: FloatArray
    status: str
    iterations: int
    solve_time: float
    objective: float
    primal_residual: float = 0.0
    optimal: bool = False
    violation: float = math.nan


def _csc_map(
    rows: IntArray, cols: IntArray, shape: tuple[int, int]
) -> tuple[IntArray, IntArray, IntArray, int]:
    """Compressed-column pattern of coordinate entries (duplicates merged).

    Returns:
        ``(indices, indptr, position of every entry in the CSC data, nnz)``.
    """
    keys = cols.astype(np.int64) * shape[0] + rows.astype(np.int64)
    unique, inverse = np.unique(keys, return_inverse=True)
    u_cols = unique // shape[0]
    u_rows = unique % shape[0]
    indptr = np.zeros(shape[1] + 1, dtype=np.int64)
    np.add.at(indptr, u_cols + 1, 1)
    indptr = np.cumsum(indptr)
    return u_rows, indptr, inverse.astype(np.int64), int(unique.size)


class QP:
    """An OSQP problem of fixed sparsity, assembled from terms.

    Args:
        n: size of the decision vector.
        constraints: constraint terms, stacked in this order.
        objectives: objective terms, summed.
        settings: OSQP settings (e.g. ``eps_abs``, ``max_iter``, ``rho``); ``verbose`` is
            off and ``warm_starting`` on unless given.
        accept_residual: largest primal residual of a capped solve that is still used.
    """

    def __init__(
        self,
        n: int,
        constraints: Sequence[ConstraintTerm],
        objectives: Sequence[ObjectiveTerm],
        settings: dict[str, Any] | None = None,
        accept_residual: float = 1e-3,
    ) -> None:
        self.n = int(n)
        self.accept_residual = float(accept_residual)
        self.constraints = tuple(constraints)
        self.objectives = tuple(objectives)
        self.settings: dict[str, Any] = {"verbose": False, "warm_starting": True}
        self.settings.update(settings or {})
        offsets = np.cumsum([0] + [c.n_rows for c in self.constraints])
        self.row_offsets = offsets
        self.m = int(offsets[-1])
        a_rows = np.concatenate(
            [c.rows + off for c, off in zip(self.constraints, offsets[:-1], strict=True)]
        )
        a_cols = np.concatenate([c.cols for c in self.constraints])
        self._a_indices, self._a_indptr, self._a_map, self._a_nnz = _csc_map(
            a_rows, a_cols, (self.m, self.n)
        )
        self._a_cols = np.repeat(np.arange(self.n, dtype=np.int64), np.diff(self._a_indptr))
        p_rows = np.concatenate([o.rows for o in self.objectives] + [np.zeros(0, np.int64)])
        p_cols = np.concatenate([o.cols for o in self.objectives] + [np.zeros(0, np.int64)])
        # keep every diagonal entry in the pattern: OSQP adds sigma there, and a term may
        # switch a diagonal on later
        diag = np.arange(self.n, dtype=np.int64)
        p_rows = np.concatenate([p_rows, diag])
        p_cols = np.concatenate([p_cols, diag])
        self._p_indices, self._p_indptr, self._p_map, self._p_nnz = _csc_map(
            p_rows, p_cols, (self.n, self.n)
        )
        self._p_diag_zeros = np.zeros(self.n)
        self._solver: osqp.OSQP | None = None
        self.last_data: dict[str, FloatArray] = {}

    @property
    def is_setup(self) -> bool:
        """True once OSQP has been set up (after the first solve)."""
        return self._solver is not None

    def update_settings(self, **settings: Any) -> None:
        """Change OSQP settings from the next solve on (e.g. ``max_iter=1``, ``eps_abs=1e-5``).

        Before the first solve the values are kept for OSQP's setup (which checks them:
        a bad value raises :class:`SolverSetupError` there); after it they go to
        ``OSQP.update_settings`` at once. :attr:`settings` holds what was given.

        Args:
            **settings: names of :data:`UPDATABLE_SETTINGS` and their values.

        Raises:
            SolverSetupError: for a name not in :data:`UPDATABLE_SETTINGS` (the message lists
                them), or a value OSQP refuses (e.g. ``max_iter=0``); the settings in force
                are then unchanged.
        """
        unknown = sorted(set(settings) - set(UPDATABLE_SETTINGS))
        if unknown:
            raise SolverSetupError(
                f"OSQP settings {unknown} cannot be updated; updatable: {list(UPDATABLE_SETTINGS)}"
            )
        if self._solver is not None:
            current = self._solver.settings
            previous = {k: getattr(current, k) for k in settings}
            try:
                self._solver.update_settings(**settings)
            except (ValueError, TypeError, osqp.OSQPException) as exc:
                self._solver.update_settings(**previous)
                raise SolverSetupError(f"OSQP refused the settings {settings}: {exc}") from exc
        self.settings.update(settings)

    def assemble(
        self, problem: HorizonProblem, lin: Linearization
    ) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray, FloatArray]:
        """Every term's values, in OSQP's storage order.

        Returns:
            ``(Px, q, Ax, l, u)``: the Hessian's upper triangle (CSC data), the linear cost,
            the constraint matrix (CSC data) and the bounds.
        """
        obj = [o.compute(problem, lin) for o in self.objectives]
        p_data = np.concatenate([t.P.data for t in obj] + [self._p_diag_zeros])
        px = np.bincount(self._p_map, weights=p_data, minlength=self._p_nnz)
        q = np.zeros(self.n)
        for t in obj:
            q += t.q
        cons = [c.compute(problem, lin) for c in self.constraints]
        a_data = np.concatenate([t.A.data for t in cons])
        ax = np.bincount(self._a_map, weights=a_data, minlength=self._a_nnz)
        lower = np.concatenate([t.l for t in cons], dtype=np.float64)
        upper = np.concatenate([t.u for t in cons], dtype=np.float64)
        # (bincount of float weights is float: no copies)
        return np.asarray(px, np.float64), q, np.asarray(ax, np.float64), lower, upper

    def matrices(self, px: FloatArray, ax: FloatArray) -> tuple[sp.csc_matrix, sp.csc_matrix]:
        """The Hessian (upper triangle) and constraint matrix for given storage values."""
        p = sp.csc_matrix((px, self._p_indices, self._p_indptr), shape=(self.n, self.n))
        a = sp.csc_matrix((ax, self._a_indices, self._a_indptr), shape=(self.m, self.n))
        return p, a

    def solve(
        self, problem: HorizonProblem, lin: Linearization, x_warm: FloatArray | None = None
    ) -> QPSolution:
        """Assemble, update (or set up) OSQP, warm-start and solve.

        Args:
            problem: the tick's horizon data.
            lin: the linearisation.
            x_warm: primal warm start, shape (n,), or None to keep OSQP's last iterate.

        Returns:
            The solution; ``found`` is False for any status but solved / solved inaccurate.

        Raises:
            SolverSetupError: when OSQP refuses the problem at setup.
        """
        px, q, ax, lower, upper = self.assemble(problem, lin)
        self.last_data = {"Px": px, "q": q, "Ax": ax, "l": lower, "u": upper}
        t0 = time.perf_counter()
        if self._solver is None:
            p, a = self.matrices(px, ax)
            solver = osqp.OSQP()
            try:
                solver.setup(p, q, a, lower, upper, **self.settings)
            except (ValueError, TypeError, osqp.OSQPException) as exc:
                raise SolverSetupError(f"OSQP setup failed: {exc}") from exc
            self._solver = solver
        else:
            self._solver.update(q=q, l=lower, u=upper, Px=px, Ax=ax)
        if x_warm is not None:
            self._solver.warm_start(x=x_warm)
        result = self._solver.solve(raise_error=False)
        elapsed = time.perf_counter() - t0
        status = str(result.info.status)
        prim = float(result.info.prim_res)
        x = np.array(result.x, dtype=np.float64)
        found = status in _SOLVED
        violation = math.nan
        if status in _CAPPED:
            violation = self.violation(ax, x, lower, upper)
            found = violation <= self.accept_residual
        return QPSolution(
            found=found,
            x=x,
            y=np.array(result.y, dtype=np.float64),
            status=status,
            iterations=int(result.info.iter),
            solve_time=elapsed,
            objective=float(result.info.obj_val),
            primal_residual=prim,
            optimal=status == "solved",
            violation=violation,
        )

    def violation(
        self, ax: FloatArray, x: FloatArray, lower: FloatArray, upper: FloatArray
    ) -> float:
        """The largest violation of a row's bounds at ``x``, ``max(A x - u, l - A x, 0)``.

        Args:
            ax: the constraint matrix's values in OSQP's storage order (see :meth:`assemble`).
            x: the point, shape (n,).
            lower: the rows' lower bounds, shape (m,).
            upper: the rows' upper bounds, shape (m,).

        Returns:
            The violation in the rows' units; infinite when ``x`` is not finite.
        """
        if not np.all(np.isfinite(x)):
            return math.inf
        rows = np.bincount(self._a_indices, weights=ax * x[self._a_cols], minlength=self.m)
        return float(max(0.0, np.max(rows - upper), np.max(lower - rows)))
