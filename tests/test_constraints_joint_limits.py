"""Joint limit rows: hand-checked bounds, switched-off rows, feasibility from outside the limits."""

from __future__ import annotations

import numpy as np
import pytest

from executor.constraints import JointLimitConstraint, braking_profile
from executor.constraints.constraint import OSQP_INFINITY
from executor.errors import CommandLimitError
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives import PostureObjective, SmoothnessObjective
from executor.qp import QP
from executor.safety import braking_command, check_command, enforce_limits
from executor.structure import RobotStructure


def _structure() -> RobotStructure:
    """Two joints: joint 0 in the tool chain, joint 1 an other joint; limits +-1 rad."""
    i = np.array
    return RobotStructure(
        nq=2,
        nv=2,
        n_base=0,
        joint_names=("a", "b"),
        joint_q=i([0, 1]),
        joint_v=i([0, 1]),
        tool=i([0]),
        other=i([1]),
        tool_frame=0,
        stance_frames=np.zeros(0, np.int64),
        stance_tool_cols=(),
        stance_other_cols=(),
        q_min=i([-1.0, -1.0]),
        q_max=i([1.0, 1.0]),
        v_max=i([0.5, 0.5]),
        a_max=i([2.0, 2.0]),
        chain_root=1,
        chain_root_frame=None,
        chain_reach=1.0,
    )


def _layout(horizon: int = 4) -> Layout:
    return Layout(horizon=horizon, dt=0.1, n_tool=1, n_base=0, n_other=1)


def test_braking_profile_by_hand() -> None:
    # 0.5 rad/s braking at 2 rad/s^2 in steps of 0.1 s: 0.3, 0.1, 0, 0
    w, b = braking_profile(np.array([0.5]), np.array([2.0]), 0.1, 4)
    np.testing.assert_allclose(w[:, 0], [0.3, 0.1, 0.0, 0.0])
    np.testing.assert_allclose(b[:, 0], [0.03, 0.04, 0.04, 0.04])
    w, b = braking_profile(np.array([-0.5]), np.array([2.0]), 0.1, 2)
    np.testing.assert_allclose(w[:, 0], [-0.3, -0.1])


def test_rows_and_bounds_far_from_the_limits() -> None:
    s, lay = _structure(), _layout()
    term = JointLimitConstraint(s, lay)
    a = term.block(term.values).to_dense()
    n = lay.horizon
    assert term.n_rows == 3 * n + 1 + 1
    # velocity row of node 2: (dq_2 - dq_1) / dt
    np.testing.assert_allclose(a[n + 1, :2], [-10.0, 10.0])
    # acceleration row of node 3: (dq_3 - 2 dq_2 + dq_1) / dt^2
    np.testing.assert_allclose(a[2 * n + 2, :3], [100.0, -200.0, 100.0])
    # braking row: dq_N + c (dq_N - dq_{N-1}) / dt with c = v_max / (2 a_max) = 0.125
    np.testing.assert_allclose(a[3 * n, 2:4], [-1.25, 2.25])
    lo, hi = term.bounds(np.array([0.0, 0.0]), np.array([0.2, 0.1]))
    # at the centre: positions and braking cannot reach +-1 rad within the horizon -> off
    assert np.all(lo[:n] <= -OSQP_INFINITY) and np.all(hi[:n] >= OSQP_INFINITY)
    assert lo[3 * n] <= -OSQP_INFINITY
    # |v_k| <= 0.2 + 0.2 k: node 1 cannot exceed 0.5 rad/s (row off), nodes 2.. can (on)
    assert hi[n] >= OSQP_INFINITY
    np.testing.assert_allclose(hi[n + 1 : 2 * n], 0.5)
    # acceleration of node 1: dq_1 / dt^2 in [v_ref / dt - a, v_ref / dt + a] = [0, 4]
    assert (lo[2 * n], hi[2 * n]) == pytest.approx((0.0, 4.0))
    assert (lo[2 * n + 1], hi[2 * n + 1]) == pytest.approx((-2.0, 2.0))
    # the other joint: omega in [0.1 - 0.2, 0.1 + 0.2] (acceleration binds first)
    assert (lo[-1], hi[-1]) == pytest.approx((-0.1, 0.3))


