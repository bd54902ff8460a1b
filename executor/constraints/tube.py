"""The tool inside the tube: a polytope inscribed in each node's ellipsoid, with an L1 slack.

The tube at node k is the ellipsoid ``E_k = {p : (p - mu_k)^T Sigma_k^-1 (p - mu_k) <= r^2}``
with ``r^2 = chi2_3(alpha)``. In the normalised coordinates ``u = L_k^-1 (p - mu_k) / r``
(``Sigma_k = L_k L_k^T``, Cholesky) the ellipsoid is the unit ball and the QP keeps the tool in
the polytope

    P = {u : n_j^T u <= h'  for j = 1..m}

for fixed unit normals ``n_j`` (:func:`polytope_normals`) and ``h' = (1 - margin) h*``, ``h*``
from :func:`inscribed_offset`, the largest offset for which ``P`` lies inside the ball. The
rows of node k, for the linearised tool position ``p_k``, are

    n_j^T L_k^-1 (p_k - mu_k) / r - h' s_k <= h',      s_k >= 0,

so with slack ``s_k`` the tool is in ``(1 + s_k) P``, at most ``1 + s_k`` radii from the mean.
:func:`polytope_vertices` lists the polytope's vertices. The proof that ``P`` is inscribed, and
``h*`` of each normal set: ``docs/mpc.md`` (the tube rows).
"""

from __future__ import annotations

import functools

import numpy as np
from scipy.spatial import ConvexHull

from executor.config import POLYTOPE_FACES
from executor.constraints.constraint import OSQP_INFINITY, Constraint, ConstraintTerm
from executor.errors import ConfigError
from executor.horizon import HorizonProblem, Layout, Linearization
from robot_models import FloatArray


def _icosahedron() -> FloatArray:
    g = (1.0 + 5.0**0.5) / 2.0
    pts = []
    for a in (-1.0, 1.0):
        for b in (-g, g):
            pts += [(0.0, a, b), (a, b, 0.0), (b, 0.0, a)]
    v = np.array(pts)
    out: FloatArray = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


def _normalise(v: FloatArray) -> FloatArray:
    out: FloatArray = v / np.linalg.norm(v, axis=1, keepdims=True)
    return out


@functools.cache
def polytope_normals(n_faces: int) -> FloatArray:
    """Unit face normals of the tube polytope, shape (n_faces, 3), read-only.

    Args:
        n_faces: 6 (cube), 12 (icosahedron vertices), 32 (icosahedron and dodecahedron
            vertices) or 42 (the icosahedron subdivided once, on the sphere).

    Raises:
        ConfigError: for another number.
    """
    if n_faces not in POLYTOPE_FACES:
        raise ConfigError("tube_faces", n_faces, f"must be one of {POLYTOPE_FACES}")
    if n_faces == 6:
        out = np.vstack([np.eye(3), -np.eye(3)])
    else:
        ico = _icosahedron()
        hull = ConvexHull(ico)
        if n_faces == 12:
            out = ico
        elif n_faces == 32:
            centres = _normalise(ico[hull.simplices].mean(axis=1))
            out = np.vstack([ico, centres])
        else:
            edges = sorted(
                {
                    (min(int(a), int(b)), max(int(a), int(b)))
                    for s in hull.simplices
                    for a, b in ((s[0], s[1]), (s[1], s[2]), (s[0], s[2]))
                }
            )
            mids = _normalise(np.array([ico[a] + ico[b] for a, b in edges]))
            out = np.vstack([ico, mids])
    out = np.ascontiguousarray(out, dtype=np.float64)
    out.setflags(write=False)
    return out


def inscribed_offset(normals: FloatArray) -> float:
    """The largest h with ``{u : normals @ u <= h}`` inside the unit ball (``h*`` above).

    Args:
        normals: unit normals, shape (m, 3), whose convex hull holds the origin inside.

    Returns:
        ``min_F d_F`` over the facets ``f_F^T x <= d_F`` of the normals' convex hull.

    Raises:
        ValueError: when the origin is not inside the hull (the polytope is unbounded).
    """
    hull = ConvexHull(np.asarray(normals, dtype=np.float64))
    offsets = -hull.equations[:, 3]
    if not np.all(offsets > 1e-12):
        raise ValueError("the origin is not inside the normals' convex hull")
    return float(offsets.min())


def polytope_vertices(normals: FloatArray, h: float) -> FloatArray:
    """Vertices of ``{u : normals @ u <= h}``, one per facet of the normals' hull.

    Args:
        normals: unit normals, shape (m, 3).
        h: the offset, > 0.

    Returns:
        Shape (n_vertices, 3): ``h f_F / d_F`` (duplicates where facets are coplanar).
    """
    hull = ConvexHull(np.asarray(normals, dtype=np.float64))
    f = hull.equations[:, :3]
    d = -hull.equations[:, 3]
    out: FloatArray = h * f / d[:, None]
    return out


