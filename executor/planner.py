"""The approach planner: a joint path to the tube's first node, planned by CasADi and IPOPT.

:class:`ApproachPlanner` solves, from the measured configuration ``q0``, for ``K`` waypoints
``q^m = integrate(q0, d^m)`` (tangent displacements ``d^m``, m = 1..K):

    minimise   sum_m |W (d^m - d^{m-1})|^2 + w_posture |q^K - q_posture|^2      (d^0 = 0)
    subject to every joint of every waypoint within its position limits (a joint already
               outside stays no further out than it is),
               every stance frame of every waypoint at its anchor (exact kinematics),
               the tool at the last waypoint inside the first node's ellipsoid shrunk to
               ``approach_tolerance / 2`` of its radius,

with ``W = diag(1 / v_max)`` on the joints (10 on the floating base) and the forward kinematics
of :class:`executor.reference.CasadiKinematics`. The path is then timed with one trapezoidal
profile of the path parameter whose speed and acceleration keep every joint within
:data:`SPEED_FRACTION` of its velocity and acceleration limits on every segment, and the tool
within ``approach_speed`` and ``approach_accel``. When IPOPT finds no such path,
:meth:`ApproachPlanner.plan` raises :class:`executor.errors.PlanningError`. When and why the
executor plans: ``docs/tube_clock.md`` (the approach).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from executor.config import ExecutorConfig
from executor.errors import PlanningError
from executor.reference import CasadiKinematics
from executor.structure import RobotStructure
from robot_models import FloatArray, Robot

SPEED_FRACTION = 0.8
"""Fraction of the joints' velocity and acceleration limits a planned path uses."""


@dataclass(frozen=True)
class ApproachPlan:
    """A timed joint path from the measured configuration to the tube's first node.

    Attributes:
        q0: the start configuration, shape (nq,).
        waypoints: configurations ``q^0 = q0 .. q^K``, shape (K + 1, nq).
        tangents: their tangent displacements from q0, shape (K + 1, nv).
        tool: the tool position at every waypoint [m], shape (K + 1, 3).
        duration: time to run the path [s].
        t_ramp: acceleration time of the path parameter's trapezoid [s].
        speed: the path parameter's cruise speed [waypoints/s].
        residual: the tool's distance to the target mean at the last waypoint [m].
        solve_time: planning time [s].
        model: the robot's Pinocchio model (to integrate along the path).
    """

    q0: FloatArray
    waypoints: FloatArray
    tangents: FloatArray
    tool: FloatArray
    duration: float
    t_ramp: float
    speed: float
    residual: float
    solve_time: float
    model: pin.Model

    def parameter(self, t: FloatArray) -> FloatArray:
        """The path parameter sigma in [0, K] at times t [s]."""
        k = self.waypoints.shape[0] - 1
        t = np.clip(np.asarray(t, dtype=np.float64), 0.0, self.duration)
        tr, v, dur = self.t_ramp, self.speed, self.duration
        a = v / tr if tr > 0 else 0.0
        up = 0.5 * a * t**2
        cruise = 0.5 * a * tr**2 + v * (t - tr)
        down = k - 0.5 * a * (dur - t) ** 2
        out: FloatArray = np.where(t < tr, up, np.where(t <= dur - tr, cruise, down))
        return np.clip(out, 0.0, float(k))

    def _interp(self, values: FloatArray, t: FloatArray) -> FloatArray:
        sigma = self.parameter(t)
        k = values.shape[0] - 1
        i0 = np.minimum(np.floor(sigma).astype(np.int64), k - 1)
        f = (sigma - i0)[:, None]
        out: FloatArray = (1.0 - f) * values[i0] + f * values[i0 + 1]
        return out

    def tool_at(self, t: FloatArray) -> FloatArray:
        """Tool reference points at times t (linear between waypoints), shape (len(t), 3)."""
        return self._interp(self.tool, t)

    def q_at(self, t: FloatArray) -> FloatArray:
        """Configurations along the path at times t, shape (len(t), nq)."""
        dv = self._interp(self.tangents, t)
        return np.stack([pin.integrate(self.model, self.q0, d) for d in dv])