def test_rows_switch_on_near_a_limit() -> None:
    s, lay = _structure(), _layout()
    term = JointLimitConstraint(s, lay)
    n = lay.horizon
    # 5 cm below the upper limit at 0.4 rad/s: the positions of late nodes can reach it
    _, hi = term.bounds(np.array([0.95, 0.95]), np.array([0.4, 0.4]))
    assert hi[n - 1] == pytest.approx(0.05)  # node N position row on
    assert hi[0] >= OSQP_INFINITY  # node 1 cannot get there yet
    assert hi[3 * n] == pytest.approx(0.05)  # braking row on
    assert hi[n + n - 1] == pytest.approx(0.5)  # velocity row of node N on: 0.4 + 4 * 0.2 > 0.5
    # other joint: q0 + (N dt + c) omega <= q_max wants omega <= 0.05 / 0.525, but in one
    # tick it can only brake to 0.4 - 0.2 = 0.2 rad/s: the bound widens to that
    assert hi[-1] == pytest.approx(0.2)
    _, hi = term.bounds(np.array([0.95, 0.95]), np.array([0.1, 0.1]))
    assert hi[-1] == pytest.approx(0.05 / 0.525)  # slow enough: the position bound holds


def _qp(s: RobotStructure, lay: Layout) -> QP:
    return QP(
        lay.n,
        [JointLimitConstraint(s, lay)],
        [SmoothnessObjective(s, lay, 1e-3, 1e-3, 0.0), PostureObjective(s, lay, 0.0)],
        {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 50000},
    )


def _problem(
    s: RobotStructure, lay: Layout, q0: np.ndarray, v_ref: np.ndarray, target: float
) -> HorizonProblem:
    n = lay.horizon
    return HorizonProblem(
        q0=q0,
        v_ref=v_ref,
        means=np.zeros((n, 3)),
        covariances=np.repeat(np.eye(3)[None], n, axis=0),
        tube_active=False,
        posture_tool=np.full((n, 1), target),
        posture_other=np.array([target]),
        base_target=np.zeros(0),
        stance_velocity=np.zeros((0, 3)),
        w_posture=10.0,
    )


def _lin(lay: Layout) -> Linearization:
    n = lay.horizon
    return Linearization(
        x_bar=np.zeros(lay.n),
        tool_position=np.zeros((n, 3)),
        tool_jac_joints=np.zeros((n, 3, 1)),
        tool_jac_base=np.zeros((n, 3, 0)),
        stance_jac_base=np.zeros((0, 3, 0)),
        stance_jac_tool=np.zeros((0, 3, 1)),
        stance_jac_other=np.zeros((0, 3, 1)),
        stance_jac=np.zeros((0, 3, 2)),
    )


@pytest.mark.parametrize(
    ("q0", "v_ref"),
    [
        (np.array([1.2, 1.2]), np.array([0.0, 0.0])),  # beyond the upper limit, at rest
        (np.array([1.2, -1.3]), np.array([0.5, -0.5])),  # beyond, and still moving outwards
        (np.array([0.99, 0.99]), np.array([0.5, 0.5])),  # inside but too fast to stop in time
    ],
)
def test_feasible_from_outside_the_limits(q0: np.ndarray, v_ref: np.ndarray) -> None:
    """pink's issue 206: the QP must stay feasible; the joints move back, never further out."""
    s, lay = _structure(), _layout()
    qp = _qp(s, lay)
    # the posture pulls further out: the rows must stop that
    sol = qp.solve(_problem(s, lay, q0, v_ref, target=np.sign(q0[0]) * 3.0), _lin(lay))
    assert sol.found, sol.status
    w, b = braking_profile(np.clip(v_ref, -0.5, 0.5), s.a_max, lay.dt, lay.horizon)
    dq = lay.tool_block(sol.x)[:, 0]
    for k in range(lay.horizon):
        if q0[0] > 1.0:  # no further out than braking takes it
            assert q0[0] + dq[k] <= max(1.0, q0[0] + b[k, 0]) + 1e-6
    omega = sol.x[lay.omega][0]
    if q0[1] < -1.0:
        assert omega >= min(0.0, w[0, 1]) - 1e-6


