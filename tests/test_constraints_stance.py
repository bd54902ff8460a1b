"""Stance rows on ATHLETE: the Jacobian columns by structure, and wheels that stand still."""

from __future__ import annotations

import numpy as np
import pinocchio as pin

import robot_models
from executor.config import ExecutorConfig
from executor.constraints.stance import ROW_SCALE, stance_velocity_target
from executor.horizon import HorizonProblem
from executor.mpc import TubeMPC


def test_drift_target_by_hand() -> None:
    pos = np.array([[0.0, 0.0, 0.0], [0.01, 0.0, 0.0]])
    anchors = np.zeros((2, 3))
    w = stance_velocity_target(pos, anchors, gain=1.0, max_speed=0.002)
    np.testing.assert_allclose(w, [[0.0, 0.0, 0.0], [-0.002, 0.0, 0.0]])  # capped at 2 mm/s
    w = stance_velocity_target(pos * 0.1, anchors, gain=1.0, max_speed=0.002)
    np.testing.assert_allclose(w[1], [-0.001, 0.0, 0.0])


def test_rows_hold_the_wheels() -> None:
    robot = robot_models.load("athlete")
    cfg = ExecutorConfig(w_base=1e4, w_base_vel=1.0)  # a chassis that wants to move
    mpc = TubeMPC(robot, cfg)
    s, lay = mpc.structure, mpc.layout
    # wheel i is moved by the base and its own leg only
    assert [c.size for c in s.stance_other_cols] == [6] * 5
    assert all(c.size == 0 for c in s.stance_tool_cols)
    q0 = robot.configuration("manipulate")
    obs = mpc.observe(q0)
    n = cfg.horizon
    problem = HorizonProblem(
        q0=q0,
        v_ref=np.zeros(s.n_joints),
        means=np.tile(obs.tool_position, (n, 1)),
        covariances=np.repeat((0.02**2 * np.eye(3))[None], n, axis=0),
        tube_active=True,
        posture_tool=np.repeat(q0[s.joint_q][s.tool][None], n, axis=0),
        posture_other=q0[s.joint_q][s.other],
        base_target=np.array([0.01, 0.0, 0.0, 0.0, 0.0, 0.0]),  # ask the chassis to move
        stance_velocity=np.zeros((5, 3)),
        w_posture=cfg.w_posture,
    )
    lin = mpc.linearize(problem, np.zeros(lay.n))
    con = mpc.constraint_terms[1].compute(problem, lin)
    a = con.A.to_dense()
    assert a.shape == (15, lay.n)
    # row 0: ROW_SCALE * (wheel 2's x velocity) = J_base[0] nu + J_leg[0] omega_leg
    kin = robot_models.Kinematics(robot)
    kin.update(q0)
    jac = kin.jacobian("limb2_tool")
    np.testing.assert_allclose(a[0, lay.nu], ROW_SCALE * jac[0, :6])
    leg = lay.omega.start + s.stance_other_cols[0]
    np.testing.assert_allclose(a[0, leg], ROW_SCALE * jac[0, s.other_v[s.stance_other_cols[0]]])
    # solve: the chassis moves, every wheel's velocity is zero to first order
    result = mpc.solve(problem)
    assert result.solution.found
    x = result.solution.x
    assert np.linalg.norm(x[lay.nu][:3]) > 1e-4
    dv = lay.tangent(x, s)[0]
    q1 = pin.integrate(robot.model, q0, dv)
    kin.update(q1)
    for i, name in enumerate(robot.stance_frames):
        moved = np.linalg.norm(kin.position(name) - obs.stance_positions[i])
        assert moved < 1e-6  # second order in a 20 ms step
