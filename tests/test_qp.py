"""The QP builder: stacking by hand, a fixed pattern updated in place, warm starts."""

from __future__ import annotations

import numpy as np
import pytest

import robot_models
from executor.config import ExecutorConfig
from executor.constraints.constraint import Constraint, ConstraintTerm
from executor.horizon import HorizonProblem, Linearization
from executor.mpc import TubeMPC
from executor.objectives import Objective, ObjectiveTerm
from executor.qp import QP


class _Box(ConstraintTerm):
    """Rows x_0 + x_1 <= u and x_0 >= 0 (values set by the test)."""

    def __init__(self) -> None:
        super().__init__(2, 2, np.array([0, 0, 1]), np.array([0, 1, 0]))
        self.upper = 1.0

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Constraint:
        return Constraint(
            self.block(np.array([1.0, 1.0, 1.0])),
            np.array([-np.inf, 0.0]),
            np.array([self.upper, np.inf]),
        )


class _Target(ObjectiveTerm):
    """|x - t|^2 with t set by the test; pattern includes the off-diagonal (zero) entry."""

    def __init__(self) -> None:
        super().__init__(2, np.array([0, 0, 1]), np.array([0, 1, 1]))
        self.target = np.array([2.0, 2.0])

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        return Objective(self.block(np.array([2.0, 0.0, 2.0])), -2.0 * self.target)


def test_stacking_by_hand() -> None:
    """min |x - (2, 2)|^2 s.t. x0 + x1 <= 1, x0 >= 0 -> x = (0.5, 0.5); then (0, 1)."""
    box, target = _Box(), _Target()
    qp = QP(2, [box], [target], {"eps_abs": 1e-10, "eps_rel": 1e-10, "polishing": True})
    dummy = None
    sol = qp.solve(dummy, dummy)  # type: ignore[arg-type]
    assert sol.found and sol.optimal
    np.testing.assert_allclose(sol.x, [0.5, 0.5], atol=1e-7)
    p, a = qp.matrices(*(qp.last_data[k] for k in ("Px", "Ax")))
    np.testing.assert_allclose(a.toarray(), [[1.0, 1.0], [1.0, 0.0]])
    np.testing.assert_allclose(p.toarray(), [[2.0, 0.0], [0.0, 2.0]])
    assert p.nnz == 3  # the explicit zero stays in the pattern
    target.target = np.array([-1.0, 3.0])  # new data, same pattern: an update, no new setup
    solver = qp._solver
    sol = qp.solve(dummy, dummy)  # type: ignore[arg-type]
    assert qp._solver is solver
    np.testing.assert_allclose(sol.x, [0.0, 1.0], atol=1e-7)


# OSQP 1.1 iterations on this tick: cold, warm-started from the cold solution, then again.
# OSQP is deterministic; the numbers may move by one termination check (5 iterations) with the
# last bits of the data on another CPU, and change when the formulation or the solver does.
PINNED = {"panda": (450, 35, 20), "athlete": (405, 90, 35)}


@pytest.mark.parametrize("name", ["panda", "athlete"])
def test_warm_start_iterations(name: str) -> None:
    """Solving the same tick again from the last solution: a small fraction of the cold count."""
    robot = robot_models.load(name)
    cfg = ExecutorConfig(deadline_ms=1e3, osqp_max_iter=20000)  # let the cold solve converge
    mpc = TubeMPC(robot, cfg)
    q0 = robot.configuration(robot.default_configuration)
    obs = mpc.observe(q0)
    s, n = mpc.structure, cfg.horizon
    qj = q0[s.joint_q]
    problem = HorizonProblem(
        q0=q0,
        v_ref=np.zeros(s.n_joints),
        means=np.tile(obs.tool_position + np.array([0.01, 0.0, 0.0]), (n, 1)),
        covariances=np.repeat((0.02**2 * np.eye(3))[None], n, axis=0),
        tube_active=True,
        posture_tool=np.repeat(qj[s.tool][None], n, axis=0),
        posture_other=qj[s.other],
        base_target=np.zeros(s.n_base),
        stance_velocity=np.zeros((s.n_stance, 3)),
        w_posture=cfg.w_posture,
    )
    lin = mpc.linearize(problem, mpc.braking_guess(problem))
    first = mpc.qp.solve(problem, lin)
    assert first.found and first.optimal
    again = mpc.qp.solve(problem, lin, x_warm=first.x)
    third = mpc.qp.solve(problem, lin, x_warm=again.x)
    assert again.found and third.found
    counts = (first.iterations, again.iterations, third.iterations)
    for got, pinned in zip(counts, PINNED[name], strict=True):
        assert abs(got - pinned) <= 5, counts
    assert again.iterations <= first.iterations / 4
    np.testing.assert_allclose(third.x, first.x, atol=1e-3)