def test_safety_clamp_and_check() -> None:
    s = _structure()
    q, v, clamped = enforce_limits(
        s, np.array([1.5, -0.2]), np.array([0.9, 0.0]), np.array([0.45, 0.0]), 0.1
    )
    assert clamped
    np.testing.assert_allclose(q, [1.0, -0.2])
    np.testing.assert_allclose(v, [0.5, 0.0])  # v_prev + a dt = 0.65, then v_max = 0.5
    check_command(s, q, v, np.array([0.45, 0.0]), 0.1)
    with pytest.raises(CommandLimitError, match="position of joint 'a'"):
        check_command(s, np.array([1.1, 0.0]), np.zeros(2), np.zeros(2), 0.1)
    with pytest.raises(CommandLimitError, match="acceleration"):
        check_command(s, np.zeros(2), np.array([0.0, 0.3]), np.zeros(2), 0.1)
    with pytest.raises(CommandLimitError) as info:
        check_command(s, np.zeros(2), np.array([0.0, 0.6]), np.array([0.0, 0.5]), 0.1)
    assert info.value.joint == "b" and info.value.quantity == "velocity"
    assert info.value.bound == 0.5


def test_braking_command() -> None:
    s = _structure()
    # joint a could lose 0.2 of 0.4 rad/s in a tick, joint b all of its 0.1: the common factor
    # is set by a (1 - 0.2 / 0.4 = 0.5), so both halve and the direction is kept
    q, v = braking_command(s, np.array([0.0, 0.5]), np.array([0.4, -0.1]), 0.1)
    np.testing.assert_allclose(v, [0.2, -0.05])
    np.testing.assert_allclose(q, [0.02, 0.495])
    q, v = braking_command(s, np.array([0.0, 0.5]), np.array([0.1, -0.1]), 0.1)
    np.testing.assert_allclose(v, 0.0)
    # at rest: hold the given position
    q, v = braking_command(s, np.array([0.01, 0.5]), np.zeros(2), 0.1, hold=np.array([0.0, 0.4]))
    np.testing.assert_allclose(q, [0.0, 0.4])
    np.testing.assert_allclose(v, 0.0)


def test_rest_point_moves_the_position_bounds() -> None:
    """The rows keep ``q0 + servo_lag * v0 + dq`` inside: the measured velocity shifts them."""
    s, lay = _structure(), _layout()
    n = lay.horizon
    lagged = JointLimitConstraint(s, lay, servo_lag=0.05)
    q0, v_ref = np.array([0.95, 0.95]), np.array([0.4, 0.4])
    # measured 0.4 rad/s: rest point 0.95 + 0.02, 3 cm left to the upper limit
    _, hi = lagged.bounds(q0, v_ref, np.array([0.4, 0.4]))
    assert hi[n - 1] == pytest.approx(0.03)
    assert hi[3 * n] == pytest.approx(0.03)
    # no measured velocity: the command's stands in; a joint measured at rest: no shift
    _, hi_ref = lagged.bounds(q0, v_ref)
    np.testing.assert_allclose(hi_ref, hi)
    _, hi_rest = lagged.bounds(q0, v_ref, np.zeros(2))
    assert hi_rest[n - 1] == pytest.approx(0.05)
    # moving away from the lower limit loosens it; measured speeds are clipped to v_max
    lo, _ = lagged.bounds(np.array([-0.95, -0.95]), np.zeros(2), np.array([2.0, 2.0]))
    assert lo[3 * n] == pytest.approx(-0.05 - 0.05 * 0.5)
    # the other joint: q_max - rest = 0.03 over N dt + c = 0.525 s
    _, hi_o = lagged.bounds(q0, np.array([0.1, 0.1]), np.array([0.4, 0.4]))
    assert hi_o[-1] == pytest.approx(0.03 / 0.525)


