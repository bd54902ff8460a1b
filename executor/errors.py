"""Exceptions of the executor: one root, one subclass per failure.

Every exception that a caller can cause carries the offending values, so a daemon can put it
on the status line as it is and a test can check what was wrong and where. Third-party
failures (OSQP setup, CasADi) are wrapped with ``raise ... from exc``. A tool or stance frame
missing from the robot model is :class:`robot_models.UnknownFrame`, raised by the model's own
lookup.

Run-time trouble that the controller handles by itself (a failed or late solve, a tube the
robot cannot reach) is not raised: it is reported on :class:`executor.state.Status`
(``mode`` and ``last_error``) while the robot decelerates or holds still.
"""

from __future__ import annotations

from collections.abc import Sequence


class ExecutorError(Exception):
    """Root of every error raised by :mod:`executor`."""


class ConfigError(ExecutorError):
    """An :class:`executor.config.ExecutorConfig` field is out of range.

    Attributes:
        field: the field name.
        value: the offending value.
        reason: what the value must satisfy.
    """

    def __init__(self, field: str, value: object, reason: str) -> None:
        self.field = field
        self.value = value
        self.reason = reason
        super().__init__(f"config field {field!r} = {value!r}: {reason}")


class TubeInputError(ExecutorError):
    """A tube handed to the executor cannot be executed (root of the tube failures)."""


class TubeDimensionError(TubeInputError):
    """The tube's dimension does not match the robot's task space.

    Attributes:
        expected: the task-space dimension of the executor (3: the tool position).
        got: the tube's dimension.
        shape: the offending array shape.
    """

    def __init__(self, expected: int, got: int, shape: tuple[int, ...]) -> None:
        self.expected = expected
        self.got = got
        self.shape = tuple(shape)
        super().__init__(
            f"tube has dimension {got} (mean shape {self.shape}), but the executor's task "
            f"space is the {expected}-D tool position"
        )


class TubeShapeError(TubeInputError):
    """A tube array has the wrong shape (other than a wrong task-space dimension).

    Attributes:
        field: the tube field ("mean", "covariance", "contact").
        shape: its shape.
        expected: the expected shape, written out.
    """

    def __init__(self, field: str, shape: tuple[int, ...], expected: str) -> None:
        self.field = field
        self.shape = tuple(shape)
        self.expected = expected
        super().__init__(f"tube {field} has shape {self.shape}, expected {expected}")


class NonFiniteError(ExecutorError):
    """A number handed to the executor is NaN or infinite.

    Attributes:
        what: the offending array ("tube mean", "state q", ...).
        indices: the first offending indices (flat positions, at most 10).
    """

    def __init__(self, what: str, indices: Sequence[int]) -> None:
        self.what = what
        self.indices = tuple(int(i) for i in indices)
        super().__init__(f"{what} holds NaN or infinite numbers at flat indices {self.indices}")


class CovarianceError(TubeInputError):
    """A tube covariance is not symmetric positive definite.

    Attributes:
        step: the tube step of the offending covariance.
        min_eigenvalue: its smallest eigenvalue (of the symmetric part).
        asymmetry: the largest absolute difference between it and its transpose.
    """

    def __init__(self, step: int, min_eigenvalue: float, asymmetry: float) -> None:
        self.step = int(step)
        self.min_eigenvalue = float(min_eigenvalue)
        self.asymmetry = float(asymmetry)
        super().__init__(
            f"tube covariance at step {self.step} is not symmetric positive definite "
            f"(smallest eigenvalue {self.min_eigenvalue:.3g}, asymmetry {self.asymmetry:.3g})"
        )


class StateError(ExecutorError):
    """A measured robot state is malformed (shape, finiteness, base quaternion).

    Attributes:
        field: "q", "v" or "stamp".
        reason: what is wrong.
    """

    def __init__(self, field: str, reason: str) -> None:
        self.field = field
        self.reason = reason
        super().__init__(f"robot state {field}: {reason}")


class RobotModelUnsupported(ExecutorError):
    """The robot model holds something the executor cannot handle.

    Attributes:
        joint: the offending joint (or frame) name.
        reason: what is unsupported, and what is.
    """

    def __init__(self, joint: str, reason: str) -> None:
        self.joint = joint
        self.reason = reason
        super().__init__(f"robot model, joint {joint!r}: {reason}")


class SolverSetupError(ExecutorError):
    """OSQP refused the problem at setup (wrapped from the solver's own exception)."""


class ReferenceSolveError(ExecutorError):
    """The CasADi/IPOPT program could not be built or solved.

    Attributes:
        status: IPOPT's return status, or "" when the failure came before the solve.
    """

    def __init__(self, message: str, status: str = "") -> None:
        self.status = status
        super().__init__(message if not status else f"{message} (IPOPT: {status})")


class PlanningError(ExecutorError):
    """The approach planner found no move to the tube's first node.

    Attributes:
        target: the target tool position [m], shape (3,).
        residual: the tool's distance to the target at the best solution found [m].
        status: IPOPT's return status.
    """

    def __init__(self, target: Sequence[float], residual: float, status: str) -> None:
        self.target = tuple(float(x) for x in target)
        self.residual = float(residual)
        self.status = status
        super().__init__(
            f"no approach to tool position {self.target}: best found is "
            f"{self.residual:.4f} m away (IPOPT: {status})"
        )


class CommandLimitError(ExecutorError):
    """A command would leave the executor outside the joint limits (never sent).

    Attributes:
        joint: the first offending joint name.
        quantity: "position", "velocity" or "acceleration".
        value: the offending value [rad, rad/s or rad/s^2].
        bound: the limit it breaks.
    """

    def __init__(self, joint: str, quantity: str, value: float, bound: float) -> None:
        self.joint = joint
        self.quantity = quantity
        self.value = float(value)
        self.bound = float(bound)
        super().__init__(
            f"command {quantity} of joint {joint!r} is {self.value:.6g}, beyond its limit "
            f"{self.bound:.6g}"
        )