class ApproachPlanner:
    """Plans approach paths for one robot.

    Args:
        robot: the robot.
        config: the executor configuration (``approach_waypoints``, ``approach_tolerance``,
            ``alpha``, ``w_posture``).
    """

    def __init__(self, robot: Robot, config: ExecutorConfig) -> None:
        self.robot = robot
        self.config = config
        self.structure = RobotStructure.from_robot(robot)
        self.kin = CasadiKinematics(robot.model)
        self._build()

    def _build(self) -> None:
        s, cfg = self.structure, self.config
        k_max = cfg.approach_waypoints
        nv, nq = s.nv, s.nq
        d = ca.SX.sym("d", nv, k_max)
        q0 = ca.SX.sym("q0", nq)
        target = ca.SX.sym("mu", 3)
        linv = ca.SX.sym("Linv", 3, 3)
        posture = ca.SX.sym("qp", s.n_joints)
        anchors = ca.SX.sym("a", 3, max(s.n_stance, 1))
        w_v = np.ones(nv)
        w_v[s.joint_v] = 1.0 / s.v_max
        if s.n_base:
            w_v[: s.n_base] = 10.0  # the chassis should hardly move
        wv = ca.DM(w_v)
        cost: ca.SX = ca.SX(0)
        prev = ca.SX.zeros(nv, 1)
        g = []
        for m in range(k_max):
            dm = d[:, m]
            cost = cost + ca.sumsqr(wv * (dm - prev))
            prev = dm
            for i, fid in enumerate(s.stance_frames):
                g.append(self.kin.frame_position_tangent(int(fid), q0, dm) - anchors[:, i])
        last = d[:, k_max - 1]
        q_last = ca.vertcat(
            *[q0[int(iq)] + last[int(iv)] for iq, iv in zip(s.joint_q, s.joint_v, strict=True)]
        )
        cost = cost + cfg.w_posture * ca.sumsqr(q_last - posture)
        tool = self.kin.frame_position_tangent(s.tool_frame, q0, last)
        u = linv @ (tool - target) / cfg.radius
        g.append(ca.dot(u, u))
        params = ca.vertcat(q0, target, ca.vec(linv), posture, ca.vec(anchors))
        nlp = {"x": ca.vec(d), "p": params, "f": cost, "g": ca.vertcat(*g)}
        opts: dict[str, Any] = {
            "ipopt.print_level": 0,
            "print_time": False,
            "ipopt.sb": "yes",
            "ipopt.tol": 1e-8,
            "ipopt.max_iter": 300,
        }
        self._solver = ca.nlpsol("approach", "ipopt", nlp, opts)
        self._tool_fn = ca.Function("tool", [q0, last], [tool])
        self._n_stance_rows = 3 * s.n_stance * k_max
        self._k = k_max

    def plan(
        self,
        q0: FloatArray,
        target_mean: FloatArray,
        target_covariance: FloatArray,
        anchors: FloatArray,
        posture: FloatArray | None = None,
    ) -> ApproachPlan:
        """Plan a path from ``q0`` to the tube's first node.

        Args:
            q0: the measured configuration, shape (nq,).
            target_mean: the first node's mean [m], shape (3,).
            target_covariance: its covariance [m^2], shape (3, 3), SPD.
            anchors: where the stance frames must stay [m], shape (n_stance, 3).
            posture: configuration the path should end near (q0 when None), shape (nq,).

        Returns:
            The timed path.

        Raises:
            PlanningError: when IPOPT finds no path that ends inside the target ellipsoid
                with every wheel at its anchor and every joint within its limits.
        """
        s, cfg, k_max = self.structure, self.config, self._k
        t0 = time.perf_counter()
        q_j = q0[s.joint_q]
        lo = np.minimum(s.q_min, q_j) - q_j
        hi = np.maximum(s.q_max, q_j) - q_j
        lbx = np.full((s.nv, k_max), -np.inf)
        ubx = np.full((s.nv, k_max), np.inf)
        lbx[s.joint_v, :] = lo[:, None]
        ubx[s.joint_v, :] = hi[:, None]
        linv = np.linalg.inv(np.linalg.cholesky(target_covariance))
        post = (posture if posture is not None else q0)[s.joint_q]
        anc = anchors.T if s.n_stance else np.zeros((3, 1))
        params = np.concatenate(
            [q0, target_mean, linv.ravel(order="F"), post, anc.ravel(order="F")]
        )
        ratio = 0.5 * cfg.approach_tolerance
        lbg = np.concatenate([np.zeros(self._n_stance_rows), [-np.inf]])
        ubg = np.concatenate([np.zeros(self._n_stance_rows), [ratio**2]])
        guess = np.zeros((s.nv, k_max))
        try:
            out = self._solver(
                x0=guess.ravel(order="F"),
                p=params,
                lbx=lbx.ravel(order="F"),
                ubx=ubx.ravel(order="F"),
                lbg=lbg,
                ubg=ubg,
            )
        except RuntimeError as exc:
            raise PlanningError(target_mean.tolist(), math.inf, f"solver error: {exc}") from exc
        stats = self._solver.stats()
        status = str(stats.get("return_status", ""))
        d = np.array(out["x"]).reshape((s.nv, k_max), order="F")
        tool_end = np.array(self._tool_fn(q0, d[:, -1])).ravel()
        residual = float(np.linalg.norm(tool_end - target_mean))
        g = np.array(out["g"]).ravel()
        stance_err = float(np.max(np.abs(g[:-1]))) if self._n_stance_rows else 0.0
        inside = g[-1] <= ratio**2 * (1.0 + 1e-6) + 1e-9
        if not (stats.get("success", False) and inside and stance_err < 1e-6):
            raise PlanningError(target_mean.tolist(), residual, status)
        tangents = np.vstack([np.zeros(s.nv), d.T])
        model = self.robot.model
        waypoints = np.stack([pin.integrate(model, q0, t) for t in tangents])
        tools = np.stack([np.array(self._tool_fn(q0, t)).ravel() for t in tangents])
        # time the path: per segment, the joints' rates per unit path parameter
        seg = np.abs(np.diff(tangents[:, s.joint_v], axis=0))  # (K, n_joints)
        peak = np.max(seg, axis=0)
        with np.errstate(divide="ignore"):
            speed = float(np.min(np.where(peak > 0, SPEED_FRACTION * s.v_max / peak, np.inf)))
            accel = float(np.min(np.where(peak > 0, SPEED_FRACTION * s.a_max / peak, np.inf)))
        # and the tool no faster than the straight approach would move it
        seg_tool = np.linalg.norm(np.diff(tools, axis=0), axis=1)
        if seg_tool.max() > 0:
            speed = min(speed, cfg.approach_speed / float(seg_tool.max()))
            accel = min(accel, cfg.approach_accel / float(seg_tool.max()))
        if not math.isfinite(speed):
            speed, accel = 1.0, 1.0
        length = float(k_max)
        t_ramp = speed / accel
        if length < speed * t_ramp:  # triangle profile
            t_ramp = math.sqrt(length / accel)
            speed = accel * t_ramp
            duration = 2.0 * t_ramp
        else:
            duration = length / speed + t_ramp
        return ApproachPlan(
            q0=np.array(q0, dtype=np.float64),
            waypoints=waypoints,
            tangents=tangents,
            tool=tools,
            duration=duration,
            t_ramp=t_ramp,
            speed=speed,
            residual=residual,
            solve_time=time.perf_counter() - t0,
            model=model,
        )
