"""The exact reference: the MPC horizon as a nonlinear program (CasADi, IPOPT).

:class:`ReferenceProgram` solves the same horizon as the QP of :mod:`executor.mpc`, without
its linearised kinematics and inscribed polytopes:

- the same decision vector (:class:`executor.horizon.Layout`) and the same linear joint-limit
  rows and bounds (:class:`executor.constraints.JointLimitConstraint`);
- the same smoothness, posture and slack costs (their Hessian and linear part are taken from
  the QP's own objective terms, which do not depend on the linearisation);
- the tool position at every node from *nonlinear* forward kinematics, ``p(q0 (+) tangent_k)``,
  in the tracking cost and in the *true* ellipsoid constraints
  ``|L_k^-1 (p_k - mu_k)|^2 / r^2 <= (1 + s_k)^2`` (same slack meaning as the QP's rows);
- the tool's stopping point after the horizon (:class:`executor.objectives.BrakingObjective`)
  from forward kinematics at the stopping configuration, the last node's tangent plus
  ``C (v_N - b_N)`` on the tool chain;
- the stance frames' exact displacement over the first interval,
  ``p_i(q_1) - p_i(q0) = dt w_i``, for the QP's velocity rows ``J_i x = w_i``.

:class:`CasadiKinematics` is forward kinematics in CasADi, rebuilt from the Pinocchio model:
``oMi[j] = oMi[parent(j)] * jointPlacements[j] * M_j(q_j)`` with ``M_j`` a rotation about the
joint axis (Rodrigues) or a translation along it, a free-flyer root from its position and
quaternion, and ``oMf = oMi[parentJoint] * frame.placement``; the tangent step of a free flyer
is Pinocchio's ``M0 * exp6(v)`` (:func:`exp6`). Why it exists: ``docs/mpc.md`` (the exact
reference).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from executor.config import ExecutorConfig
from executor.constraints import JointLimitConstraint
from executor.constraints.constraint import OSQP_INFINITY
from executor.errors import ReferenceSolveError, RobotModelUnsupported
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives import (
    BrakingObjective,
    PostureObjective,
    SlackObjective,
    SmoothnessObjective,
)
from executor.structure import RobotStructure
from robot_models import FloatArray, Robot

_AXES = {
    "JointModelRX": (0, "R"),
    "JointModelRY": (1, "R"),
    "JointModelRZ": (2, "R"),
    "JointModelPX": (0, "P"),
    "JointModelPY": (1, "P"),
    "JointModelPZ": (2, "P"),
}

Pose = tuple[ca.SX, ca.SX]  # (R 3x3, p 3x1)


def _skew(w: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(0, -w[2], w[1]),
        ca.horzcat(w[2], 0, -w[0]),
        ca.horzcat(-w[1], w[0], 0),
    )


def _quat_matrix(qx: ca.SX, qy: ca.SX, qz: ca.SX, qw: ca.SX) -> ca.SX:
    return ca.vertcat(
        ca.horzcat(1 - 2 * (qy**2 + qz**2), 2 * (qx * qy - qz * qw), 2 * (qx * qz + qy * qw)),
        ca.horzcat(2 * (qx * qy + qz * qw), 1 - 2 * (qx**2 + qz**2), 2 * (qy * qz - qx * qw)),
        ca.horzcat(2 * (qx * qz - qy * qw), 2 * (qy * qz + qx * qw), 1 - 2 * (qx**2 + qy**2)),
    )


def exp6(v: ca.SX) -> Pose:
    """SE(3) exponential of a twist ``v = (linear, angular)``, Pinocchio's convention.

    Args:
        v: twist, 6x1 (linear [m], angular [rad]).

    Returns:
        ``(R, p)`` of ``exp(v)``; near zero rotation (|w| < 1e-4) the coefficients come from
        their series, so values and derivatives stay finite.
    """
    rho, w = v[:3], v[3:6]
    t2 = ca.dot(w, w)
    small = t2 < 1e-8
    t2_safe = ca.if_else(small, 1.0, t2)
    t = ca.sqrt(t2_safe)
    a = ca.if_else(small, 1 - t2 / 6 + t2**2 / 120, ca.sin(t) / t)
    b = ca.if_else(small, 0.5 - t2 / 24 + t2**2 / 720, (1 - ca.cos(t)) / t2_safe)
    c = ca.if_else(small, 1.0 / 6 - t2 / 120 + t2**2 / 5040, (t - ca.sin(t)) / (t2_safe * t))
    k = _skew(w)
    k2 = k @ k
    eye = ca.SX.eye(3)
    rot = eye + a * k + b * k2
    vmat = eye + b * k + c * k2
    return rot, vmat @ rho


def _axis_rotation(axis: FloatArray, angle: ca.SX) -> ca.SX:
    k = ca.SX(_skew_np(axis))
    return ca.SX.eye(3) + ca.sin(angle) * k + (1 - ca.cos(angle)) * (k @ k)


def _skew_np(a: FloatArray) -> FloatArray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


class CasadiKinematics:
    """Forward kinematics of a Pinocchio model as CasADi expressions.

    Args:
        model: the Pinocchio model (only read). Supported joints: a free-flyer root, and
            revolute or prismatic joints (axis-aligned or unaligned) of one DOF.

    Raises:
        RobotModelUnsupported: for any other joint type.
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self.nq, self.nv = int(model.nq), int(model.nv)
        self._joints: list[tuple[str, FloatArray, int, int, int, FloatArray, FloatArray]] = []
        for j in range(1, model.njoints):
            kind = model.joints[j].shortname()
            if kind in _AXES:
                idx, typ = _AXES[kind]
                axis = np.zeros(3)
                axis[idx] = 1.0
            elif kind == "JointModelRevoluteUnaligned":
                typ, axis = "R", np.array(model.joints[j].extract().axis, dtype=np.float64)
            elif kind == "JointModelPrismaticUnaligned":
                typ, axis = "P", np.array(model.joints[j].extract().axis, dtype=np.float64)
            elif kind == "JointModelFreeFlyer" and j == 1 and model.parents[j] == 0:
                typ, axis = "F", np.zeros(3)
            else:
                raise RobotModelUnsupported(str(model.names[j]), f"type {kind} has no CasADi FK")
            placement = model.jointPlacements[j]
            self._joints.append(
                (
                    typ,
                    axis,
                    int(model.parents[j]),
                    int(model.idx_qs[j]),
                    int(model.idx_vs[j]),
                    np.array(placement.rotation),
                    np.array(placement.translation),
                )
            )
        self.floating = bool(self._joints and self._joints[0][0] == "F")

    def _chain(self, joint: int) -> list[int]:
        out = []
        while joint > 0:
            out.append(joint)
            joint = int(self.model.parents[joint])
        return out[::-1]

    def joint_pose(self, joint: int, q: ca.SX, base: Pose | None = None) -> Pose:
        """World pose of joint ``joint`` at configuration ``q`` (nq x 1).

        Args:
            joint: joint index (1..njoints-1).
            q: configuration expression, nq x 1 (joint entries read from it).
            base: the free flyer's pose to use instead of the one in ``q`` (the tangent
                form of :meth:`frame_position_tangent`).

        Returns:
            ``(R, p)``.
        """
        rot: ca.SX = ca.SX.eye(3)
        pos: ca.SX = ca.SX.zeros(3, 1)
        for j in self._chain(joint):
            typ, axis, _, iq, _, r_pl, p_pl = self._joints[j - 1]
            if typ == "F":
                if base is not None:
                    rot, pos = base
                else:
                    rot = _quat_matrix(q[iq + 3], q[iq + 4], q[iq + 5], q[iq + 6])
                    pos = q[iq : iq + 3]
                continue
            pos = pos + rot @ ca.SX(p_pl)
            rot = rot @ ca.SX(r_pl)
            if typ == "R":
                rot = rot @ _axis_rotation(axis, q[iq])
            else:
                pos = pos + rot @ ca.SX(axis) * q[iq]
        return rot, pos

    def frame_position(self, frame: int, q: ca.SX, base: Pose | None = None) -> ca.SX:
        """World position of frame ``frame`` (an index into ``model.frames``), 3 x 1."""
        f = self.model.frames[frame]
        rot, pos = self.joint_pose(int(f.parentJoint), q, base)
        return pos + rot @ ca.SX(np.array(f.placement.translation))

    def base_pose(self, q0: ca.SX, dv: ca.SX) -> Pose | None:
        """The free flyer's pose ``M(q0) * exp6(dv[:6])`` (None for a fixed base)."""
        if not self.floating:
            return None
        r0 = _quat_matrix(q0[3], q0[4], q0[5], q0[6])
        re, pe = exp6(dv[:6])
        return r0 @ re, q0[:3] + r0 @ pe

    def tangent_configuration(self, q0: ca.SX, dv: ca.SX) -> ca.SX:
        """``q0`` with every one-DOF joint moved by ``dv`` (the base is left to base_pose)."""
        parts = []
        for typ, _, _, iq, iv, _, _ in self._joints:
            if typ == "F":
                parts.append(q0[iq : iq + 7])
            else:
                parts.append(q0[iq] + dv[iv])
        return ca.vertcat(*parts) if parts else q0

    def frame_position_tangent(self, frame: int, q0: ca.SX, dv: ca.SX) -> ca.SX:
        """Position of a frame at ``integrate(q0, dv)``, 3 x 1."""
        q = self.tangent_configuration(q0, dv)
        return self.frame_position(frame, q, self.base_pose(q0, dv))

    def function(self, frames: list[int]) -> ca.Function:
        """A CasADi function ``q (nq) -> positions (3, len(frames))``."""
        q = ca.SX.sym("q", self.nq)
        out = ca.horzcat(*[self.frame_position(f, q) for f in frames])
        return ca.Function("fk", [q], [out])

    def tangent_function(self, frames: list[int]) -> ca.Function:
        """A CasADi function ``(q0 (nq), dv (nv)) -> positions (3, len(frames))``."""
        q0 = ca.SX.sym("q0", self.nq)
        dv = ca.SX.sym("dv", self.nv)
        out = ca.horzcat(*[self.frame_position_tangent(f, q0, dv) for f in frames])
        return ca.Function("fk_tangent", [q0, dv], [out])


