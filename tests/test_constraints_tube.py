"""The tube polytope: inscribed in the ellipsoid (the proof, checked), rows by hand, QP."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial import HalfspaceIntersection

from executor.config import POLYTOPE_FACES, ExecutorConfig
from executor.constraints import TubeConstraint, inscribed_offset, polytope_normals
from executor.constraints.constraint import OSQP_INFINITY
from executor.errors import ConfigError
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives import Objective, ObjectiveTerm, SlackObjective, TrackingObjective
from executor.qp import QP


def _vertices(normals: np.ndarray, h: float) -> np.ndarray:
    """Vertices of {u : normals u <= h}, computed independently of the module (scipy)."""
    halfspaces = np.hstack([normals, -h * np.ones((normals.shape[0], 1))])
    return HalfspaceIntersection(halfspaces, np.zeros(3)).intersections


@pytest.mark.parametrize("n_faces", POLYTOPE_FACES)
def test_normals_are_unit_and_distinct(n_faces: int) -> None:
    n = polytope_normals(n_faces)
    assert n.shape == (n_faces, 3)
    np.testing.assert_allclose(np.linalg.norm(n, axis=1), 1.0, atol=1e-12)
    gram = n @ n.T - np.eye(n_faces)
    assert gram.max() < 1.0 - 1e-6  # no two normals coincide


def test_offsets_match_known_solids() -> None:
    # cube normals: the polytope is the cube of inradius h, its vertices at h * sqrt(3)
    assert inscribed_offset(polytope_normals(6)) == pytest.approx(1.0 / math.sqrt(3.0))
    # icosahedron vertices as normals: the polytope is a dodecahedron, whose inradius over
    # circumradius is sqrt((5 + 2 sqrt 5) / 15)
    expected = math.sqrt((5.0 + 2.0 * math.sqrt(5.0)) / 15.0)
    assert inscribed_offset(polytope_normals(12)) == pytest.approx(expected, rel=1e-12)
    assert inscribed_offset(polytope_normals(32)) > 0.92
    assert inscribed_offset(polytope_normals(42)) > 0.93


@pytest.mark.parametrize("n_faces", POLYTOPE_FACES)
def test_polytope_vertices_lie_in_the_unit_ball(n_faces: int) -> None:
    """The proof's claim, checked vertex by vertex: max |vertex| = h / h* <= 1."""
    normals = polytope_normals(n_faces)
    h_star = inscribed_offset(normals)
    verts = _vertices(normals, h_star)
    radii = np.linalg.norm(verts, axis=1)
    assert radii.max() <= 1.0 + 1e-9
    assert radii.max() == pytest.approx(1.0, abs=1e-9)  # the offset is the largest one that fits
    # just above h*, some vertex pokes out
    assert np.linalg.norm(_vertices(normals, 1.001 * h_star), axis=1).max() > 1.0


def test_inscribed_in_a_general_ellipsoid() -> None:
    """Vertices mapped through mu + r L u satisfy (p - mu)^T Sigma^-1 (p - mu) <= r^2."""
    rng = np.random.default_rng(3)
    a = rng.normal(size=(3, 3))
    sigma = a @ a.T + 0.1 * np.eye(3)
    mu = np.array([0.3, -1.0, 2.0])
    r2 = ExecutorConfig().chi2
    layout = Layout(horizon=1, dt=0.1, n_tool=3, n_base=0, n_other=0)
    term = TubeConstraint(layout, 12, math.sqrt(r2), margin=0.0)
    g = term.face_matrices(sigma[None])[0]  # rows n_j^T L^-1 / r
    # vertices of {p : g (p - mu) <= h*}
    halfspaces = np.hstack([g, -(g @ mu + term.h)[:, None]])
    verts = HalfspaceIntersection(halfspaces, mu).intersections
    maha2 = np.einsum("ki,ij,kj->k", verts - mu, np.linalg.inv(sigma), verts - mu)
    assert maha2.max() <= r2 * (1 + 1e-9)


def test_unknown_face_count() -> None:
    with pytest.raises(ConfigError, match="tube_faces"):
        polytope_normals(7)


def _cartesian(horizon: int = 2) -> tuple[Layout, Linearization]:
    """A 'robot' whose tool-chain joints are the tool's x, y, z (Jacobian = identity)."""
    layout = Layout(horizon=horizon, dt=0.1, n_tool=3, n_base=0, n_other=0)
    lin = Linearization(
        x_bar=np.zeros(layout.n),
        tool_position=np.tile([1.0, 2.0, 3.0], (horizon, 1)),
        tool_jac_joints=np.repeat(np.eye(3)[None], horizon, axis=0),
        tool_jac_base=np.zeros((horizon, 3, 0)),
        stance_jac_base=np.zeros((0, 3, 0)),
        stance_jac_tool=np.zeros((0, 3, 3)),
        stance_jac_other=np.zeros((0, 3, 0)),
        stance_jac=np.zeros((0, 3, 3)),
    )
    return layout, lin