def _lagged_run(servo_lag: float, tau: float, ticks: int = 60) -> tuple[float, float]:
    """Close the loop through a first-order velocity lag ``tau``; the worst excess of each joint.

    The posture pulls both joints (tool chain and other) up through their limit of 1 rad;
    every tick the QP is solved from the measured position and velocity, and the servo's
    velocity u follows the commanded v with ``du/dt = (v - u) / tau``, integrated exactly.
    """
    s = _structure()
    lay = Layout(horizon=6, dt=0.02, n_tool=1, n_base=0, n_other=1)
    qp = QP(
        lay.n,
        [JointLimitConstraint(s, lay, servo_lag)],
        [SmoothnessObjective(s, lay, 1e-4, 1e-4, 0.0), PostureObjective(s, lay, 0.0)],
        {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 100000, "polishing": True},
    )
    q, u = np.array([0.6, 0.6]), np.zeros(2)
    v_cmd = np.zeros(2)
    worst = np.full(2, -np.inf)
    h = lay.dt / 100
    decay = np.exp(-h / tau)
    for _ in range(ticks):
        problem = _problem(s, lay, q, v_cmd, target=3.0)
        problem.v_joints = u.copy()
        sol = qp.solve(problem, _lin(lay))
        assert sol.found, sol.status
        v_cmd = np.array([lay.tool_block(sol.x)[0, 0] / lay.dt, sol.x[lay.omega][0]])
        v_cmd = np.clip(v_cmd, -s.v_max, s.v_max)
        for _ in range(100):
            u_new = v_cmd + (u - v_cmd) * decay
            q = q + v_cmd * h + (u - v_cmd) * tau * (1.0 - decay)
            u = u_new
            worst = np.maximum(worst, q - s.q_max)
    return float(worst[0]), float(worst[1])


def test_a_lagging_servo_stays_inside_with_the_lag_modelled() -> None:
    """Driven to its limit at speed, a joint behind a 50 ms lag passes it unless the rows
    model the lag; with ``servo_lag`` equal to the lag it never does (the rest point's bound)."""
    tool_out, other_out = _lagged_run(servo_lag=0.0, tau=0.05)
    assert max(tool_out, other_out) > 1e-3  # the lag carries it past: the failure modelled
    tool_in, other_in = _lagged_run(servo_lag=0.05, tau=0.05)
    assert tool_in <= 1e-9 and other_in <= 1e-9


def test_feasible_with_the_rest_point_outside() -> None:
    """A joint inside its limit but moving at it faster than its lag can absorb (rest point
    beyond the limit) keeps a feasible QP; the plan moves it back, never further out."""
    s, lay = _structure(), _layout()
    qp = QP(
        lay.n,
        [JointLimitConstraint(s, lay, servo_lag=0.05)],
        [SmoothnessObjective(s, lay, 1e-3, 1e-3, 0.0), PostureObjective(s, lay, 0.0)],
        {"eps_abs": 1e-8, "eps_rel": 1e-8, "max_iter": 50000},
    )
    q0, v_ref = np.array([0.99, 0.99]), np.array([0.0, 0.0])
    problem = _problem(s, lay, q0, v_ref, target=3.0)
    problem.v_joints = np.array([0.5, 0.5])  # rest point 0.99 + 0.025 > 1
    sol = qp.solve(problem, _lin(lay))
    assert sol.found, sol.status
    dq = lay.tool_block(sol.x)[:, 0]
    assert np.all(dq <= 1e-6)  # braking from v_ref = 0 takes it nowhere: it may not go up
    assert sol.x[lay.omega][0] <= 1e-6
