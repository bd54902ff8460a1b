"""The QP builder: stacking by hand, a fixed pattern updated in place, warm starts."""

from __future__ import annotations

import numpy as np
import pytest

import robot_models
from executor.config import ExecutorConfig
from executor.constraints.constraint import Constraint, ConstraintTerm
from executor.errors import SolverSetupError
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.mpc import TubeMPC
from executor.objectives import Objective, ObjectiveTerm, SmoothnessObjective
from executor.qp import QP
from executor.structure import RobotStructure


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


def test_velocity_term_is_measured_from_the_feed_forward() -> None:
    """One joint, three nodes, dt = 0.5, w_vel = 1, feed-forward b = (1, 2, 4) rad/s.

    The linear part is ``-2 w (b_k - b_{k+1}) / dt = (4, 8, -16)``; with the velocity term alone
    the minimiser moves at the feed-forward: ``dq = dt cumsum(b) = (0.5, 1.5, 3.5)``.
    """
    robot = robot_models.load("panda")
    s = RobotStructure.from_robot(robot)
    lay = Layout(horizon=3, dt=0.5, n_tool=s.n_tool, n_base=0, n_other=0)
    term = SmoothnessObjective(s, lay, w_acc=0.0, w_vel=1.0, w_base_vel=0.0)
    b = np.zeros((3, s.n_tool))
    b[:, 0] = [1.0, 2.0, 4.0]
    problem = HorizonProblem(
        q0=robot.configuration("ready"),
        v_ref=np.zeros(s.n_joints),
        means=np.zeros((3, 3)),
        covariances=np.repeat(np.eye(3)[None], 3, axis=0),
        tube_active=False,
        posture_tool=np.zeros((3, s.n_tool)),
        posture_other=np.zeros(0),
        base_target=np.zeros(0),
        stance_velocity=np.zeros((0, 3)),
        w_posture=0.0,
        v_track=b,
    )
    obj = term.compute(problem, None)  # type: ignore[arg-type]
    cols = [lay.tool_col(k, 0) for k in (1, 2, 3)]
    np.testing.assert_allclose(obj.q[cols], [4.0, 8.0, -16.0])
    assert np.count_nonzero(obj.q) == 3
    p = obj.P.to_dense()
    p = p + np.triu(p, 1).T
    x = np.linalg.solve(p[np.ix_(cols, cols)], -obj.q[cols])
    np.testing.assert_allclose(x, [0.5, 1.5, 3.5])
    problem.v_track = None  # from rest: no linear part at all
    assert not np.any(term.compute(problem, None).q)  # type: ignore[arg-type]


def test_a_capped_solve_is_used_when_its_iterate_meets_the_rows() -> None:
    """One ADMM iteration, judged by the rows' own violation, not OSQP's consensus residual.

    Rows ``x0 + x1 <= 1`` and ``x0 >= 0``: the violation at x is ``max(0, x0 + x1 - 1, -x0)``.
    """
    qp = QP(2, [_Box()], [_Target()], {"eps_abs": 1e-10, "eps_rel": 1e-10}, 1e-6)
    dummy = None
    assert qp.solve(dummy, dummy).optimal  # type: ignore[arg-type]
    qp.update_settings(max_iter=1, check_termination=1)
    for warm, usable in (([3.0, 3.0], True), ([0.0, 0.0], False)):
        sol = qp.solve(dummy, dummy, x_warm=np.array(warm))  # type: ignore[arg-type]
        x0, x1 = sol.x
        by_hand = max(0.0, x0 + x1 - 1.0, -x0)
        assert sol.status == "maximum iterations reached"
        assert sol.violation == pytest.approx(by_hand, abs=1e-12)
        assert sol.found == usable == (by_hand <= 1e-6)
        if usable:  # OSQP's residual says no, the plan itself is within every row
            assert sol.primal_residual > 1e-2


def test_update_settings_before_and_after_setup() -> None:
    """A capped iteration count shows in the next solve; bad names and values are refused."""
    qp = QP(2, [_Box()], [_Target()], {"eps_abs": 1e-10, "eps_rel": 1e-10})
    qp.update_settings(max_iter=4000, check_termination=1)  # before setup: kept for it
    assert qp.settings["check_termination"] == 1
    dummy = None
    assert qp.solve(dummy, dummy).found  # type: ignore[arg-type]
    qp.update_settings(max_iter=1)
    sol = qp.solve(dummy, dummy, x_warm=np.zeros(2))  # type: ignore[arg-type]
    assert (sol.status, sol.iterations) == ("maximum iterations reached", 1)
    with pytest.raises(SolverSetupError, match=r"\['scaling'\] cannot be updated; updatable: "):
        qp.update_settings(scaling=0)
    with pytest.raises(SolverSetupError, match=r"refused the settings \{'max_iter': 0\}"):
        qp.update_settings(max_iter=0)
    assert qp.settings["max_iter"] == 1  # the refused value is not in force
    qp.update_settings(max_iter=4000)
    sol = qp.solve(dummy, dummy, x_warm=np.zeros(2))  # type: ignore[arg-type]
    assert sol.optimal
    np.testing.assert_allclose(sol.x, [0.5, 0.5], atol=1e-7)


# OSQP 1.1 iterations on this tick: cold, warm-started from the cold solution, then again.
# OSQP is deterministic; the numbers may move by one termination check (5 iterations) with the
# last bits of the data on another CPU, and change when the formulation or the solver does.
PINNED = {"panda": (395, 55, 15), "athlete": (405, 55, 15)}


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
