"""executor: the tube-following MPC, its CasADi reference and approach planner.

The Python API, in the order a user meets it::

    import robot_models
    from executor import Executor, ExecutorConfig, RobotState, TubeSpec

    robot = robot_models.load("athlete")
    tube = TubeSpec(
        id="line-1", label="line", dt=0.1, frame="world",
        mean=mean,               # (n_steps, 3) [m]: the tool position's mean per step
        covariance=covariance,   # (n_steps, 3, 3) [m^2], symmetric positive definite
        contact=contact,         # (n_steps,): non-zero while the gripper holds the object
        environment={"box": box_position},   # named points (3,) [m]
    )
    ex = Executor(robot, tube, ExecutorConfig())
    command, status = ex.step(RobotState(stamp=t, q=q, v=v))   # every dt seconds

- :class:`Executor` (:mod:`executor.controller`): state in, command and status out.
- :class:`TubeSpec`, :class:`TubeData`, :func:`check_tube` (:mod:`executor.tube`): the tube
  the executor is handed, and the checked tube it runs.
- :class:`ExecutorConfig` (:mod:`executor.config`): every tunable, validated.
- :class:`RobotState`, :class:`Command`, :class:`Status` (:mod:`executor.state`).
- :class:`TubeMPC` (:mod:`executor.mpc`): the OSQP horizon QP the executor solves each tick;
  its terms live in :mod:`executor.constraints` and :mod:`executor.objectives`.
- :class:`ReferenceProgram` (:mod:`executor.reference`): the same horizon as an exact NLP
  (CasADi, IPOPT), and :class:`CasadiKinematics`, forward kinematics built from the model.
- :class:`ApproachPlanner` (:mod:`executor.planner`): CasADi-planned moves to a tube's start.
- :mod:`executor.errors`: :class:`ExecutorError` and its subclasses.

CasADi is imported only when the reference or the planner is used.
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from executor.config import ExecutorConfig
from executor.controller import Executor
from executor.errors import (
    CommandLimitError,
    ConfigError,
    CovarianceError,
    ExecutorError,
    NonFiniteError,
    PlanningError,
    ReferenceSolveError,
    RobotModelUnsupported,
    SolverSetupError,
    StateError,
    TubeDimensionError,
    TubeInputError,
    TubeShapeError,
)
from executor.mpc import MPCResult, TubeMPC
from executor.state import MODES, Command, RobotState, Status
from executor.tube import TubeData, TubeSpec, check_tube

if TYPE_CHECKING:
    from executor.planner import ApproachPlan, ApproachPlanner
    from executor.reference import CasadiKinematics, ReferenceProgram, ReferenceSolution

_LAZY = {
    "ApproachPlan": "executor.planner",
    "ApproachPlanner": "executor.planner",
    "CasadiKinematics": "executor.reference",
    "ReferenceProgram": "executor.reference",
    "ReferenceSolution": "executor.reference",
}


def __getattr__(name: str) -> Any:
    """Import the CasADi-based classes on first use."""
    module = _LAZY.get(name)
    if module is None:
        raise AttributeError(f"module 'executor' has no attribute {name!r}")
    import importlib

    return getattr(importlib.import_module(module), name)


__all__ = [
    "MODES",
    "ApproachPlan",
    "ApproachPlanner",
    "CasadiKinematics",
    "Command",
    "CommandLimitError",
    "ConfigError",
    "CovarianceError",
    "Executor",
    "ExecutorConfig",
    "ExecutorError",
    "MPCResult",
    "NonFiniteError",
    "PlanningError",
    "ReferenceProgram",
    "ReferenceSolution",
    "ReferenceSolveError",
    "RobotModelUnsupported",
    "RobotState",
    "SolverSetupError",
    "StateError",
    "Status",
    "TubeData",
    "TubeDimensionError",
    "TubeInputError",
    "TubeMPC",
    "TubeShapeError",
    "TubeSpec",
    "check_tube",
]
