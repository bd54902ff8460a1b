"""The robot as the executor sees it: who moves the tool, who stands, and every joint's limits.

:class:`RobotStructure` sorts a robot's degrees of freedom into three groups, found from the
Pinocchio model's kinematic tree (so the same code runs ATHLETE and a fixed-base arm):

- the *tool chain*: the actuated joints that move the tool frame (ATHLETE: limb 1's six joints;
  Panda: all seven);
- the *floating base* (ATHLETE only), ``v[0:6]``, ``q[0:7]``;
- the *other joints* (ATHLETE: the five stance legs, 30 joints).

It also holds the index sets into ``q`` and ``v``, the tool and stance frames, the joint limits
in command order and a bound on the tool chain's reach. It is built once per robot and never
changes; the horizon's per-tick data is :mod:`executor.horizon`.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from executor.errors import RobotModelUnsupported
from robot_models import FloatArray, Robot

IntArray = NDArray[np.int64]
"""Index arrays of the executor (into ``q``, ``v``, the joints or the decision vector)."""


_ONE_DOF = {
    "JointModelRX",
    "JointModelRY",
    "JointModelRZ",
    "JointModelRevoluteUnaligned",
    "JointModelPX",
    "JointModelPY",
    "JointModelPZ",
    "JointModelPrismaticUnaligned",
}


@dataclass(frozen=True, eq=False)
class RobotStructure:
    """The tool chain, base and other joints of a robot, with their indices.

    Build with :meth:`from_robot`.

    Attributes:
        nq: configuration size.
        nv: tangent size.
        n_base: 6 for a floating base, else 0 (the base occupies v[0:6], q[0:7]).
        joint_names: actuated joints in command order, shape (n_joints,).
        joint_q: index in q of every actuated joint, shape (n_joints,).
        joint_v: index in v of every actuated joint, shape (n_joints,).
        tool: positions (into ``joint_names``) of the tool-chain joints, shape (n_tool,).
        other: positions of the other joints, shape (n_other,).
        tool_frame: frame id of the tool.
        stance_frames: frame ids of the stance frames, shape (n_stance,).
        stance_tool_cols: per stance frame, the tool-chain positions (into ``tool``) of the
            joints that move it.
        stance_other_cols: per stance frame, the positions (into ``other``) of the joints
            that move it.
        q_min: lower position limits of the actuated joints [rad], shape (n_joints,).
        q_max: upper position limits [rad].
        v_max: velocity limits [rad/s].
        a_max: acceleration limits [rad/s^2].
        chain_root: model index of the tool chain's first joint (for the reach test).
        chain_root_frame: name of the frame at that joint's origin (None when the model has
            none).
        chain_reach: upper bound on the distance from the first tool-chain joint's origin to
            the tool frame over all configurations [m].
    """

    nq: int
    nv: int
    n_base: int
    joint_names: tuple[str, ...]
    joint_q: IntArray
    joint_v: IntArray
    tool: IntArray
    other: IntArray
    tool_frame: int
    stance_frames: IntArray
    stance_tool_cols: tuple[IntArray, ...]
    stance_other_cols: tuple[IntArray, ...]
    q_min: FloatArray
    q_max: FloatArray
    v_max: FloatArray
    a_max: FloatArray
    chain_root: int
    chain_root_frame: str | None
    chain_reach: float

    @property
    def n_joints(self) -> int:
        """Number of actuated joints."""
        return len(self.joint_names)

    @property
    def n_tool(self) -> int:
        """Number of tool-chain joints."""
        return int(self.tool.size)

    @property
    def n_other(self) -> int:
        """Number of other joints."""
        return int(self.other.size)

    @property
    def n_stance(self) -> int:
        """Number of stance frames."""
        return int(self.stance_frames.size)

    @property
    def tool_v(self) -> IntArray:
        """Indices in v of the tool-chain joints, shape (n_tool,)."""
        return self.joint_v[self.tool]

    @property
    def other_v(self) -> IntArray:
        """Indices in v of the other joints, shape (n_other,)."""
        return self.joint_v[self.other]

    def speed_fraction(self, v: FloatArray) -> float:
        """The largest ``|v_j| / v_max_j`` of joint velocities ``v`` [rad/s], shape (n_joints,)."""
        return float(np.max(np.abs(v) / self.v_max))

    @classmethod
    def from_robot(cls, robot: Robot) -> RobotStructure:
        """Analyse a robot's kinematic tree.

        Args:
            robot: the robot (``robot_models.Robot``).

        Returns:
            The structure.

        Raises:
            RobotModelUnsupported: for a joint that is not one-DOF revolute or prismatic (a
                free flyer is accepted as the root only), or an actuated joint missing from
                the model.
            robot_models.UnknownFrame: for a tool or stance frame missing from the model.
        """
        model = robot.model
        names = [str(n) for n in model.names]
        first = 1
        n_base = 0
        if robot.floating_base:
            if model.njoints < 2 or model.joints[1].shortname() != "JointModelFreeFlyer":
                raise RobotModelUnsupported(
                    names[1] if model.njoints > 1 else "<none>",
                    "a floating-base robot needs a free-flyer root joint",
                )
            first, n_base = 2, 6
        for j in range(first, model.njoints):
            kind = model.joints[j].shortname()
            if kind not in _ONE_DOF:
                raise RobotModelUnsupported(
                    names[j], f"type {kind} is not supported; supported: {sorted(_ONE_DOF)}"
                )
        limits = robot.limits
        jids = []
        for name in limits.names:
            if name not in names:
                raise RobotModelUnsupported(name, "actuated joint missing from the model")
            jids.append(names.index(name))
        if sorted(jids) != list(range(first, model.njoints)):
            raise RobotModelUnsupported(
                robot.name, "every non-root joint of the model must be actuated (in limits)"
            )
        joint_q = np.array([model.idx_qs[j] for j in jids], dtype=np.int64)
        joint_v = np.array([model.idx_vs[j] for j in jids], dtype=np.int64)

        tool_frame = robot.frame_id(robot.tool_frame)
        tool = np.array(sorted(robot.chain_joints(robot.tool_frame)), dtype=np.int64)
        other = np.setdiff1d(np.arange(len(jids), dtype=np.int64), tool)
        if tool.size == 0:
            raise RobotModelUnsupported(robot.tool_frame, "no actuated joint moves the tool")
        stance = np.array([robot.frame_id(n) for n in robot.stance_frames], dtype=np.int64)
        tool_pos = {int(i): k for k, i in enumerate(tool)}
        other_pos = {int(i): k for k, i in enumerate(other)}
        st_tool, st_other = [], []
        for name in robot.stance_frames:
            members = sorted(robot.chain_joints(name))
            st_tool.append(np.array([tool_pos[i] for i in members if i in tool_pos], np.int64))
            st_other.append(np.array([other_pos[i] for i in members if i in other_pos], np.int64))
        chain = [jids[int(i)] for i in tool]
        root = min(chain)
        reach = _chain_reach(model, root, tool_frame)
        root_frames = [
            f.name
            for f in model.frames
            if f.type == pin.FrameType.JOINT and int(f.parentJoint) == root
        ]
        return cls(
            nq=int(model.nq),
            nv=int(model.nv),
            n_base=n_base,
            joint_names=tuple(limits.names),
            joint_q=joint_q,
            joint_v=joint_v,
            tool=tool,
            other=other,
            tool_frame=tool_frame,
            stance_frames=stance,
            stance_tool_cols=tuple(st_tool),
            stance_other_cols=tuple(st_other),
            q_min=np.array(limits.q_min, dtype=np.float64),
            q_max=np.array(limits.q_max, dtype=np.float64),
            v_max=np.array(limits.v_max, dtype=np.float64),
            a_max=np.array(limits.a_max, dtype=np.float64),
            chain_root=root,
            chain_root_frame=root_frames[0] if root_frames else None,
            chain_reach=reach,
        )


def _chain_reach(model: pin.Model, root: int, tool_frame: int) -> float:
    """Sum of the link offsets from joint ``root`` to the tool frame (a bound on its reach).

    Prismatic joints along the chain add their travel (the largest absolute limit).
    """
    frame = model.frames[tool_frame]
    total = float(np.linalg.norm(frame.placement.translation))
    j = int(frame.parentJoint)
    while j > root:
        total += float(np.linalg.norm(model.jointPlacements[j].translation))
        kind = model.joints[j].shortname()
        if kind.startswith("JointModelP"):
            iq = model.idx_qs[j]
            total += float(
                max(abs(model.lowerPositionLimit[iq]), abs(model.upperPositionLimit[iq]))
            )
        j = int(model.parents[j])
    return total