def _problem(
    layout: Layout, means: np.ndarray, sigma: float, active: bool = True
) -> HorizonProblem:
    n = layout.horizon
    return HorizonProblem(
        q0=np.zeros(3),
        v_ref=np.zeros(3),
        means=means,
        covariances=np.repeat((sigma**2 * np.eye(3))[None], n, axis=0),
        tube_active=active,
        posture_tool=np.zeros((n, 3)),
        posture_other=np.zeros(0),
        base_target=np.zeros(0),
        stance_velocity=np.zeros((0, 3)),
        w_posture=0.0,
    )


def test_rows_by_hand() -> None:
    """Sigma = s^2 I and J = I, so row j of node k reads

    n_j^T dq_k / (s r) - h s_k <= h - n_j^T e / (s r).
    """
    layout, lin = _cartesian()
    radius, sigma = 2.0, 0.5
    term = TubeConstraint(layout, 6, radius, margin=0.0)
    means = np.array([[1.0, 2.0, 3.5], [1.0, 2.0, 3.5]])  # the tool is 0.5 below the mean in z
    con = term.compute(_problem(layout, means, sigma), lin)
    a = con.A.to_dense()
    h = 1.0 / math.sqrt(3.0)
    # node 1, face +z (normal (0, 0, 1) is row 2 of the cube normals)
    np.testing.assert_allclose(a[2, :3], [0.0, 0.0, 1.0 / (sigma * radius)])
    assert a[2, layout.slack.start] == pytest.approx(-h)
    assert a[2, layout.slack.start + 1] == 0.0
    # e = p_bar - mu = (0, 0, -0.5): u_z = -0.5 / (0.5 * 2) = -0.5, so the bound is h + 0.5
    assert con.u[2] == pytest.approx(h + 0.5)
    assert con.u[5] == pytest.approx(h - 0.5)  # face -z
    assert con.l[0] <= -OSQP_INFINITY
    # the slacks' sign rows: s_k >= 0
    np.testing.assert_allclose(a[12:, layout.slack], np.eye(2))
    np.testing.assert_allclose(con.l[12:], 0.0)
    # switched off (approach): the polytope rows have no upper bound
    off = term.compute(_problem(layout, means, sigma, active=False), lin)
    assert np.all(off.u[:12] >= OSQP_INFINITY)


def test_slack_needed_matches_rows() -> None:
    layout, _ = _cartesian(horizon=1)
    term = TubeConstraint(layout, 12, 2.0, margin=0.0)
    cov = np.array([0.1**2 * np.eye(3)])
    mean = np.zeros((1, 3))
    inside = np.array([[0.05, 0.0, 0.0]])  # u = 0.25
    assert term.slack_needed(inside, mean, cov)[0] == 0.0
    far = np.array([[0.6, 0.0, 0.0]])  # |u| = 3
    s = term.slack_needed(far, mean, cov)[0]
    assert s > 3.0 - 1.0  # the polytope is inside the ball: its slack is at least |u| - 1


class _Pull(ObjectiveTerm):
    """A linear cost that pushes every node's tool along ``direction`` (unbounded alone)."""

    def __init__(self, layout: Layout, direction: np.ndarray, force: float) -> None:
        super().__init__(layout.n, np.zeros(0, np.int64), np.zeros(0, np.int64))
        self._q = np.zeros(layout.n)
        self._q[: layout.horizon * 3] = -force * np.tile(direction, layout.horizon)

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Objective:
        return Objective(self.block(np.zeros(0)), self._q)


@pytest.mark.parametrize("n_faces", [6, 12, 32])
def test_zero_slack_qp_solution_is_inside_the_ellipsoid(n_faces: int) -> None:
    """A pull outwards against the tube rows: with zero slack the tool stays in the ellipsoid.

    The pull is weaker than the slack penalty, so the slack stays zero and the tool ends on the
    polytope's boundary in the pulling direction: inside the ellipsoid, at least h* radii out.
    """
    layout, lin = _cartesian(horizon=3)
    cfg = ExecutorConfig()
    radius, sigma = cfg.radius, 0.05
    tube = TubeConstraint(layout, n_faces, radius, margin=0.0)
    means = np.tile([1.0, 2.0, 3.0], (3, 1))
    problem = _problem(layout, means, sigma)
    direction = np.array([0.6, -0.48, 0.64])
    qp = QP(
        layout.n,
        [tube],
        [
            TrackingObjective(layout, 1e-3, cfg.chi2),
            _Pull(layout, direction, 1.0),
            SlackObjective(layout, 1e3),
        ],
        {"eps_abs": 1e-10, "eps_rel": 1e-10, "max_iter": 200000, "polishing": True},
    )
    sol = qp.solve(problem, lin)
    assert sol.found
    assert np.max(np.abs(sol.x[layout.slack])) < 1e-7
    p = lin.predicted_tool(sol.x, layout)
    maha = np.linalg.norm((p - means) / sigma, axis=1)
    assert np.all(maha <= radius * (1 + 1e-6))
    assert np.all(maha >= 0.99 * tube.h_star * radius)