class TubeConstraint(ConstraintTerm):
    """The polytope rows of every node, and the slacks' sign rows.

    Rows: ``m`` per node (node-major), then one ``s_k >= 0`` row per node.

    Args:
        layout: the decision vector's layout.
        n_faces: faces of the polytope (see :func:`polytope_normals`).
        radius: the ellipsoid's Mahalanobis radius ``r = sqrt(chi2_3(alpha))``.
        margin: extra shrink, ``h' = (1 - margin) h*``.
    """

    name = "tube"

    def __init__(self, layout: Layout, n_faces: int, radius: float, margin: float) -> None:
        self.layout = layout
        self.normals = polytope_normals(n_faces)
        self.h_star = inscribed_offset(self.normals)
        self.h = (1.0 - margin) * self.h_star
        self.radius = float(radius)
        m, horizon = self.normals.shape[0], layout.horizon
        self.n_faces = m
        n_t, n_b = layout.n_tool, layout.n_base
        width = n_t + n_b + 1
        rows = np.repeat(np.arange(horizon * m), width)
        cols = np.empty((horizon, m, width), dtype=np.int64)
        for k in range(1, horizon + 1):
            block = [layout.tool_col(k, j) for j in range(n_t)]
            block += list(range(layout.nu.start, layout.nu.stop))
            block.append(layout.slack.start + k - 1)
            cols[k - 1] = np.array(block)[None, :]
        rows = np.concatenate([rows, horizon * m + np.arange(horizon)])
        all_cols = np.concatenate([cols.ravel(), layout.slack.start + np.arange(horizon)])
        super().__init__(horizon * m + horizon, layout.n, rows, all_cols)
        self._width = width

    def face_matrices(
        self, covariances: FloatArray, chol_inv: FloatArray | None = None
    ) -> FloatArray:
        """``G_k = normals @ L_k^-1 / r`` for every node, shape (N, m, 3).

        Row j of ``G_k`` maps a tool offset ``p - mu_k`` [m] to ``n_j^T u``.

        Args:
            covariances: shape (N, 3, 3), SPD.
            chol_inv: their ``L_k^-1`` if already known, shape (N, 3, 3).
        """
        inv = np.linalg.inv(np.linalg.cholesky(covariances)) if chol_inv is None else chol_inv
        out: FloatArray = (self.normals @ inv) / self.radius
        return out

    def compute(self, problem: HorizonProblem, lin: Linearization) -> Constraint:
        """Polytope rows from the tool Jacobians and the tube at every node."""
        lay = self.layout
        horizon, m = lay.horizon, self.n_faces
        g = self.face_matrices(problem.covariances, problem.precision_factors())
        a_tool = g @ lin.tool_jac_joints  # (N, m, n_tool)
        parts = [a_tool]
        # offset: p_bar - mu - J x_bar
        offset = lin.tool_position - problem.means
        offset = offset - np.einsum("kij,kj->ki", lin.tool_jac_joints, lay.tool_block(lin.x_bar))
        if lay.n_base:
            t = lay.node_times[:, None, None]
            jb = t * lin.tool_jac_base  # (N, 3, 6)
            parts.append(g @ jb)
            offset = offset - jb @ lin.x_bar[lay.nu]
        parts.append(np.full((horizon, m, 1), -self.h))
        data = np.concatenate(parts, axis=2).ravel()
        data = np.concatenate([data, np.ones(horizon)])
        lower = np.concatenate([np.full(horizon * m, -OSQP_INFINITY), np.zeros(horizon)])
        if problem.tube_active:
            upper_rows = self.h - np.einsum("kje,ke->kj", g, offset).ravel()
        else:
            upper_rows = np.full(horizon * m, OSQP_INFINITY)
        upper = np.concatenate([upper_rows, np.full(horizon, OSQP_INFINITY)])
        return Constraint(self.block(data), lower, upper)

    def slack_needed(
        self, tool: FloatArray, means: FloatArray, covariances: FloatArray
    ) -> FloatArray:
        """The least slack of every node for given tool positions, shape (N,).

        Args:
            tool: tool positions [m], shape (N, 3).
            means: tube centres [m], shape (N, 3).
            covariances: tube covariances [m^2], shape (N, 3, 3).

        Returns:
            ``max(0, max_j n_j^T u_k / h' - 1)``.
        """
        g = self.face_matrices(covariances)
        proj = np.einsum("kje,ke->kj", g, tool - means)
        out: FloatArray = np.maximum(0.0, proj.max(axis=1) / self.h - 1.0)
        return out
