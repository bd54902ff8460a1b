"""Exceptions of the learner: one root, one subclass per failure.

Every exception a user can cause carries what went wrong and where (file, line, column,
demonstration name), so the CLI can print it as it is and exit non-zero.
"""

from __future__ import annotations

from collections.abc import Sequence


class LearnerError(Exception):
    """Root of every error raised by :mod:`learner`."""


class DemonstrationError(LearnerError):
    """A demonstration file is malformed.

    Attributes:
        path: the file.
        line: 1-based line number in the file (the header is line 1), or None.
        column: the column name (or header cell) at fault, or None.
        reason: what is wrong, without the location.
    """

    def __init__(
        self, path: str, reason: str, line: int | None = None, column: str | None = None
    ) -> None:
        self.path = str(path)
        self.reason = reason
        self.line = line
        self.column = column
        where = self.path
        if line is not None:
            where += f", line {line}"
        if column is not None:
            where += f", column {column!r}"
        super().__init__(f"{where}: {reason}")


class EnvironmentFileError(LearnerError):
    """An environment (JSON object of points of interest) is malformed."""


class TubeError(LearnerError):
    """A tube is malformed: schema, shapes, finiteness or a non-SPD covariance."""


class MotionVariableError(LearnerError):
    """Motion variables cannot be identified (e.g. demonstrations disagree on key times)."""


class KeyTimeMismatch(MotionVariableError):
    """Demonstrations of one set have different numbers of key times.

    Attributes:
        counts: demonstration name -> number of key times.
    """

    def __init__(self, counts: dict[str, int]) -> None:
        self.counts = dict(counts)
        groups: dict[int, list[str]] = {}
        for name, n in counts.items():
            groups.setdefault(n, []).append(name)
        parts = "; ".join(
            f"{n} key times: {', '.join(sorted(names))}" for n, names in sorted(groups.items())
        )
        super().__init__(
            "demonstrations have different numbers of key times (contact changes + first and "
            f"last sample): {parts}"
        )


class NormalizationError(LearnerError):
    """A demonstration cannot be normalised onto the requested targets.

    Attributes:
        demo: name of the demonstration ("" when not known).
    """

    def __init__(self, message: str, demo: str = "") -> None:
        self.demo = demo
        super().__init__(f"demonstration {demo!r}: {message}" if demo else message)


class TubeConstructionError(LearnerError):
    """A tube cannot be made for the requested environment (missing object, too few demos)."""


class UnknownLabel(LearnerError):
    """A motion label was asked for that is not among the known ones.

    The message is ``unknown {what} {label!r}; {known}: {available, comma-separated}``.

    Args:
        label: the label asked for.
        available: the known labels.
        what: how the message names a label, e.g. ``"motion label"``.
        known: how the message names the known ones, e.g. ``"trained labels"``.

    Attributes:
        label: the label asked for.
        available: the known labels, in the order given.
    """

    def __init__(
        self, label: str, available: Sequence[str], *, what: str = "label", known: str = "available"
    ) -> None:
        self.label = label
        self.available = list(available)
        super().__init__(f"unknown {what} {label!r}; {known}: {', '.join(self.available)}")


class DatasetError(LearnerError):
    """A dataset file (e.g. a LASA .mat file) is missing or malformed."""


class ExperimentError(LearnerError):
    """An experiment was asked for something it cannot do (too few demonstrations, no data)."""
