"""The CasADi reference: its forward kinematics against Pinocchio, and the QP against it."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

import robot_models
from executor.config import ExecutorConfig
from executor.horizon import HorizonProblem
from executor.mpc import TubeMPC
from executor.reference import CasadiKinematics, ReferenceProgram, exp6


@pytest.fixture(scope="module")
def athlete() -> robot_models.Robot:
    return robot_models.load("athlete")


@pytest.fixture(scope="module")
def panda() -> robot_models.Robot:
    return robot_models.load("panda")


def _random_q(robot: robot_models.Robot, rng: np.random.Generator) -> np.ndarray:
    q = robot.configuration(robot.default_configuration)
    lim = robot.limits
    q[robot.joint_slice_q] = rng.uniform(np.maximum(lim.q_min, -3), np.minimum(lim.q_max, 3))
    if robot.floating_base:
        q[:3] = rng.normal(size=3)
        quat = rng.normal(size=4)
        q[3:7] = quat / np.linalg.norm(quat)
    return q


@pytest.mark.parametrize("name", ["athlete", "panda"])
def test_casadi_fk_matches_pinocchio(name: str, request: pytest.FixtureRequest) -> None:
    robot = request.getfixturevalue(name)
    kin = CasadiKinematics(robot.model)
    frames = [robot.frame_id(robot.tool_frame), *(robot.frame_id(f) for f in robot.stance_frames)]
    fk = kin.function(frames)
    data = robot.create_data()
    rng = np.random.default_rng(7)
    for _ in range(5):
        q = _random_q(robot, rng)
        pin.framesForwardKinematics(robot.model, data, q)
        expected = np.stack([data.oMf[f].translation for f in frames], axis=1)
        np.testing.assert_allclose(np.array(fk(q)), expected, atol=1e-12)


def test_exp6_matches_pinocchio() -> None:
    v = ca.SX.sym("v", 6)
    rot, pos = exp6(v)
    f = ca.Function("exp6", [v], [rot, pos])
    rng = np.random.default_rng(1)
    for scale in (1.0, 1e-3, 1e-6, 0.0):
        twist = scale * rng.normal(size=6)
        m = pin.exp6(pin.Motion(twist))
        r, p = f(twist)
        np.testing.assert_allclose(np.array(r), m.rotation, atol=1e-14)
        np.testing.assert_allclose(np.array(p).ravel(), m.translation, atol=1e-14)


def test_tangent_fk_matches_integrate(athlete: robot_models.Robot) -> None:
    kin = CasadiKinematics(athlete.model)
    tool = athlete.frame_id(athlete.tool_frame)
    f = kin.tangent_function([tool])
    data = athlete.create_data()
    rng = np.random.default_rng(2)
    q0 = _random_q(athlete, rng)
    for scale in (0.3, 1e-3):
        dv = scale * rng.normal(size=athlete.nv)
        q1 = pin.integrate(athlete.model, q0, dv)
        pin.framesForwardKinematics(athlete.model, data, q1)
        np.testing.assert_allclose(
            np.array(f(q0, dv)).ravel(), data.oMf[tool].translation, atol=1e-12
        )


def _problem(mpc: TubeMPC, offset: np.ndarray, sigma: float) -> HorizonProblem:
    """A fixed horizon: a still tube ``offset`` away from the tool, the robot at rest."""
    s, n = mpc.structure, mpc.config.horizon
    q0 = mpc.robot.configuration(mpc.robot.default_configuration)
    obs = mpc.observe(q0)
    qj = q0[s.joint_q]
    return HorizonProblem(
        q0=q0,
        v_ref=np.zeros(s.n_joints),
        means=np.tile(obs.tool_position + offset, (n, 1)),
        covariances=np.repeat((sigma**2 * np.eye(3))[None], n, axis=0),
        tube_active=True,
        posture_tool=np.repeat(qj[s.tool][None], n, axis=0),
        posture_other=qj[s.other],
        base_target=np.zeros(s.n_base),
        stance_velocity=np.zeros((s.n_stance, 3)),
        w_posture=mpc.config.w_posture,
    )


TOLERANCE = 0.06
"""Largest relative excess of the QP plan's exact cost over the exact optimum. The largest
measured is the Panda at the tube's edge (second case): 5.5 %, of which 4.6 % with the braking
term off (the inscribed polytope is smaller than the ellipsoid, so the QP pulls the tool in
harder at the first nodes), 0.9 % more with it on (``w_brake = 30``)."""

BAND = 0.1
"""Containment is compared at nodes more than this many tube radii from the tube's surface:
nearer, the QP's smaller polytope and linearisation may put a node on the other side."""

CASES = [
    # (robot, tube offset [m], sigma [m]): inside the tube, at its edge, thrown far out
    ("panda", (0.01, 0.0, -0.005), 0.01),
    ("panda", (0.0, 0.03, 0.0), 0.01),
    ("panda", (0.08, -0.05, 0.0), 0.01),
    ("athlete", (0.02, 0.0, -0.01), 0.02),
    ("athlete", (0.0, 0.06, 0.02), 0.02),
    ("athlete", (0.15, 0.1, 0.0), 0.02),
]


@pytest.mark.parametrize(("name", "offset", "sigma"), CASES)
def test_qp_against_the_reference(
    name: str, offset: tuple[float, float, float], sigma: float, request: pytest.FixtureRequest
) -> None:
    """Same containment node by node; the QP's plan costs little more under the exact cost.

    The QP's joint motion is scored by the exact program's cost with its slacks set to the
    least the true ellipsoids need (the QP's own slacks are larger: its polytopes are smaller).
    """
    robot = request.getfixturevalue(name)
    cfg = ExecutorConfig(osqp_eps_abs=1e-7, osqp_eps_rel=1e-7, osqp_max_iter=20000, deadline_ms=1e4)
    mpc = TubeMPC(robot, cfg)
    problem = _problem(mpc, np.array(offset), sigma)
    qp = mpc.solve(problem).solution
    for _ in range(3):  # re-linearise around the QP's own plan, as the shifted plan does
        qp = mpc.solve(problem, x_bar=qp.x).solution
    assert qp.found, qp.status
    ref = ReferenceProgram(robot, cfg)
    exact = ref.solve(problem, x0=qp.x)
    assert exact.success, exact.status
    ratio_qp = ref.radius_ratio(problem, qp.x)
    ref_ratio = exact.radius_ratio
    # containment agrees at every node farther than BAND radii from the tube's surface
    clear = np.abs(ref_ratio - 1.0) > BAND
    np.testing.assert_array_equal((ratio_qp <= 1.0)[clear], (ref_ratio <= 1.0)[clear])
    # and where the QP's slack is zero its tool is inside (the inscribed polytope)
    zero = qp.x[mpc.layout.slack] <= 1e-6
    assert np.all(ratio_qp[zero] <= 1.0 + 1e-3)
    x_qp = qp.x.copy()
    x_qp[mpc.layout.slack] = np.maximum(0.0, ratio_qp - 1.0)
    cost_qp = ref.objective(problem, x_qp)
    print(f"{name} {offset}: QP {cost_qp:.6g}, exact {exact.objective:.6g}")
    assert cost_qp >= exact.objective - 1e-6 * (1 + abs(exact.objective))
    assert cost_qp <= exact.objective + TOLERANCE * abs(exact.objective) + 1e-6