@dataclass(frozen=True)
class ReferenceSolution:
    """IPOPT's solution of the exact horizon.

    Attributes:
        success: True when IPOPT converged.
        status: IPOPT's return status.
        x: the decision vector, shape (n,).
        objective: the cost at x (same function as :meth:`ReferenceProgram.objective`).
        iterations: IPOPT iterations.
        solve_time: wall time of the solve [s].
        tool: tool position at every node [m], shape (N, 3).
        radius_ratio: ``|u_k|``, the tool's distance from the mean in tube radii, shape (N,).
        slack: the slack at every node, shape (N,).
    """

    success: bool
    status: str
    x: FloatArray
    objective: float
    iterations: int
    solve_time: float
    tool: FloatArray
    radius_ratio: FloatArray
    slack: FloatArray


class ReferenceProgram:
    """The horizon as an NLP, built once per robot and configuration, solved by IPOPT.

    Args:
        robot: the robot.
        config: the executor configuration (horizon, weights, alpha).
        ipopt_options: extra IPOPT options (``print_level`` is 0 by default).
    """

    def __init__(
        self,
        robot: Robot,
        config: ExecutorConfig,
        ipopt_options: dict[str, object] | None = None,
    ) -> None:
        self.robot = robot
        self.config = config
        self.structure = s = RobotStructure.from_robot(robot)
        self.layout = lay = Layout(config.horizon, config.dt, s.n_tool, s.n_base, s.n_other)
        self.kin = CasadiKinematics(robot.model)
        self.limits = JointLimitConstraint(s, lay, config.servo_lag)
        self._lq_terms = [
            SmoothnessObjective(s, lay, config.w_acc, config.w_vel, config.w_base_vel),
            PostureObjective(s, lay, config.w_base),
            SlackObjective(lay, config.slack_penalty),
        ]
        n, horizon = lay.n, lay.horizon
        rows = np.concatenate([t.rows for t in self._lq_terms])
        cols = np.concatenate([t.cols for t in self._lq_terms])
        keys = np.unique(cols * n + rows)
        self._p_rows, self._p_cols = keys % n, keys // n
        self._p_keys = keys
        sparsity = ca.Sparsity.triplet(n, n, self._p_rows.tolist(), self._p_cols.tolist())
        x = ca.SX.sym("x", n)
        q0 = ca.SX.sym("q0", s.nq)
        means = ca.SX.sym("mu", 3, horizon)
        linv = ca.SX.sym("Linv", 9, horizon)
        p_lq = ca.SX.sym("P", sparsity)
        q_lq = ca.SX.sym("q", n)
        w_stance = ca.SX.sym("w", 3, max(s.n_stance, 1))
        b_last = ca.SX.sym("b", s.n_tool)  # the feed-forward of the last interval
        params = ca.vertcat(
            q0,
            ca.vec(means),
            ca.vec(linv),
            p_lq.nz[:],
            q_lq,
            ca.vec(w_stance),
            b_last,
        )
        self._n_params = int(params.shape[0])
        radius = config.radius
        tool_cost: ca.SX = ca.SX(0)
        tube_g = []
        slack = x[lay.slack.start : lay.slack.stop]
        tangents = self._tangents(x)
        tool_pts = []
        for k in range(horizon):
            p = self.kin.frame_position_tangent(s.tool_frame, q0, tangents[k])
            tool_pts.append(p)
            lk = ca.reshape(linv[:, k], 3, 3)
            u = lk @ (p - means[:, k]) / radius
            uu = ca.dot(u, u)
            tool_cost = tool_cost + config.w_track * uu
            tube_g.append(uu - (1 + slack[k]) ** 2)
        brake = BrakingObjective(s, lay, config.w_brake, config.chi2, config.servo_lag)
        stop = ca.SX(tangents[-1])  # a copy: the last node keeps its own tangent
        for j, iv in enumerate(s.tool_v):
            v_last = (x[lay.tool_col(horizon, j)] - x[lay.tool_col(horizon - 1, j)]) / lay.dt
            stop[int(iv)] += float(brake.stop_time[j]) * (v_last - b_last[j])
        p_stop = self.kin.frame_position_tangent(s.tool_frame, q0, stop)
        u_stop = ca.reshape(linv[:, horizon - 1], 3, 3) @ (p_stop - means[:, horizon - 1]) / radius
        tool_cost = tool_cost + config.w_brake * ca.dot(u_stop, u_stop)
        full_p = p_lq + ca.triu(p_lq, False).T  # symmetric from the upper triangle
        cost = tool_cost + 0.5 * ca.dot(x, full_p @ x) + ca.dot(q_lq, x)
        stance_g = []
        for i, fid in enumerate(s.stance_frames):
            p1 = self.kin.frame_position_tangent(int(fid), q0, tangents[0])
            p0 = self.kin.frame_position(int(fid), q0)
            stance_g.append((p1 - p0) / lay.dt - w_stance[:, i])
        lin_rows = self.limits.block(self.limits.values).to_dense()
        g_lin = ca.DM(lin_rows) @ x
        g = ca.vertcat(g_lin, *stance_g, *tube_g)
        self._n_lin = lin_rows.shape[0]
        self._n_stance = 3 * s.n_stance
        self._n_tube = horizon
        nlp = {"x": x, "p": params, "f": cost, "g": g}
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-9,
            "ipopt.max_iter": 500,
        }
        for key, value in (ipopt_options or {}).items():
            opts[key if "." in key or key == "print_time" else f"ipopt.{key}"] = value
        try:
            self._solver = ca.nlpsol("reference", "ipopt", nlp, opts)
        except RuntimeError as exc:
            raise ReferenceSolveError(f"building the IPOPT program failed: {exc}") from exc
        self._f = ca.Function("objective", [x, params], [cost])
        self._tool = ca.Function("tool", [x, params], [ca.horzcat(*tool_pts)])

    def _tangents(self, x: ca.SX) -> list[ca.SX]:
        s, lay = self.structure, self.layout
        out = []
        for k in range(1, lay.horizon + 1):
            entries = [ca.SX(0)] * s.nv
            for j, iv in enumerate(s.tool_v):
                entries[int(iv)] = x[lay.tool_col(k, j)]
            t = k * lay.dt
            for j in range(s.n_base):
                entries[j] = t * x[lay.nu.start + j]
            for j, iv in enumerate(s.other_v):
                entries[int(iv)] = t * x[lay.omega.start + j]
            out.append(ca.vertcat(*entries))
        return out

    def parameters(self, problem: HorizonProblem) -> FloatArray:
        """The NLP's parameter vector for a horizon problem."""
        s, lay = self.structure, self.layout
        dummy = Linearization(
            x_bar=np.zeros(lay.n),
            tool_position=np.zeros((lay.horizon, 3)),
            tool_jac_joints=np.zeros((lay.horizon, 3, s.n_tool)),
            tool_jac_base=np.zeros((lay.horizon, 3, s.n_base)),
            stance_jac_base=np.zeros((s.n_stance, 3, s.n_base)),
            stance_jac_tool=np.zeros((s.n_stance, 3, s.n_tool)),
            stance_jac_other=np.zeros((s.n_stance, 3, s.n_other)),
            stance_jac=np.zeros((s.n_stance, 3, s.nv)),
        )
        n = lay.n
        p_vals = np.zeros(self._p_keys.size)
        q_lin = np.zeros(n)
        for term in self._lq_terms:
            obj = term.compute(problem, dummy)
            idx = np.searchsorted(self._p_keys, obj.P.cols * n + obj.P.rows)
            np.add.at(p_vals, idx, obj.P.data)
            q_lin += obj.q
        linv = np.linalg.inv(np.linalg.cholesky(problem.covariances))  # (N, 3, 3)
        # CasADi reshapes column-major: column k of linv holds L_k^-1 in column-major order
        linv_cols = np.stack([m.T.ravel() for m in linv], axis=1)
        w = problem.stance_velocity.T if s.n_stance else np.zeros((3, 1))
        b_last = np.zeros(s.n_tool) if problem.v_track is None else problem.v_track[-1]
        return np.concatenate(
            [
                problem.q0,
                problem.means.T.ravel(order="F"),
                linv_cols.ravel(order="F"),
                p_vals,
                q_lin,
                w.ravel(order="F"),
                b_last,
            ]
        )

    def bounds(self, problem: HorizonProblem) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``(lbx, lbg, ubg)``: slacks >= 0; the joint rows' bounds; stance; tube."""
        lay = self.layout
        lbx = np.full(lay.n, -np.inf)
        lbx[lay.slack] = 0.0
        lo, hi = self.limits.bounds(
            problem.q0[self.structure.joint_q], problem.v_ref, problem.v_joints
        )
        lo = np.where(lo <= -OSQP_INFINITY, -np.inf, lo)
        hi = np.where(hi >= OSQP_INFINITY, np.inf, hi)
        tube_hi = np.zeros(self._n_tube) if problem.tube_active else np.full(self._n_tube, np.inf)
        lbg = np.concatenate([lo, np.zeros(self._n_stance), np.full(self._n_tube, -np.inf)])
        ubg = np.concatenate([hi, np.zeros(self._n_stance), tube_hi])
        return lbx, lbg, ubg

    def objective(self, problem: HorizonProblem, x: FloatArray) -> float:
        """The exact horizon cost at a decision vector (for comparing the QP's solution)."""
        return float(self._f(x, self.parameters(problem)))

    def tool_positions(self, problem: HorizonProblem, x: FloatArray) -> FloatArray:
        """Nonlinear tool positions at the nodes for a decision vector, shape (N, 3) [m]."""
        return np.array(self._tool(x, self.parameters(problem))).T

    def radius_ratio(self, problem: HorizonProblem, x: FloatArray) -> FloatArray:
        """``|u_k|``: each node's tool distance from the tube mean in tube radii, shape (N,)."""
        tool = self.tool_positions(problem, x)
        linv = np.linalg.inv(np.linalg.cholesky(problem.covariances))
        u = np.einsum("kij,kj->ki", linv, tool - problem.means) / self.config.radius
        out: FloatArray = np.linalg.norm(u, axis=1)
        return out

    def solve(self, problem: HorizonProblem, x0: FloatArray | None = None) -> ReferenceSolution:
        """Solve the exact horizon with IPOPT.

        Args:
            problem: the horizon data (as given to the QP).
            x0: initial guess, shape (n,) (zeros when None).

        Returns:
            The solution (check ``success``).

        Raises:
            ReferenceSolveError: when IPOPT fails to run (not when it fails to converge).
        """
        lay = self.layout
        params = self.parameters(problem)
        lbx, lbg, ubg = self.bounds(problem)
        guess = np.zeros(lay.n) if x0 is None else np.array(x0, dtype=np.float64)
        guess[lay.slack] = np.maximum(guess[lay.slack], 0.0)
        t0 = time.perf_counter()
        try:
            out = self._solver(x0=guess, p=params, lbx=lbx, lbg=lbg, ubg=ubg)
        except RuntimeError as exc:
            raise ReferenceSolveError(f"IPOPT failed: {exc}") from exc
        elapsed = time.perf_counter() - t0
        stats = self._solver.stats()
        x = np.array(out["x"]).ravel()
        return ReferenceSolution(
            success=bool(stats.get("success", False)),
            status=str(stats.get("return_status", "")),
            x=x,
            objective=float(out["f"]),
            iterations=int(stats.get("iter_count", 0)),
            solve_time=elapsed,
            tool=self.tool_positions(problem, x),
            radius_ratio=self.radius_ratio(problem, x),
            slack=np.maximum(x[lay.slack], 0.0),
        )
