"""The tube-following MPC: linearise around the shifted previous plan, update the QP, solve.

One :class:`TubeMPC` per robot. Every tick the controller calls :meth:`TubeMPC.observe` with
the measured configuration (forward kinematics of the tool and the stance frames, and the
stance Jacobians, once) and then :meth:`TubeMPC.solve` with the tick's
:class:`~executor.horizon.HorizonProblem`:

1. **Shift.** The previous solution moved one node earlier (:meth:`TubeMPC.shifted_plan`), or
   without one the joints' braking profile (:meth:`TubeMPC.braking_guess`), is the
   linearisation point ``x_bar`` and OSQP's warm start.
2. **Linearise.** The tool's position and Jacobian at every node's
   ``integrate(q0, tangent_k(x_bar))`` and at the stopping configuration after the last node
   (:meth:`TubeMPC.linearize`, through the MPC's one :class:`robot_models.Kinematics`).
3. **Update and solve** the fixed-pattern QP (:mod:`executor.qp`) built from the constraint
   terms (:mod:`executor.constraints`) and the objectives (:mod:`executor.objectives`).

The formulation and the reasons behind it: ``docs/mpc.md``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from executor.config import ExecutorConfig
from executor.constraints import (
    JointLimitConstraint,
    StanceConstraint,
    TubeConstraint,
    braking_profile,
)
from executor.constraints.constraint import ConstraintTerm
from executor.horizon import HorizonProblem, Layout, Linearization
from executor.objectives import (
    BrakingObjective,
    ObjectiveTerm,
    PostureObjective,
    SlackObjective,
    SmoothnessObjective,
    TrackingObjective,
)
from executor.qp import QP, QPSolution
from executor.structure import RobotStructure
from robot_models import FloatArray, Kinematics, Robot


@dataclass(frozen=True)
class Observation:
    """Forward kinematics at the measured configuration.

    Attributes:
        q0: the configuration, shape (nq,).
        tool_position: tool frame position [m], shape (3,).
        stance_positions: stance frame positions [m], shape (n_stance, 3).
    """

    q0: FloatArray
    tool_position: FloatArray
    stance_positions: FloatArray


@dataclass(frozen=True)
class MPCResult:
    """One tick's solve.

    Attributes:
        solution: the QP solution (check ``solution.found``).
        q_target: joint position targets of the first node [rad], shape (n_joints,).
        v_target: joint velocity targets over the first interval [rad/s], shape (n_joints,).
        slack: tube slack at every node (radius units), shape (N,).
        predicted_tool: linearised tool positions at the nodes [m], shape (N, 3).
        linearization: the kinematics the QP was built from.
    """

    solution: QPSolution
    q_target: FloatArray
    v_target: FloatArray
    slack: FloatArray
    predicted_tool: FloatArray
    linearization: Linearization


class TubeMPC:
    """The horizon QP of one robot, set up once and updated every tick.

    Args:
        robot: the robot (``robot_models.Robot``).
        config: the executor configuration.
        kinematics: the ``robot_models.Kinematics`` to use (one is made when None).
    """

    def __init__(
        self, robot: Robot, config: ExecutorConfig, kinematics: Kinematics | None = None
    ) -> None:
        self.robot = robot
        self.config = config
        self.structure = RobotStructure.from_robot(robot)
        s = self.structure
        self.layout = Layout(
            horizon=config.horizon,
            dt=config.dt,
            n_tool=s.n_tool,
            n_base=s.n_base,
            n_other=s.n_other,
        )
        self.kin = kinematics if kinematics is not None else Kinematics(robot)
        self.tube = TubeConstraint(
            self.layout, config.tube_faces, config.radius, config.tube_margin
        )
        self.constraint_terms: list[ConstraintTerm] = [
            JointLimitConstraint(s, self.layout, config.servo_lag),
            StanceConstraint(s, self.layout),
            self.tube,
        ]
        self.braking = BrakingObjective(
            s, self.layout, config.w_brake, config.chi2, config.servo_lag
        )
        self.objective_terms: list[ObjectiveTerm] = [
            TrackingObjective(self.layout, config.w_track, config.chi2),
            self.braking,
            SmoothnessObjective(s, self.layout, config.w_acc, config.w_vel, config.w_base_vel),
            PostureObjective(s, self.layout, config.w_base),
            SlackObjective(self.layout, config.slack_penalty),
        ]
        self.qp = QP(
            self.layout.n,
            self.constraint_terms,
            self.objective_terms,
            {
                "eps_abs": config.osqp_eps_abs,
                "eps_rel": config.osqp_eps_rel,
                "max_iter": config.osqp_max_iter,
                "rho": config.osqp_rho,
                "polishing": False,
                "check_termination": 5,
                "adaptive_rho_interval": 25,
                "time_limit": config.deadline_ms * 1e-3,
            },
            accept_residual=config.osqp_accept_residual,
        )
        self._tool_name = robot.tool_frame
        self._stance_names = tuple(robot.stance_frames)
        self._tool_cols = s.tool_v
        self._tangents = np.zeros((config.horizon + 1, s.nv))  # linearize's, rewritten per tick
        self._obs: Observation | None = None
        self._stance_jac: FloatArray = np.zeros((s.n_stance, 3, s.nv))
        self._plan: FloatArray | None = None
        self._failures = 0
        self.last_problem: HorizonProblem | None = None
        """The horizon problem of the last solve (for the benchmark and the reference)."""

    # -- kinematics ------------------------------------------------------------------------

    def observe(self, q0: FloatArray, *, check: bool = True) -> Observation:
        """Forward kinematics and stance Jacobians at the measured configuration.

        Args:
            q0: configuration, shape (nq,).
            check: validate ``q0`` (:meth:`robot_models.Kinematics.update`); the controller,
                which has checked the state already, passes False.

        Returns:
            The tool and stance frame positions.

        Raises:
            robot_models.errors.ConfigurationError: for a malformed ``q0`` when ``check``.
        """
        kin = self.kin
        kin.update(q0, check=check)
        tool = kin.position(self._tool_name)
        stance = np.zeros((self.structure.n_stance, 3))
        jac = np.empty_like(self._stance_jac)  # a new array: old linearisations keep theirs
        for i, name in enumerate(self._stance_names):
            stance[i] = kin.position(name)
            jac[i] = kin.jacobian(name)
        self._stance_jac = jac
        self._obs = Observation(np.array(q0, dtype=np.float64), tool, stance)
        return self._obs

    @property
    def observation(self) -> Observation | None:
        """The kinematics of the last observed configuration (None before the first)."""
        return self._obs

    @property
    def plan(self) -> FloatArray | None:
        """The last usable solution (the next tick's warm start before shifting), or None."""
        return None if self._plan is None else self._plan.copy()

    def tool_jacobian(self) -> FloatArray:
        """The tool's translational Jacobian at the last observed configuration, (3, nv)."""
        return self.kin.jacobian(self._tool_name)

    def linearize(self, problem: HorizonProblem, x_bar: FloatArray) -> Linearization:
        """Tool kinematics at every node's linearisation point, stance Jacobians at q0.

        Args:
            problem: the tick's horizon data (``q0`` must be the last observed one).
            x_bar: the linearisation point, shape (n,).

        Returns:
            The linearisation.
        """
        s, lay = self.structure, self.layout
        if self._obs is None or not np.array_equal(self._obs.q0, problem.q0):
            self.observe(problem.q0)
        tangents = self._tangents  # the nodes, then the stopping point
        lay.tangent(x_bar, s, out=tangents[:-1])
        tangents[-1] = tangents[-2]
        tangents[-1, self._tool_cols] += self.braking.stop_displacement(x_bar, problem.v_track)
        pos, jac = self.kin.frame_kinematics_at(problem.q0, tangents, self._tool_name, check=False)
        jt = jac[:, :, self._tool_cols]
        jb = jac[:, :, : s.n_base]
        sj = self._stance_jac
        return Linearization(
            x_bar=x_bar,
            tool_position=pos[:-1],
            tool_jac_joints=jt[:-1],
            tool_jac_base=jb[:-1],
            stop_position=pos[-1],
            stop_jac_joints=jt[-1],
            stop_jac_base=jb[-1],
            stance_jac_base=sj[:, :, : s.n_base],
            stance_jac_tool=sj[:, :, s.tool_v],
            stance_jac_other=sj[:, :, s.other_v],
            stance_jac=sj,
        )

    # -- warm start --------------------------------------------------------------------------

    def braking_guess(self, problem: HorizonProblem) -> FloatArray:
        """The decision vector of the joints braking to rest (tool chain), the rest still."""
        s, lay = self.structure, self.layout
        v_ref = np.clip(problem.v_ref, -s.v_max, s.v_max)
        _, b = braking_profile(v_ref[s.tool], s.a_max[s.tool], lay.dt, lay.horizon)
        x = np.zeros(lay.n)
        x[: lay.horizon * lay.n_tool] = b.ravel()
        return x

    def shifted_plan(self) -> FloatArray | None:
        """The previous solution shifted by one node (None without one)."""
        if self._plan is None:
            return None
        lay = self.layout
        x = self._plan.copy()
        d = lay.tool_block(self._plan)
        shifted = np.empty_like(d)
        shifted[:-1] = d[1:] - d[0]
        shifted[-1] = 2.0 * d[-1] - d[-2] - d[0]
        lay.tool_block(x)[:] = shifted
        sl = x[lay.slack]
        x[lay.slack] = np.concatenate([sl[1:], sl[-1:]])
        return x

    def reset(self) -> None:
        """Forget the previous plan (the next solve starts from the braking profile)."""
        self._plan = None

    # -- solve -----------------------------------------------------------------------------------

    def joint_targets(
        self, x: FloatArray, problem: HorizonProblem
    ) -> tuple[FloatArray, FloatArray]:
        """Joint position and velocity targets of the first node of a decision vector."""
        s, lay = self.structure, self.layout
        q_j = problem.q0[s.joint_q]
        dq = np.zeros(s.n_joints)
        dq[s.tool] = lay.tool_block(x)[0]
        dq[s.other] = lay.dt * x[lay.omega]
        return q_j + dq, dq / lay.dt

    def solve(self, problem: HorizonProblem, x_bar: FloatArray | None = None) -> MPCResult:
        """Shift, linearise, update and solve one tick.

        Args:
            problem: the tick's horizon data.
            x_bar: the linearisation point to use instead of the shifted previous plan (to
                re-linearise a fixed problem around its own solution, as tests and the
                benchmark do), shape (n,).

        Returns:
            The result; after three failed solves in a row the previous plan is dropped (the
            next solve starts from the braking profile).
        """
        if x_bar is None:
            x_bar = self.shifted_plan()
        if x_bar is None:
            x_bar = self.braking_guess(problem)
        lin = self.linearize(problem, x_bar)
        self.last_problem = problem
        sol = self.qp.solve(problem, lin, x_warm=x_bar)
        x = sol.x
        if sol.found:
            self._plan = x.copy()
            self._failures = 0
        else:
            # keep the old plan as the next warm start unless failures go on
            self._failures += 1
            if self._failures >= 3:
                self._plan = None
        q_t, v_t = self.joint_targets(x, problem)
        return MPCResult(
            solution=sol,
            q_target=q_t,
            v_target=v_t,
            slack=np.maximum(x[self.layout.slack], 0.0),
            predicted_tool=lin.predicted_tool(x, self.layout),
            linearization=lin,
        )
